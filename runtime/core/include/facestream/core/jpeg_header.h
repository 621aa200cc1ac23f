// Reading a JPEG's declared frame size without decoding it.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <utility>

namespace facestream {

/// {width, height} from a JPEG's start-of-frame segment (any SOFn:
/// baseline, progressive, lossless), or nullopt if `jpeg` does not start
/// with SOI or its markers end, break or reach the scan before one. Reads
/// only the marker segments, so a frame declaring 65535×65535 pixels can be
/// refused before a decoder allocates for it.
std::optional<std::pair<int, int>> jpeg_frame_size(std::span<const std::uint8_t> jpeg);

}  // namespace facestream
