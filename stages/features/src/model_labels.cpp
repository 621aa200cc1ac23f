#include "facestream/features/model_labels.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <opencv2/core.hpp>

namespace facestream {

ModelLabelConfig ModelLabelConfig::from_config(const ConfigNode& node) {
  ModelLabelConfig c;
  node.read("resolution_mm", c.resolution_mm);
  node.read("min_facing", c.min_facing);
  node.read("depth_margin_m", c.depth_margin_m);
  node.reject_unknown_keys();
  if (!(c.resolution_mm > 0 && c.resolution_mm <= 10)) node.fail("resolution_mm", "must be in (0, 10]");
  if (!(c.min_facing >= -1 && c.min_facing <= 1)) node.fail("min_facing", "must be in [-1, 1]");
  if (!(c.depth_margin_m >= 0)) node.fail("depth_margin_m", "must be >= 0");
  return c;
}

std::vector<std::uint8_t> label_model_points(const Surfels& model, std::span<const glm::dvec3> landmarks,
                                             const FeatureRegionConfig& regions, const ModelLabelConfig& config) {
  if (!model.has_normals()) throw std::invalid_argument("label_model_points: the model has no normals");
  if (landmarks.size() != imm::kPointCount)
    throw std::invalid_argument("label_model_points: expected 58 IMM landmarks, got " + std::to_string(landmarks.size()));
  const double px_per_m = 1000.0 / config.resolution_mm;
  double min_x = std::numeric_limits<double>::infinity(), min_y = min_x, max_x = -min_x, max_y = -min_x;
  double min_z = std::numeric_limits<double>::infinity();
  for (const glm::dvec3& p : landmarks) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      throw std::invalid_argument("label_model_points: a landmark is not finite");
    min_x = std::min(min_x, p.x);
    max_x = std::max(max_x, p.x);
    min_y = std::min(min_y, -p.y);
    max_y = std::max(max_y, -p.y);
    min_z = std::min(min_z, p.z);
  }
  // The face polygon reaches above the brows by forehead_rel_iod and every
  // region is dilated: pad the raster by the landmarks' extent.
  const double pad = 0.5 * std::max(max_x - min_x, max_y - min_y) + 0.01;
  const double ox = min_x - pad, oy = min_y - pad;
  const int w = static_cast<int>(std::ceil((max_x - min_x + 2 * pad) * px_per_m)) + 1;
  const int h = static_cast<int>(std::ceil((max_y - min_y + 2 * pad) * px_per_m)) + 1;
  Landmarks frontal;
  frontal.x.resize(imm::kPointCount);
  frontal.y.resize(imm::kPointCount);
  for (std::size_t i = 0; i < imm::kPointCount; ++i) {
    frontal.x[i] = static_cast<float>((landmarks[i].x - ox) * px_per_m);
    frontal.y[i] = static_cast<float>((-landmarks[i].y - oy) * px_per_m);
  }
  const cv::Mat raster = rasterize_feature_labels(feature_polygons(frontal, regions), cv::Size(w, h), regions);

  std::vector<std::uint8_t> labels(model.size(), static_cast<std::uint8_t>(FeatureLabel::kNone));
  const double z_limit = min_z - config.depth_margin_m;
  for (std::size_t i = 0; i < model.size(); ++i) {
    const glm::vec3 p = model.positions[i];
    if (model.normals[i].z < config.min_facing || p.z < z_limit) continue;
    const int x = static_cast<int>(std::lround((p.x - ox) * px_per_m));
    const int y = static_cast<int>(std::lround((-p.y - oy) * px_per_m));
    if (x < 0 || y < 0 || x >= w || y >= h) continue;
    labels[i] = raster.at<std::uint8_t>(y, x);
  }
  return labels;
}

}  // namespace facestream
