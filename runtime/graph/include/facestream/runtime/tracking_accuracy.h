// TrackingAccuracy: how well a streaming run followed a recording with
// ground truth (the virtual rig's): tracked 2D landmarks against the true
// projections (IMM-58 ↔ iBUG-68 correspondence, visible points only), the
// head rotation, and in avatar mode the expression weights per shape.
// Shared by `facestream bench pipeline`, `facestream avatar` and the tests.
#pragma once

#include <cstdint>
#include <map>
#include <utility>
#include <mutex>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "facestream/replay/sequence_reader.h"
#include "facestream/runtime/streaming_pipeline.h"

namespace facestream {

struct ShapeError {
  std::string name;
  double mean_abs_error = 0;  ///< |fitted − true| averaged over fitted frames
  double mean_true = 0;       ///< the shape's mean true weight (activity)
  double max_true = 0;
};

struct AccuracySummary {
  std::size_t views = 0, tracked_views = 0;
  double landmark_error_px_median = 0;       ///< per view: mean over visible paired landmarks; median over views
  double head_rotation_error_deg_median = 0; ///< fused (or avatar) pose against the true head pose
  double head_position_error_m_median = 0;   ///< its translation (model origin in the world) against the truth, metres
  std::size_t expression_frames = 0;         ///< frames with a fitted expression
  std::vector<ShapeError> most_active;       ///< the `top` shapes with the largest mean true weight, most active first
  double most_active_mean_abs_error = 0;     ///< mean of their errors
};

/// Thread-safe accumulator (the pipeline's sink calls add()).
class TrackingAccuracy {
 public:
  /// `reader`: the replayed sequence (must outlive this); `expression_names`:
  /// the pipeline's expression order (StreamingPipeline::expression_names()).
  TrackingAccuracy(const SequenceReader& reader, std::vector<std::string> expression_names);
  /// Adds one completed set; sets without ground truth are ignored.
  void add(const PipelineFrame& frame);
  AccuracySummary summary(std::size_t top = 10) const;
  nlohmann::json to_json(std::size_t top = 10) const;

 private:
  const SequenceReader& reader_;
  std::vector<std::string> names_;
  std::vector<int> truth_index_;  // per pipeline shape: its index in the ground truth, −1 absent
  mutable std::mutex mutex_;
  std::size_t views_ = 0, tracked_ = 0, expression_frames_ = 0;
  std::vector<double> landmark_px_, rotation_deg_, position_m_;
  std::vector<std::pair<std::uint64_t, double>> rotation_by_frame_;  // (frame index, error in degrees)
  std::vector<double> abs_error_sum_, true_sum_, true_max_;
};

}  // namespace facestream
