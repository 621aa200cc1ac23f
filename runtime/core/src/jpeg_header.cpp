#include "facestream/core/jpeg_header.h"

namespace facestream {

std::optional<std::pair<int, int>> jpeg_frame_size(std::span<const std::uint8_t> b) {
  if (b.size() < 4 || b[0] != 0xFF || b[1] != 0xD8) return std::nullopt;
  std::size_t i = 2;  // after SOI
  while (i + 4 <= b.size()) {
    if (b[i] != 0xFF) return std::nullopt;
    const std::uint8_t marker = b[i + 1];
    if (marker == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD9)) {  // TEM, RSTn, SOI, EOI: no length field
      i += 2;
      continue;
    }
    if (marker == 0xDA) return std::nullopt;  // start of scan without a frame header
    const std::size_t length = std::size_t{b[i + 2]} << 8 | b[i + 3];
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      if (length < 7 || i + 9 > b.size()) return std::nullopt;
      const int height = b[i + 5] << 8 | b[i + 6], width = b[i + 7] << 8 | b[i + 8];
      return std::pair{width, height};
    }
    if (length < 2) return std::nullopt;
    i += 2 + length;
  }
  return std::nullopt;
}

}  // namespace facestream
