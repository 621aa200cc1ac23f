#include "facestream/runtime/tracking_accuracy.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>

#include "facestream/aam/landmarks.h"
#include "facestream/core/error.h"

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

nlohmann::json optional_json(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }

}  // namespace

std::optional<double> pearson_r(const std::vector<double>& x, const std::vector<double>& y) {
  if (x.size() != y.size() || x.size() < 2) return std::nullopt;
  const double n = static_cast<double>(x.size());
  const double mx = std::accumulate(x.begin(), x.end(), 0.0) / n, my = std::accumulate(y.begin(), y.end(), 0.0) / n;
  double sxy = 0, sxx = 0, syy = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (x[i] - mx) * (y[i] - my);
    sxx += (x[i] - mx) * (x[i] - mx);
    syy += (y[i] - my) * (y[i] - my);
  }
  // A constant trace (an estimate stuck at 0, a shape the recording never
  // moves) has no correlation; rounding leaves ~1e-30 rather than 0.
  if (sxx <= 1e-24 * n || syy <= 1e-24 * n) return std::nullopt;
  return std::clamp(sxy / std::sqrt(sxx * syy), -1.0, 1.0);
}

double percentile_nearest_rank(std::vector<double> values, double p) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double rank = std::ceil(std::clamp(p, 0.0, 100.0) / 100.0 * static_cast<double>(values.size()));
  return values[static_cast<std::size_t>(std::max(1.0, rank)) - 1];
}

std::optional<double> neutral_max_off_weight(const std::vector<std::vector<double>>& truth,
                                             const std::vector<std::vector<double>>& fitted, double off_below,
                                             std::size_t& neutral_frames) {
  neutral_frames = 0;
  std::optional<double> worst;
  for (std::size_t f = 0; f < truth.size() && f < fitted.size(); ++f) {
    const auto& t = truth[f];
    if (std::any_of(t.begin(), t.end(), [&](double w) { return w >= off_below; })) continue;
    ++neutral_frames;
    for (std::size_t k = 0; k < fitted[f].size() && k < t.size(); ++k)
      worst = std::max(worst.value_or(fitted[f][k]), fitted[f][k]);
  }
  return worst;
}

void require_same_cameras(const SequenceReader& truth, const std::vector<std::string>& camera_ids, const std::string& what) {
  std::vector<std::string> recorded;
  for (const SequenceCamera& c : truth.description().cameras) recorded.push_back(c.camera.id);
  if (recorded != camera_ids)
    fail(ErrorCode::kConfig, "{}: the recording's cameras are [{}], the pipeline's [{}]: they must be the same, in the same order",
         what, fmt::join(recorded, ", "), fmt::join(camera_ids, ", "));
}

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
    std::vector<double> fitted(names_.size(), 0.0), truth_row(names_.size(), 0.0);
    std::vector<std::uint8_t> used(gt->expression_weights.size(), 0);
    for (std::size_t k = 0; k < names_.size() && k < f.expression_weights.size(); ++k) {
      const int t = truth_index_[k];
      const bool known = t >= 0 && static_cast<std::size_t>(t) < gt->expression_weights.size();
      const double truth = known ? gt->expression_weights[static_cast<std::size_t>(t)] : 0.0;
      if (known) used[static_cast<std::size_t>(t)] = 1;
      abs_error_sum_[k] += std::abs(f.expression_weights[k] - truth);
      true_sum_[k] += truth;
      true_max_[k] = std::max(true_max_[k], truth);
      fitted[k] = f.expression_weights[k];
      truth_row[k] = truth;
    }
    // The ground truth's shapes the pipeline does not fit still decide
    // whether the face is at rest: appended after names_' own.
    for (std::size_t t = 0; t < used.size(); ++t)
      if (!used[t]) truth_row.push_back(gt->expression_weights[t]);
    expression_frame_.push_back(gt->frame_index);
    fitted_by_frame_.push_back(std::move(fitted));
    truth_by_frame_.push_back(std::move(truth_row));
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
  s.landmark_error_px_p95 = percentile_nearest_rank(landmark_px_, 95.0);
  s.head_rotation_error_deg_median = median(rotation_deg_);
  s.head_rotation_error_deg_max = rotation_deg_.empty() ? 0.0 : *std::max_element(rotation_deg_.begin(), rotation_deg_.end());
  s.head_position_error_m_median = median(position_m_);
  s.expression_frames = expression_frames_;
  if (expression_frames_ == 0) return s;
  s.neutral_max_off_weight = neutral_max_off_weight(truth_by_frame_, fitted_by_frame_, kShapeOffBelow, s.neutral_frames);
  std::vector<std::size_t> order(names_.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return true_sum_[a] > true_sum_[b]; });
  const double n = static_cast<double>(expression_frames_);
  for (std::size_t i = 0; i < std::min(top, order.size()); ++i) {
    const std::size_t k = order[i];
    std::vector<double> fitted, truth;
    for (std::size_t f = 0; f < fitted_by_frame_.size(); ++f) {
      fitted.push_back(fitted_by_frame_[f][k]);
      truth.push_back(truth_by_frame_[f][k]);
    }
    s.most_active.push_back({names_[k], abs_error_sum_[k] / n, true_sum_[k] / n, true_max_[k], pearson_r(fitted, truth)});
    s.most_active_mean_abs_error += abs_error_sum_[k] / n;
  }
  if (!s.most_active.empty()) s.most_active_mean_abs_error /= static_cast<double>(s.most_active.size());
  return s;
}

