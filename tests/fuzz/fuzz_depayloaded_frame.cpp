// Fuzz target: what the network receiver does with a depayloaded frame
// (stages/network): the frame-loss count and the format check over the RTP
// packets it came in, then the decode of its bytes (raw BGR or JPEG) against the stream's
// format. Any input must give an image or a facestream::Error, never a
// crash, and never an image of another size.
//
// Input: byte 0 picks the encoding (bit 0) and the stream size (bits 1-7);
// byte 1 the number of 8-byte RTP header summaries that follow (sequence
// 2, timestamp 4, flags 1, payload length 1: that many bytes of the frame,
// from its start, are the packet's payload for the format check); the
// rest is the frame.
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "facestream/core/error.h"
#include "facestream/network/rtp_camera.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace facestream::network;
  if (size < 2) return 0;
  StreamFormat format;
  format.encoding = (data[0] & 1) ? RtpEncoding::kJpeg : RtpEncoding::kRaw;
  format.width_px = 16 + 8 * ((data[0] >> 1) & 7);
  format.height_px = 16 + 8 * ((data[0] >> 4) & 7);
  std::size_t at = 2;
  RtpFrameLossCounter loss(3000);
  RtpFormatCheck format_check(format);
  const std::size_t headers = std::min<std::size_t>(data[1] % 32u, (size - 2) / 8);
  const std::span frame_bytes(data + 2 + 8 * headers, size - 2 - 8 * headers);
  for (std::size_t p = 0; p < data[1] % 32u && at + 8 <= size; ++p, at += 8) {
    RtpFrameLossCounter::Packet packet;
    packet.sequence = static_cast<std::uint16_t>(data[at] << 8 | data[at + 1]);
    packet.rtp_time = static_cast<std::uint32_t>(data[at + 2]) << 24 | static_cast<std::uint32_t>(data[at + 3]) << 16 |
                      static_cast<std::uint32_t>(data[at + 4]) << 8 | data[at + 5];
    packet.marker = data[at + 6] & 1;
    packet.frame_start = data[at + 6] & 2;
    (void)loss.observe(packet);
    (void)loss.damaged(packet.rtp_time);
    (void)format_check.observe(packet.rtp_time, packet.marker, frame_bytes.first(std::min<std::size_t>(data[at + 7], frame_bytes.size())));
  }
  try {
    const cv::Mat image = decode_depayloaded_frame(std::span(data + at, size - at), format, "fuzz");
    if (image.cols != format.width_px || image.rows != format.height_px || image.type() != CV_8UC3) std::abort();
  } catch (const facestream::Error&) {
  }
  return 0;
}
