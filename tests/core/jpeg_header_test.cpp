// jpeg_frame_size: the declared size read from the marker segments alone.
#include "facestream/core/jpeg_header.h"

#include <vector>

#include <gtest/gtest.h>

namespace facestream {
namespace {

// SOI, an APP0 segment, a fill byte, RST0, then SOF `sof` declaring
// 640×480, then SOS.
std::vector<std::uint8_t> jpeg_with(std::uint8_t sof) {
  return {0xFF, 0xD8,                                                     // SOI
          0xFF, 0xE0, 0x00, 0x06, 'J', 'F', 'I', 'F',                     // APP0, 4 bytes of payload
          0xFF, 0xFF, 0xD0,                                               // a fill byte, RST0
          0xFF, sof,  0x00, 0x0B, 0x08, 0x01, 0xE0, 0x02, 0x80, 0x01, 0x01, 0x11, 0x00,  // SOFn 480 × 640, 1 component
          0xFF, 0xDA, 0x00, 0x08, 0x01, 0x01, 0x00, 0x00, 0x3F, 0x00};   // SOS
}

TEST(JpegFrameSize, ReadsTheStartOfFrameOfAnyKind) {
  for (std::uint8_t sof : {0xC0, 0xC1, 0xC2, 0xC3}) {
    const auto size = jpeg_frame_size(jpeg_with(sof));
    ASSERT_TRUE(size.has_value()) << int(sof);
    EXPECT_EQ(size->first, 640);
    EXPECT_EQ(size->second, 480);
  }
}

TEST(JpegFrameSize, RefusesWhatHasNoFrameHeaderBeforeTheScan) {
  EXPECT_FALSE(jpeg_frame_size(jpeg_with(0xC4)).has_value()) << "DHT is not a frame header; the scan comes first";
  std::vector<std::uint8_t> truncated = jpeg_with(0xC0);
  truncated.resize(18);  // inside the SOF segment
  EXPECT_FALSE(jpeg_frame_size(truncated).has_value());
  EXPECT_FALSE(jpeg_frame_size(std::vector<std::uint8_t>{0x89, 'P', 'N', 'G', 0, 0}).has_value()) << "no SOI";
  EXPECT_FALSE(jpeg_frame_size(std::vector<std::uint8_t>{0xFF, 0xD8, 0x12, 0x34, 0x56}).has_value()) << "not a marker";
}

}  // namespace
}  // namespace facestream
