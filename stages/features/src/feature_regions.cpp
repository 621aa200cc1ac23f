#include "facestream/features/feature_regions.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "facestream/core/error.h"
#include "facestream/geometry/knn.h"

namespace facestream {

FeatureRegionConfig FeatureRegionConfig::from_config(const ConfigNode& root) {
  FeatureRegionConfig c;
  const ConfigNode node = root.child("features");
  node.read("margin_rel_iod", c.margin_rel_iod);
  node.read("brow_half_thickness_rel_iod", c.brow_half_thickness_rel_iod);
  node.read("forehead_rel_iod", c.forehead_rel_iod);
  node.read("skin_weight", c.skin_weight);
  node.read("feature_weight", c.feature_weight);
  node.read("propagation_radius_rel_spacing", c.propagation_radius_rel_spacing);
  const auto non_negative = [&](const char* key, float v) {
    if (!(v >= 0.0f) || !std::isfinite(v)) node.fail(key, fmt::format("must be a finite value >= 0, got {}", v));
  };
  non_negative("margin_rel_iod", c.margin_rel_iod);
  non_negative("forehead_rel_iod", c.forehead_rel_iod);
  non_negative("propagation_radius_rel_spacing", c.propagation_radius_rel_spacing);
  if (!(c.brow_half_thickness_rel_iod > 0.0f))
    node.fail("brow_half_thickness_rel_iod", fmt::format("must be > 0, got {}", c.brow_half_thickness_rel_iod));
  for (auto [key, w] : {std::pair{"skin_weight", c.skin_weight}, std::pair{"feature_weight", c.feature_weight}})
    if (!(w > 0.0f && w <= 1.0f)) node.fail(key, fmt::format("must be in (0, 1], got {}", w));
  return c;
}

float weight_for(FeatureLabel label, const FeatureRegionConfig& config) {
  switch (label) {
    case FeatureLabel::kEyes:
    case FeatureLabel::kBrows:
    case FeatureLabel::kLips: return config.feature_weight;
    case FeatureLabel::kNone:
    case FeatureLabel::kSkin: return config.skin_weight;
  }
  return config.skin_weight;
}

namespace {

cv::Point2f point(const Landmarks& l, std::size_t i) { return {l.x[i], l.y[i]}; }

std::vector<cv::Point2f> path_points(const Landmarks& l, imm::Range range) {
  std::vector<cv::Point2f> out;
  for (std::size_t i = range.begin; i < range.begin + range.count; ++i) out.push_back(point(l, i));
  return out;
}

// A closed band of half width `half` around an open polyline: the left
// offsets forward, then the right offsets backward. Vertex normals average
// the adjacent segment normals so the band has no gaps at bends.
std::vector<cv::Point2f> band_around(const std::vector<cv::Point2f>& curve, float half) {
  const std::size_t n = curve.size();
  std::vector<cv::Point2f> normals(n);
  for (std::size_t i = 0; i < n; ++i) {
    const cv::Point2f a = curve[i == 0 ? 0 : i - 1], b = curve[i + 1 < n ? i + 1 : n - 1];
    cv::Point2f d = b - a;
    const float len = std::hypot(d.x, d.y);
    normals[i] = len > 0 ? cv::Point2f(-d.y / len, d.x / len) : cv::Point2f(0, 0);
  }
  std::vector<cv::Point2f> band;
  for (std::size_t i = 0; i < n; ++i) band.push_back(curve[i] + half * normals[i]);
  for (std::size_t i = n; i-- > 0;) band.push_back(curve[i] - half * normals[i]);
  return band;
}

// cv::fillPoly with 8 bits of sub-pixel precision, into `mask` whose pixel
// (0, 0) is the image's pixel `origin` (the shift is exact: fillPoly adds
// its offset to the fixed-point coordinates, in their units).
void fill(cv::Mat& mask, const std::vector<cv::Point2f>& polygon, cv::Point origin) {
  constexpr int kShift = 8;
  std::vector<cv::Point> fixed;
  for (const cv::Point2f& p : polygon)
    fixed.emplace_back(cvRound(p.x * (1 << kShift)), cvRound(p.y * (1 << kShift)));
  const cv::Point* pts = fixed.data();
  const int count = static_cast<int>(fixed.size());
  cv::fillPoly(mask, &pts, &count, 1, cv::Scalar(255), cv::LINE_8, kShift,
               cv::Point(-origin.x * (1 << kShift), -origin.y * (1 << kShift)));
}

// Paints `value` into `labels` where the polygons, dilated by margin_px,
// cover it. Only the polygons' bounds widened by the dilation (and two
// pixels for the sub-pixel fill) can be covered, so the fill and the
// dilation run on that window alone: the same pixels as on the whole image
// (the dilation's border adds nothing to a maximum, as the zeros outside
// the window would not).
void paint_region(cv::Mat& labels, const std::vector<std::vector<cv::Point2f>>& polygons, float margin_px,
                  FeatureLabel value) {
  const int r = static_cast<int>(std::lround(margin_px));
  float x0 = std::numeric_limits<float>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (const auto& polygon : polygons)
    for (const cv::Point2f& p : polygon) {
      x0 = std::min(x0, p.x);
      y0 = std::min(y0, p.y);
      x1 = std::max(x1, p.x);
      y1 = std::max(y1, p.y);
    }
  if (!(x0 <= x1 && y0 <= y1)) return;
  const int pad = std::max(r, 0) + 2;
  const auto clamp_to = [](float v, int hi) { return static_cast<int>(std::clamp(v, -1.0f, static_cast<float>(hi))); };
  const int left = std::max(0, clamp_to(std::floor(x0), labels.cols) - pad);
  const int top = std::max(0, clamp_to(std::floor(y0), labels.rows) - pad);
  const int right = std::min(labels.cols, clamp_to(std::ceil(x1), labels.cols) + pad + 1);
  const int bottom = std::min(labels.rows, clamp_to(std::ceil(y1), labels.rows) + pad + 1);
  if (left >= right || top >= bottom) return;
  const cv::Rect window(left, top, right - left, bottom - top);
  cv::Mat mask = cv::Mat::zeros(window.size(), CV_8U);
  for (const auto& polygon : polygons) fill(mask, polygon, window.tl());
  if (r > 0) cv::dilate(mask, mask, cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * r + 1, 2 * r + 1}));
  labels(window).setTo(static_cast<int>(value), mask);
}

