// The preview image the rig commands leave beside a recording: one frame of
// every camera side by side, for a look without a video player.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "facestream/core/error.h"

namespace facestream::rig_detail {

/// Writes `images` (one per camera, equal heights) side by side to
/// `out_dir`/preview_frameNNNN.png (NNNN = `frame`) and returns the path.
/// Throws Error(kIo) naming the file if it cannot be written.
inline std::filesystem::path write_rig_preview(const std::vector<cv::Mat>& images, const std::filesystem::path& out_dir,
                                               std::uint64_t frame) {
  cv::Mat preview;
  cv::hconcat(images, preview);
  const std::filesystem::path file = out_dir / fmt::format("preview_frame{:04d}.png", frame);
  if (!cv::imwrite(file.string(), preview)) fail(ErrorCode::kIo, "'{}': cannot write the preview image", file.string());
  return file;
}

}  // namespace facestream::rig_detail
