#include "facestream/features/model_labels.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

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

FrontalLabelRaster::FrontalLabelRaster(std::span<const glm::dvec3> landmarks, const FeatureRegionConfig& regions,
                                       const ModelLabelConfig& config)
    : min_facing_(config.min_facing) {
  if (landmarks.size() != imm::kPointCount)
    throw std::invalid_argument("FrontalLabelRaster: expected 58 IMM landmarks, got " + std::to_string(landmarks.size()));
  px_per_m_ = 1000.0 / config.resolution_mm;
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
  ox_ = min_x - pad;
  oy_ = min_y - pad;
  const int w = static_cast<int>(std::ceil((max_x - min_x + 2 * pad) * px_per_m_)) + 1;
  const int h = static_cast<int>(std::ceil((max_y - min_y + 2 * pad) * px_per_m_)) + 1;
  Landmarks frontal;
  frontal.x.resize(imm::kPointCount);
  frontal.y.resize(imm::kPointCount);
  for (std::size_t i = 0; i < imm::kPointCount; ++i) {
    frontal.x[i] = static_cast<float>((landmarks[i].x - ox_) * px_per_m_);
    frontal.y[i] = static_cast<float>((-landmarks[i].y - oy_) * px_per_m_);
  }
  raster_ = rasterize_feature_labels(feature_polygons(frontal, regions), cv::Size(w, h), regions);
  z_limit_ = min_z - config.depth_margin_m;

  // The pixel bounds of each feature group, from one pass over the raster.
  constexpr int kGroups = 2;
  const auto group_of = [](std::uint8_t label) {
    switch (static_cast<FeatureLabel>(label)) {
      case FeatureLabel::kEyes:
      case FeatureLabel::kBrows: return 0;
      case FeatureLabel::kLips: return 1;
      default: return -1;
    }
  };
  std::array<int, kGroups> x0, y0, x1, y1;
  x0.fill(w);
  y0.fill(h);
  x1.fill(-1);
  y1.fill(-1);
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* row = raster_.ptr<std::uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      if (row[x] < static_cast<std::uint8_t>(FeatureLabel::kEyes)) continue;
      const int g = group_of(row[x]);
      if (g < 0) continue;
      x0[g] = std::min(x0[g], x);
      x1[g] = std::max(x1[g], x);
      y0[g] = std::min(y0[g], y);
      y1[g] = std::max(y1[g], y);
    }
  }
  // A point reaches pixel column c when (x − ox)·px_per_m rounds to c, i.e.
  // lies within half a pixel of it: one pixel of slack on each side covers
  // that and the float rounding of the bounds themselves.
  const double px = 1.0 / px_per_m_;
  for (int g = 0; g < kGroups; ++g) {
    if (x1[g] < 0) continue;
    Bounds& b = feature_bounds_[feature_bound_count_++];
    b.min.x = static_cast<float>(ox_ + (x0[g] - 1) * px);
    b.max.x = static_cast<float>(ox_ + (x1[g] + 1) * px);
    b.min.y = static_cast<float>(-(oy_ + (y1[g] + 1) * px));
    b.max.y = static_cast<float>(-(oy_ + (y0[g] - 1) * px));
    b.min.z = static_cast<float>(z_limit_ - px);
    b.max.z = std::numeric_limits<float>::infinity();
  }
}

std::vector<std::uint8_t> label_model_points(const Surfels& model, std::span<const glm::dvec3> landmarks,
                                             const FeatureRegionConfig& regions, const ModelLabelConfig& config) {
  if (!model.has_normals()) throw std::invalid_argument("label_model_points: the model has no normals");
  const FrontalLabelRaster raster(landmarks, regions, config);
  std::vector<std::uint8_t> labels(model.size());
  for (std::size_t i = 0; i < model.size(); ++i) labels[i] = raster.label(model.positions[i], model.normals[i]);
  return labels;
}