int rank(std::uint8_t label) {
  switch (static_cast<FeatureLabel>(label)) {
    case FeatureLabel::kNone: return 0;
    case FeatureLabel::kSkin: return 1;
    default: return 2;
  }
}

}  // namespace

FeaturePolygons feature_polygons(const Landmarks& landmarks, const FeatureRegionConfig& config) {
  if (landmarks.size() != imm::kPointCount)
    precondition_failed("feature_polygons: need {} IMM landmarks, got {}", imm::kPointCount, landmarks.size());
  for (std::size_t i = 0; i < landmarks.size(); ++i)
    if (!std::isfinite(landmarks.x[i]) || !std::isfinite(landmarks.y[i]))
      precondition_failed("feature_polygons: landmark {} is not finite", i);
  FeaturePolygons p;
  const cv::Point2f a = point(landmarks, imm::kLeftEyeOuterCorner), b = point(landmarks, imm::kRightEyeOuterCorner);
  p.inter_ocular_px = std::hypot(a.x - b.x, a.y - b.y);
  if (!(p.inter_ocular_px > 1e-3f)) precondition_failed("feature_polygons: the outer eye corners coincide");
  p.eyes = {path_points(landmarks, imm::kLeftEye), path_points(landmarks, imm::kRightEye)};
  const float half = config.brow_half_thickness_rel_iod * p.inter_ocular_px;
  p.brows = {band_around(path_points(landmarks, imm::kLeftBrow), half),
             band_around(path_points(landmarks, imm::kRightBrow), half)};
  p.lips = path_points(landmarks, imm::kMouth);
  // "Up" on the face: perpendicular to the eye axis, pointing away from the mouth.
  cv::Point2f up(-(b.y - a.y), b.x - a.x);
  up *= 1.0f / std::hypot(up.x, up.y);
  const cv::Point2f eyes_mid = 0.5f * (a + b);
  const cv::Point2f mouth_mid = 0.5f * (point(landmarks, imm::kMouthCornerA) + point(landmarks, imm::kMouthCornerB));
  if ((eyes_mid - mouth_mid).dot(up) < 0) up = -up;
  std::vector<cv::Point2f> all;
  for (std::size_t i = 0; i < landmarks.size(); ++i) all.push_back(point(landmarks, i));
  for (imm::Range brow : {imm::kLeftBrow, imm::kRightBrow})
    for (std::size_t i = brow.begin; i < brow.begin + brow.count; ++i)
      all.push_back(point(landmarks, i) + config.forehead_rel_iod * p.inter_ocular_px * up);
  cv::convexHull(all, p.face);
  return p;
}