nlohmann::json TrackingAccuracy::to_json(std::size_t top) const {
  const AccuracySummary s = summary(top);
  nlohmann::json shapes = nlohmann::json::array();
  for (const ShapeError& e : s.most_active)
    shapes.push_back({{"shape", e.name}, {"mean_abs_error", e.mean_abs_error}, {"mean_true", e.mean_true},
                      {"max_true", e.max_true}, {"pearson_r", optional_json(e.pearson_r)}});
  nlohmann::json by_frame = nlohmann::json::array();
  {
    std::lock_guard lock(mutex_);
    for (const auto& [frame, deg] : rotation_by_frame_) by_frame.push_back({frame, deg});
  }
  return {{"views", s.views},
          {"head_rotation_error_deg_by_frame", by_frame},
          {"tracked_views", s.tracked_views},
          {"landmark_error_px_median", s.landmark_error_px_median},
          {"landmark_error_px_p95", s.landmark_error_px_p95},
          {"head_rotation_error_deg_median", s.head_rotation_error_deg_median},
          {"head_rotation_error_deg_max", s.head_rotation_error_deg_max},
          {"head_position_error_m_median", s.head_position_error_m_median},
          {"expression_frames", s.expression_frames},
          {"most_active_shapes", shapes},
          {"most_active_mean_abs_error", s.most_active_mean_abs_error},
          {"neutral_frames", s.neutral_frames},
          {"neutral_max_off_weight", optional_json(s.neutral_max_off_weight)}};
}

AccuracyTraces TrackingAccuracy::traces() const {
  std::lock_guard lock(mutex_);
  AccuracyTraces t;
  for (const auto& [frame, deg] : rotation_by_frame_) {
    t.rotation_frame.push_back(static_cast<double>(frame));
    t.rotation_error_deg.push_back(deg);
  }
  t.names = names_;
  t.fitted.assign(names_.size(), {});
  t.truth.assign(names_.size(), {});
  for (std::size_t f = 0; f < expression_frame_.size(); ++f) {
    t.expression_frame.push_back(static_cast<double>(expression_frame_[f]));
    for (std::size_t k = 0; k < names_.size(); ++k) {
      t.fitted[k].push_back(fitted_by_frame_[f][k]);
      t.truth[k].push_back(truth_by_frame_[f][k]);
    }
  }
  return t;
}

}  // namespace facestream
