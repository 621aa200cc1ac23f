#include "facestream/runtime/tracking_accuracy.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include "facestream/aam/landmarks.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double rotation_error_deg(const glm::dmat3& a, const glm::dmat3& b) {
  const glm::dmat3 d = glm::transpose(a) * b;
  return std::acos(std::clamp((d[0][0] + d[1][1] + d[2][2] - 1.0) / 2.0, -1.0, 1.0)) * 180.0 / kPi;
}

}  // namespace

TrackingAccuracy::TrackingAccuracy(const SequenceReader& reader, std::vector<std::string> expression_names)
    : reader_(reader), names_(std::move(expression_names)) {
  std::vector<std::string> truth;
  if (reader.description().ground_truth) truth = reader.description().ground_truth->expressions;
  for (const std::string& n : names_) {
    const auto it = std::find(truth.begin(), truth.end(), n);
    truth_index_.push_back(it == truth.end() ? -1 : static_cast<int>(it - truth.begin()));
  }
  abs_error_sum_.assign(names_.size(), 0.0);
  true_sum_.assign(names_.size(), 0.0);
  true_max_.assign(names_.size(), 0.0);
}

void TrackingAccuracy::add(const PipelineFrame& f) {
  const FrameGroundTruth* gt = nullptr;
  for (const auto& c : f.cameras)
    if (c) gt = reader_.ground_truth_for(c->frame_index);
  if (!gt) return;
  std::lock_guard lock(mutex_);
  for (std::size_t c = 0; c < f.landmarks.size() && c < gt->landmarks_px.size(); ++c) {
    if (!f.cameras[c]) continue;
    ++views_;
    // The multi-view tracker places the fitted 3D face in every view with a
    // frame, the views whose own AAM fit it did not use included.
    const std::vector<glm::dvec2>& model_px = f.landmarks[c].model_px;
    const bool from_model = f.head.fitted && model_px.size() == gt->landmarks_px[c].size();
    if (!f.landmarks[c].tracked && !from_model) continue;
    ++tracked_;
    double sum = 0;
    int n = 0;
    // The same 46 iBUG points for either tracker: those with IMM partners.
    for (const LandmarkCorrespondence& k : imm_to_ibug68()) {
      const auto ib = static_cast<std::size_t>(k.ibug);
      if (!gt->landmarks_visible[c][ib]) continue;
      const Landmarks& tracked = f.landmarks[c].points;
      const glm::dvec2 m = from_model ? model_px[ib]
                                      : ibug_from_imm(k, [&](std::size_t i) { return glm::dvec2(tracked.x[i], tracked.y[i]); });
      if (!std::isfinite(m.x) || !std::isfinite(m.y)) continue;
      sum += glm::length(m - gt->landmarks_px[c][ib]);
      ++n;
    }
    if (n) landmark_px_.push_back(sum / n);
  }
  if (f.expression_fitted) {
    rotation_deg_.push_back(rotation_error_deg(f.avatar_R, gt->head_R));
    position_m_.push_back(glm::length(f.avatar_t - gt->head_t));
    rotation_by_frame_.emplace_back(gt->frame_index, rotation_deg_.back());
    ++expression_frames_;
    for (std::size_t k = 0; k < names_.size() && k < f.expression_weights.size(); ++k) {
      const int t = truth_index_[k];
      const double truth = t >= 0 && static_cast<std::size_t>(t) < gt->expression_weights.size() ? gt->expression_weights[static_cast<std::size_t>(t)] : 0.0;
      abs_error_sum_[k] += std::abs(f.expression_weights[k] - truth);
      true_sum_[k] += truth;
      true_max_[k] = std::max(true_max_[k], truth);
    }
  } else if (f.fused.source != FusedLandmarks::Source::kLost) {
    rotation_deg_.push_back(rotation_error_deg(f.fused.head_R, gt->head_R));
    position_m_.push_back(glm::length(f.fused.head_t - gt->head_t));
    rotation_by_frame_.emplace_back(gt->frame_index, rotation_deg_.back());
  }
}

AccuracySummary TrackingAccuracy::summary(std::size_t top) const {
  std::lock_guard lock(mutex_);
  AccuracySummary s;
  s.views = views_;
  s.tracked_views = tracked_;
  s.landmark_error_px_median = median(landmark_px_);
  s.head_rotation_error_deg_median = median(rotation_deg_);
  s.head_position_error_m_median = median(position_m_);
  s.expression_frames = expression_frames_;
  if (expression_frames_ == 0) return s;
  std::vector<std::size_t> order(names_.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return true_sum_[a] > true_sum_[b]; });
  const double n = static_cast<double>(expression_frames_);
  for (std::size_t i = 0; i < std::min(top, order.size()); ++i) {
    const std::size_t k = order[i];
    s.most_active.push_back({names_[k], abs_error_sum_[k] / n, true_sum_[k] / n, true_max_[k]});
    s.most_active_mean_abs_error += abs_error_sum_[k] / n;
  }
  if (!s.most_active.empty()) s.most_active_mean_abs_error /= static_cast<double>(s.most_active.size());
  return s;
}

nlohmann::json TrackingAccuracy::to_json(std::size_t top) const {
  const AccuracySummary s = summary(top);
  nlohmann::json shapes = nlohmann::json::array();
  for (const ShapeError& e : s.most_active)
    shapes.push_back({{"shape", e.name}, {"mean_abs_error", e.mean_abs_error}, {"mean_true", e.mean_true}, {"max_true", e.max_true}});
  nlohmann::json by_frame = nlohmann::json::array();
  {
    std::lock_guard lock(mutex_);
    for (const auto& [frame, deg] : rotation_by_frame_) by_frame.push_back({frame, deg});
  }
  return {{"views", s.views},
          {"head_rotation_error_deg_by_frame", by_frame},
          {"tracked_views", s.tracked_views},
          {"landmark_error_px_median", s.landmark_error_px_median},
          {"head_rotation_error_deg_median", s.head_rotation_error_deg_median},
          {"head_position_error_m_median", s.head_position_error_m_median},
          {"expression_frames", s.expression_frames},
          {"most_active_shapes", shapes},
          {"most_active_mean_abs_error", s.most_active_mean_abs_error}};
}

}  // namespace facestream