cv::Mat rasterize_feature_labels(const FeaturePolygons& polygons, cv::Size size, const FeatureRegionConfig& config) {
  const float margin = config.margin_rel_iod * polygons.inter_ocular_px;
  cv::Mat labels(size, CV_8U, cv::Scalar(static_cast<int>(FeatureLabel::kNone)));
  paint_region(labels, {polygons.face}, 0.0f, FeatureLabel::kSkin);
  // Later regions win where dilated regions touch: lips and eyes are the
  // smallest and matter most, so they are painted last.
  paint_region(labels, polygons.brows, margin, FeatureLabel::kBrows);
  paint_region(labels, polygons.eyes, margin, FeatureLabel::kEyes);
  paint_region(labels, {polygons.lips}, margin, FeatureLabel::kLips);
  return labels;
}

LabellingStats label_points(Surfels& cloud, std::span<const LabelledView> views, const FeatureRegionConfig& config) {
  cloud.validate();
  const std::size_t n = cloud.size();
  if (n == 0) precondition_failed("label_points: empty cloud");
  std::vector<std::uint8_t> labels(n, static_cast<std::uint8_t>(FeatureLabel::kNone));
  std::vector<char> seen(n, 0);
  for (std::size_t v = 0; v < views.size(); ++v) {
    const LabelledView& view = views[v];
    if (view.labels.type() != CV_8UC1 || view.point_index.type() != CV_32SC1 || view.labels.size() != view.point_index.size())
      precondition_failed("label_points: view {} needs a CV_8UC1 label image and a CV_32SC1 index image of one size", v);
    for (int y = 0; y < view.point_index.rows; ++y) {
      const std::int32_t* index = view.point_index.ptr<std::int32_t>(y);
      const std::uint8_t* label = view.labels.ptr<std::uint8_t>(y);
      for (int x = 0; x < view.point_index.cols; ++x) {
        const std::int32_t i = index[x];
        if (i < 0) continue;
        if (static_cast<std::size_t>(i) >= n)
          precondition_failed("label_points: view {} names point {} of a {}-point cloud", v, i, n);
        seen[i] = 1;
        if (rank(label[x]) > rank(labels[i])) labels[i] = label[x];
      }
    }
  }
  LabellingStats stats;
  std::vector<std::uint32_t> seen_ids, unseen_ids;
  for (std::uint32_t i = 0; i < n; ++i) (seen[i] ? seen_ids : unseen_ids).push_back(i);
  stats.seen = seen_ids.size();
  if (config.propagation_radius_rel_spacing > 0 && !seen_ids.empty() && !unseen_ids.empty() && n >= 2) {
    // Typical spacing of the whole cloud: the median nearest-neighbour
    // distance of a deterministic subsample (the median ignores stray points;
    // a full nearest-neighbour pass is not needed for one scalar).
    const KnnIndex all(cloud.positions);
    const std::size_t step = std::max<std::size_t>(1, n / 20000);
    std::vector<float> spacing;
    std::uint32_t idx[2];
    float d2[2];
    for (std::size_t i = 0; i < n; i += step)
      if (all.nearest(cloud.positions[i], 2, idx, d2) == 2) spacing.push_back(std::sqrt(d2[1]));
    std::nth_element(spacing.begin(), spacing.begin() + spacing.size() / 2, spacing.end());
    const float radius = config.propagation_radius_rel_spacing * spacing[spacing.size() / 2];
    stats.propagation_radius_m = radius;
    std::vector<glm::vec3> seen_positions(seen_ids.size()), unseen_positions(unseen_ids.size());
    for (std::size_t k = 0; k < seen_ids.size(); ++k) seen_positions[k] = cloud.positions[seen_ids[k]];
    for (std::size_t k = 0; k < unseen_ids.size(); ++k) unseen_positions[k] = cloud.positions[unseen_ids[k]];
    const KnnIndex seen_index(seen_positions);
    std::vector<std::uint32_t> nearest;
    std::vector<float> nearest_d2;
    seen_index.nearest_batch(unseen_positions, 1, nearest, nearest_d2);
    for (std::size_t k = 0; k < unseen_ids.size(); ++k) {
      if (nearest_d2[k] > radius * radius) continue;
      const std::uint8_t inherited = labels[seen_ids[nearest[k]]];
      labels[unseen_ids[k]] = inherited;
      if (inherited != static_cast<std::uint8_t>(FeatureLabel::kNone)) ++stats.inherited;
    }
  }
  apply_labels(cloud, labels, config);
  for (std::uint8_t l : cloud.labels) ++stats.points_per_label[std::min<std::size_t>(l, 4)];
  return stats;
}

