#include "facestream/capture/frame_decoder.h"

#include <opencv2/imgcodecs.hpp>

#include "facestream/core/error.h"

namespace facestream::capture {

cv::Mat decode_mjpeg(const std::uint8_t* jpeg, std::size_t size, const std::string& source) {
  // A JPEG starts with SOI (FF D8); checking first gives a clear message
  // instead of OpenCV's generic failure for, say, a YUYV buffer.
  if (jpeg == nullptr || size < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8)
    fail(ErrorCode::kFormat, "{}: MJPEG buffer of {} bytes does not start with a JPEG SOI marker", source, size);
  const cv::Mat bytes(1, int(size), CV_8UC1, const_cast<std::uint8_t*>(jpeg));
  cv::Mat bgr;
  try {
    bgr = cv::imdecode(bytes, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    fail(ErrorCode::kFormat, "{}: MJPEG buffer of {} bytes could not be decoded: {}", source, size, e.what());
  }
  if (bgr.empty()) fail(ErrorCode::kFormat, "{}: MJPEG buffer of {} bytes could not be decoded", source, size);
  return bgr;
}

cv::Mat decode_to_bgr(const CapturedFrame& frame) {
  const std::string source = fmt::format("{} frame {}", frame.camera_id, frame.seq);
  if (frame.format == PixelFormat::kYuyv) {
    if (frame.width == 0 || frame.width % 2 != 0 || frame.height == 0 || frame.bytes_per_line < 2 * frame.width ||
        frame.data.size() < std::size_t(frame.bytes_per_line) * frame.height)
      fail(ErrorCode::kFormat, "{}: YUYV frame {}x{} stride {} has {} bytes, needs {}", source, frame.width,
           frame.height, frame.bytes_per_line, frame.data.size(), std::size_t(frame.bytes_per_line) * frame.height);
    return yuyv_to_bgr(frame.data.data(), frame.width, frame.height, frame.bytes_per_line);
  }
  cv::Mat bgr = decode_mjpeg(frame.data.data(), frame.data.size(), source);
  if (std::uint32_t(bgr.cols) != frame.width || std::uint32_t(bgr.rows) != frame.height)
    fail(ErrorCode::kFormat, "{}: MJPEG image is {}x{}, the stream was negotiated at {}x{}", source, bgr.cols,
         bgr.rows, frame.width, frame.height);
  return bgr;
}

}  // namespace facestream::capture
