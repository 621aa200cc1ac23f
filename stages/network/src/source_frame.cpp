#include "facestream/network/rtp_camera.h"

namespace facestream::network {

std::array<std::uint8_t, 8> encode_source_frame(const SourceFrame& frame) noexcept {
  std::array<std::uint8_t, 8> b{};
  for (int i = 0; i < 4; ++i) {
    b[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(frame.loop_pass >> (24 - 8 * i));
    b[static_cast<std::size_t>(4 + i)] = static_cast<std::uint8_t>(frame.index >> (24 - 8 * i));
  }
  return b;
}

std::optional<SourceFrame> decode_source_frame(std::span<const std::uint8_t> bytes) noexcept {
  if (bytes.size() != 8) return std::nullopt;
  SourceFrame f;
  for (std::size_t i = 0; i < 4; ++i) {
    f.loop_pass = (f.loop_pass << 8) | bytes[i];
    f.index = (f.index << 8) | bytes[4 + i];
  }
  return f;
}

}  // namespace facestream::network
