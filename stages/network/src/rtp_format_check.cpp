#include <fmt/format.h>

#include "facestream/network/rtp_camera.h"

namespace facestream::network {
namespace {

constexpr int kRtpJpegMaxSidePx = 2040;  // RFC 2435: sides in 8-pixel units, one byte each
constexpr int kBgrBytesPerPixel = 3;     // RFC 4175 BGR, 8 bits: a pixel group is one pixel

std::string describe(int width_px, int height_px, RtpEncoding encoding) {
  return fmt::format("{}×{} {}", width_px, height_px, to_string(encoding));
}

}  // namespace

std::uint8_t payload_type(RtpEncoding encoding) noexcept { return encoding == RtpEncoding::kJpeg ? 26 : 96; }
std::uint8_t retransmission_payload_type(RtpEncoding encoding) noexcept { return encoding == RtpEncoding::kJpeg ? 97 : 98; }

RtpFormatCheck::RtpFormatCheck(StreamFormat expected) : expected_(expected) {}

std::optional<RtpFormatCheck::Mismatch> RtpFormatCheck::finish(bool by_marker) {
  if (!frame_) return std::nullopt;
  std::optional<Mismatch> verdict;
  // A raw frame whose last packet ends before the stream's last pixel is a
  // smaller one; one whose last packet was lost is damaged (counted lost),
  // and judged only by the packets that came.
  const bool raw_ended_early = by_marker && expected_.encoding == RtpEncoding::kRaw && !ended_at_last_pixel_;
  if (bad_ || raw_ended_early)
    verdict = Mismatch{*frame_, fmt::format("a {} frame, the stream is {}",
                                            describe(width_seen_px_, height_seen_px_, expected_.encoding),
                                            describe(expected_.width_px, expected_.height_px, expected_.encoding))};
  frame_.reset();
  bad_ = false;
  width_seen_px_ = height_seen_px_ = 0;
  ended_at_last_pixel_ = false;
  return verdict;
}

std::optional<RtpFormatCheck::Mismatch> RtpFormatCheck::observe(std::uint32_t rtp_time, bool marker,
                                                               std::span<const std::uint8_t> payload) {
  std::optional<Mismatch> verdict;
  if (frame_ && *frame_ != rtp_time) verdict = finish(false);  // the previous frame lost its marker packet
  frame_ = rtp_time;
  if (expected_.encoding == RtpEncoding::kJpeg) {
    if (payload.size() >= 8) {
      width_seen_px_ = 8 * payload[6];
      height_seen_px_ = 8 * payload[7];
      const auto units = [](int px) { return px > kRtpJpegMaxSidePx ? -1 : (px + 7) / 8; };
      const int w = units(expected_.width_px), h = units(expected_.height_px);
      if ((w >= 0 && payload[6] != w) || (h >= 0 && payload[7] != h)) bad_ = true;
    }
  } else {
    // Line headers after the 2-byte extended sequence number: length (16
    // bits), field and line number (1 + 15), continuation and offset (1 + 15).
    std::size_t at = 2;
    bool more = true;
    while (more && at + 6 <= payload.size()) {
      const int length = payload[at] << 8 | payload[at + 1];
      const int line = (payload[at + 2] & 0x7F) << 8 | payload[at + 3];
      const int offset = (payload[at + 4] & 0x7F) << 8 | payload[at + 5];
      more = (payload[at + 4] & 0x80) != 0;
      at += 6;
      const int end_px = offset + length / kBgrBytesPerPixel;
      width_seen_px_ = std::max(width_seen_px_, end_px);
      height_seen_px_ = std::max(height_seen_px_, line + 1);
      if (line >= expected_.height_px || end_px > expected_.width_px) bad_ = true;
      ended_at_last_pixel_ = line == expected_.height_px - 1 && end_px == expected_.width_px;
    }
  }
  if (marker) {
    std::optional<Mismatch> ended = finish(true);
    if (ended) verdict = std::move(ended);
  }
  return verdict;
}

}  // namespace facestream::network
