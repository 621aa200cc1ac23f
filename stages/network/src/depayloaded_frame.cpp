#include <optional>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "facestream/core/error.h"
#include "facestream/core/jpeg_header.h"
#include "facestream/network/rtp_camera.h"

namespace facestream::network {

std::string_view to_string(RtpEncoding encoding) noexcept { return encoding == RtpEncoding::kRaw ? "raw" : "jpeg"; }

cv::Mat decode_depayloaded_frame(std::span<const std::uint8_t> bytes, const StreamFormat& format, std::string_view camera) {
  const auto expected = static_cast<std::size_t>(format.width_px) * static_cast<std::size_t>(format.height_px) * 3;
  if (format.encoding == RtpEncoding::kRaw) {
    if (bytes.size() != expected)
      fail(ErrorCode::kFormat, "camera {}: a raw frame of {} bytes, expected {}×{}×3 = {}", camera, bytes.size(),
           format.width_px, format.height_px, expected);
    cv::Mat image(format.height_px, format.width_px, CV_8UC3);
    std::copy(bytes.begin(), bytes.end(), image.data);
    return image;
  }
  // JPEG: the start and end markers first, so that obvious garbage never reaches the decoder.
  if (bytes.size() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8)
    fail(ErrorCode::kFormat, "camera {}: a JPEG frame of {} bytes without a start-of-image marker", camera, bytes.size());
  // The declared size first: a frame claiming 65535×65535 pixels is refused
  // before the decoder allocates for it.
  const std::optional<std::pair<int, int>> declared = jpeg_frame_size(bytes);
  if (!declared)
    fail(ErrorCode::kFormat, "camera {}: a JPEG frame of {} bytes without a readable frame header", camera, bytes.size());
  if (declared->first != format.width_px || declared->second != format.height_px)
    fail(ErrorCode::kFormat, "camera {}: a {}×{} JPEG frame, the stream is {}×{}", camera, declared->first,
         declared->second, format.width_px, format.height_px);
  const cv::Mat encoded(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<std::uint8_t*>(bytes.data()));
  cv::Mat image;
  try {
    image = cv::imdecode(encoded, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {  // OpenCV throws on some corrupt streams rather than returning empty
    fail(ErrorCode::kFormat, "camera {}: a JPEG frame of {} bytes that does not decode ({})", camera, bytes.size(), e.what());
  }
  if (image.empty()) fail(ErrorCode::kFormat, "camera {}: a JPEG frame of {} bytes that does not decode", camera, bytes.size());
  if (image.cols != format.width_px || image.rows != format.height_px)
    fail(ErrorCode::kFormat, "camera {}: a {}×{} JPEG frame, the stream is {}×{}", camera, image.cols, image.rows,
         format.width_px, format.height_px);
  return image;
}

}  // namespace facestream::network
