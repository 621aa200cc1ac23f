// yuyv_to_bgr on its own: a program that only converts (the recorder) then
// links OpenCV's imgproc but not imgcodecs, whose dependency closure (GDAL,
// Poppler, HDF5, ...) is a third of the libraries the emulated loader of the
// in-VM recorder test would otherwise map.
#include <opencv2/imgproc.hpp>

#include "facestream/capture/frame_decoder.h"
#include "facestream/core/error.h"

namespace facestream::capture {

cv::Mat yuyv_to_bgr(const std::uint8_t* yuyv, std::uint32_t width, std::uint32_t height,
                    std::uint32_t bytes_per_line) {
  if (yuyv == nullptr) precondition_failed("yuyv_to_bgr: yuyv is null");
  if (width == 0 || height == 0 || width % 2 != 0)
    precondition_failed("yuyv_to_bgr: size {}x{} must be > 0 with an even width", width, height);
  if (bytes_per_line < 2 * width)
    precondition_failed("yuyv_to_bgr: bytes_per_line {} < 2 * width {}", bytes_per_line, 2 * width);
  // A CV_8UC2 view with the driver's stride; cvtColor reads it without a copy.
  const cv::Mat packed(int(height), int(width), CV_8UC2, const_cast<std::uint8_t*>(yuyv), bytes_per_line);
  cv::Mat bgr;
  cv::cvtColor(packed, bgr, cv::COLOR_YUV2BGR_YUYV);
  return bgr;
}

}  // namespace facestream::capture