FrontalPointIndex::FrontalPointIndex(const Surfels& model, const ModelLabelConfig& config, float cell_m)
    : cell_m_(cell_m) {
  if (!model.has_normals()) throw std::invalid_argument("FrontalPointIndex: the model has no normals");
  if (!(cell_m > 0)) throw std::invalid_argument("FrontalPointIndex: the cell size must be > 0");
  std::vector<std::uint32_t> facing;
  for (std::uint32_t i = 0; i < model.size(); ++i)
    if (!(model.normals[i].z < config.min_facing)) facing.push_back(i);  // as FrontalLabelRaster::label
  if (facing.empty()) {
    cell_start_.assign(1, 0);
    return;
  }
  float min_x = std::numeric_limits<float>::infinity(), min_y = min_x, max_x = -min_x, max_y = -min_x;
  for (std::uint32_t i : facing) {
    min_x = std::min(min_x, model.positions[i].x);
    max_x = std::max(max_x, model.positions[i].x);
    min_y = std::min(min_y, model.positions[i].y);
    max_y = std::max(max_y, model.positions[i].y);
  }
  if (!std::isfinite(min_x) || !std::isfinite(max_x) || !std::isfinite(min_y) || !std::isfinite(max_y))
    throw std::invalid_argument("FrontalPointIndex: a point is not finite");
  origin_x_ = min_x;
  origin_y_ = min_y;
  cols_ = static_cast<int>((max_x - min_x) / cell_m) + 1;
  rows_ = static_cast<int>((max_y - min_y) / cell_m) + 1;
  const auto cell_of = [&](std::uint32_t i) {
    const int c = std::min(cols_ - 1, static_cast<int>((model.positions[i].x - origin_x_) / cell_m_));
    const int r = std::min(rows_ - 1, static_cast<int>((model.positions[i].y - origin_y_) / cell_m_));
    return static_cast<std::size_t>(r) * static_cast<std::size_t>(cols_) + static_cast<std::size_t>(c);
  };
  // Counting sort by cell, stable: ascending point order within a cell.
  cell_start_.assign(static_cast<std::size_t>(rows_) * static_cast<std::size_t>(cols_) + 1, 0);
  for (std::uint32_t i : facing) ++cell_start_[cell_of(i) + 1];
  for (std::size_t k = 1; k < cell_start_.size(); ++k) cell_start_[k] += cell_start_[k - 1];
  points_.resize(facing.size());
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::uint32_t i : facing) points_[fill[cell_of(i)]++] = i;
}

void FrontalPointIndex::points_within(std::span<const Bounds> bounds, std::vector<std::uint32_t>& out) const {
  out.clear();
  if (points_.empty()) return;
  // Cells are clamped at the grid's edges as the points were.
  const auto cell = [&](float v, float origin, int count) {
    const float c = std::floor((v - origin) / cell_m_);
    return static_cast<int>(std::clamp(c, 0.0f, static_cast<float>(count - 1)));
  };
  struct CellBox {
    int c0, c1, r0, r1;
  };
  std::vector<CellBox> boxes;
  for (const Bounds& b : bounds)
    if (b.min.x <= b.max.x && b.min.y <= b.max.y)
      boxes.push_back({cell(b.min.x, origin_x_, cols_), cell(b.max.x, origin_x_, cols_), cell(b.min.y, origin_y_, rows_),
                       cell(b.max.y, origin_y_, rows_)});
  std::vector<std::pair<int, int>> runs;
  for (int r = 0; r < rows_; ++r) {
    // The boxes' column runs on this row, merged so that no cell is visited twice.
    runs.clear();
    for (const CellBox& b : boxes)
      if (r >= b.r0 && r <= b.r1) runs.emplace_back(b.c0, b.c1);
    if (runs.empty()) continue;
    std::sort(runs.begin(), runs.end());
    const std::size_t row = static_cast<std::size_t>(r) * static_cast<std::size_t>(cols_);
    int c0 = runs[0].first, c1 = runs[0].second;
    const auto emit = [&] {
      out.insert(out.end(), points_.begin() + cell_start_[row + static_cast<std::size_t>(c0)],
                 points_.begin() + cell_start_[row + static_cast<std::size_t>(c1) + 1]);
    };
    for (std::size_t k = 1; k < runs.size(); ++k) {
      if (runs[k].first <= c1 + 1) {
        c1 = std::max(c1, runs[k].second);
        continue;
      }
      emit();
      c0 = runs[k].first;
      c1 = runs[k].second;
    }
    emit();
  }
}

}  // namespace facestream