std::vector<std::uint32_t> apply_labels(Surfels& cloud, std::span<const std::uint8_t> labels,
                                        const FeatureRegionConfig& config) {
  cloud.validate();
  if (labels.size() != cloud.size())
    precondition_failed("apply_labels: {} labels for {} points", labels.size(), cloud.size());
  if (!cloud.has_weights()) cloud.weights.assign(cloud.size(), 1.0f);
  if (!cloud.has_labels()) cloud.labels.assign(cloud.size(), static_cast<std::uint8_t>(FeatureLabel::kNone));
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i) {
    const float w = weight_for(static_cast<FeatureLabel>(labels[i]), config);
    cloud.labels[i] = labels[i];
    if (cloud.weights[i] != w) {
      cloud.weights[i] = w;
      changed.push_back(i);
    }
  }
  return changed;
}

std::vector<std::uint32_t> apply_partial_weights(std::vector<float>& weights, std::span<const std::uint32_t> visited,
                                                 std::span<const std::uint8_t> labels,
                                                 std::vector<std::uint32_t>& featured, const FeatureRegionConfig& config) {
  const std::size_t n = weights.size();
  if (labels.size() != visited.size())
    precondition_failed("apply_partial_weights: {} labels for {} visited points", labels.size(), visited.size());
  for (std::uint32_t i : visited)
    if (i >= n) precondition_failed("apply_partial_weights: visited point {} of {}", i, n);
  for (std::uint32_t i : featured)
    if (i >= n) precondition_failed("apply_partial_weights: featured point {} of {}", i, n);
  // The old feature points are marked (weights are > 0), the visited points
  // take their new weights, then the marked points not visited fall back to
  // skin. A visited point that was not marked weighed skin before; one that
  // was is compared with its old weight at the end.
  constexpr float kWasFeatured = -1.0f;
  std::vector<float> was(featured.size());
  for (std::size_t k = 0; k < featured.size(); ++k) {
    was[k] = weights[featured[k]];
    weights[featured[k]] = kWasFeatured;
  }
  std::vector<std::uint32_t> changed, now_featured;
  for (std::size_t k = 0; k < visited.size(); ++k) {
    const std::uint32_t i = visited[k];
    const float w = weight_for(static_cast<FeatureLabel>(labels[k]), config);
    if (weights[i] != kWasFeatured && w != config.skin_weight) changed.push_back(i);
    weights[i] = w;
    if (w != config.skin_weight) now_featured.push_back(i);
  }
  for (std::size_t k = 0; k < featured.size(); ++k) {
    float& w = weights[featured[k]];
    if (w == kWasFeatured) w = config.skin_weight;
    if (w != was[k]) changed.push_back(featured[k]);
  }
  std::sort(changed.begin(), changed.end());
  featured = std::move(now_featured);
  return changed;
}

}  // namespace facestream
