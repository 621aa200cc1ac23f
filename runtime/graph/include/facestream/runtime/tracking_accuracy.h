// TrackingAccuracy: how well a streaming run followed a recording with
// ground truth (the virtual rig's): tracked 2D landmarks against the true
// projections (IMM-58 ↔ iBUG-68 correspondence, visible points only), the
// head rotation, and in avatar mode the expression weights per shape.
// Shared by `facestream bench pipeline`, `facestream avatar` and the tests.
//
// The report's `accuracy` block (to_json), every figure over the frames the
// run completed:
// - landmark_error_px_median / _p95: per view, the mean distance over the
//   visible paired landmarks; median and 95th percentile (nearest rank) over views;
// - head_rotation_error_deg_median / _max, head_position_error_m_median: per
//   frame with a pose (the avatar's, else the fused one) against the truth;
// - most_active_shapes: the shapes with the largest mean true weight, each
//   with mean_abs_error, mean_true, max_true and pearson_r (per frame, the
//   fitted weight against the true one; null where either is constant);
// - neutral_frames, neutral_max_off_weight: see AccuracySummary.
#pragma once

#include <cstdint>
#include <map>
#include <utility>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "facestream/replay/sequence_reader.h"
#include "facestream/runtime/streaming_pipeline.h"

namespace facestream {

/// A true weight below this counts as "off" (the shape is not in the
/// expression) for neutral_max_off_weight.
inline constexpr double kShapeOffBelow = 0.05;

struct ShapeError {
  std::string name;
  double mean_abs_error = 0;  ///< |fitted − true| averaged over fitted frames
  double mean_true = 0;       ///< the shape's mean true weight (activity)
  double max_true = 0;
  std::optional<double> pearson_r;  ///< fitted vs true weight over fitted frames; nullopt: either trace constant
};

/// Per-frame traces of a run, for plots (frame indices of the recording).
struct AccuracyTraces {
  std::vector<double> rotation_frame, rotation_error_deg;  ///< frames with a pose, in the order they completed
  std::vector<double> expression_frame;                    ///< frames with a fitted expression, in completion order
  std::vector<std::string> names;                          ///< the pipeline's shapes
  std::vector<std::vector<double>> fitted, truth;          ///< per shape (names order): one value per expression_frame
};

struct AccuracySummary {
  std::size_t views = 0, tracked_views = 0;
  double landmark_error_px_median = 0;       ///< per view: mean over visible paired landmarks; median over views
  double landmark_error_px_p95 = 0;          ///< 95th percentile (nearest rank) of the same per-view errors
  double head_rotation_error_deg_median = 0; ///< fused (or avatar) pose against the true head pose
  double head_rotation_error_deg_max = 0;    ///< the worst frame of the same
  double head_position_error_m_median = 0;   ///< its translation (model origin in the world) against the truth, metres
  std::size_t expression_frames = 0;         ///< frames with a fitted expression
  std::vector<ShapeError> most_active;       ///< the `top` shapes with the largest mean true weight, most active first
  double most_active_mean_abs_error = 0;     ///< mean of their errors
  /// Fitted frames whose every true weight (all the ground truth's shapes)
  /// is below kShapeOffBelow: the face is at rest.
  std::size_t neutral_frames = 0;
  /// Over those neutral frames, the largest fitted weight on any shape whose
  /// true weight is below kShapeOffBelow (on a neutral frame: every shape):
  /// how far a face at rest is pulled into an expression. Shapes the ground
  /// truth lacks count with truth 0. nullopt without neutral frames.
  std::optional<double> neutral_max_off_weight;
};

/// Pearson's correlation coefficient of x and y (equal lengths ≥ 2; else
/// nullopt); nullopt when either has zero variance.
std::optional<double> pearson_r(const std::vector<double>& x, const std::vector<double>& y);

/// The nearest-rank percentile `p` (in [0, 100]) of `values`: the smallest
/// value with at least p % of the values at or below it; 0 for no values.
double percentile_nearest_rank(std::vector<double> values, double p);

/// neutral_max_off_weight (see AccuracySummary) of traces: `truth[f]` all of
/// frame f's true weights, `fitted[f]` its fitted ones, index-aligned with
/// truth[f] (a shape the fit lacks is simply absent: shorter fitted rows are
/// fine). Frames with any truth ≥ `off_below` are not neutral. Returns the
/// largest fitted weight over the neutral frames' shapes with truth <
/// `off_below`, nullopt if no frame is neutral; sets `neutral_frames` to their count.
std::optional<double> neutral_max_off_weight(const std::vector<std::vector<double>>& truth,
                                             const std::vector<std::vector<double>>& fitted, double off_below,
                                             std::size_t& neutral_frames);

/// Checks that `camera_ids` (a pipeline's cameras, in its order) are the
/// recording's cameras in the recording's order: TrackingAccuracy compares
/// the pipeline's view c with the recording's camera c. Throws
/// Error(kConfig) naming `what` (e.g. "--truth DIR") and both lists.
void require_same_cameras(const SequenceReader& truth, const std::vector<std::string>& camera_ids, const std::string& what);

/// Thread-safe accumulator (the pipeline's sink calls add()). Every fitted
/// frame keeps its fitted and true weights (for pearson_r, the neutral frames
/// and the plots): ~0.9 kB per frame with 53 shapes, so a long looped replay
/// grows by ~1.6 MB a minute at 30 fps.
class TrackingAccuracy {
 public:
  /// `reader`: the replayed sequence (must outlive this); `expression_names`:
  /// the pipeline's expression order (StreamingPipeline::expression_names()).
  TrackingAccuracy(const SequenceReader& reader, std::vector<std::string> expression_names);
  /// Adds one completed set; sets without ground truth are ignored.
  void add(const PipelineFrame& frame);
  AccuracySummary summary(std::size_t top = 10) const;
  nlohmann::json to_json(std::size_t top = 10) const;
  /// The per-frame traces so far (a copy).
  AccuracyTraces traces() const;

 private:
  const SequenceReader& reader_;
  std::vector<std::string> names_;
  std::vector<int> truth_index_;  // per pipeline shape: its index in the ground truth, −1 absent
  mutable std::mutex mutex_;
  std::size_t views_ = 0, tracked_ = 0, expression_frames_ = 0;
  std::vector<double> landmark_px_, rotation_deg_, position_m_;
  std::vector<std::pair<std::uint64_t, double>> rotation_by_frame_;  // (frame index, error in degrees)
  std::vector<double> abs_error_sum_, true_sum_, true_max_;
  // Per fitted frame: fitted and true weights in names_ order; the truth
  // rows go on with the ground truth's shapes that names_ lacks (they too
  // decide whether the face is at rest).
  std::vector<std::uint64_t> expression_frame_;
  std::vector<std::vector<double>> fitted_by_frame_, truth_by_frame_;
};

}  // namespace facestream
