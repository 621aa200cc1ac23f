// Feature labels on a head-frame point model from 3D landmarks.
//
// The streaming twin of label_points(): there the regions are drawn in each
// rendered view and carried onto the points through the renderer's
// point-index image; here the fused landmarks are already in the model
// (head) frame, so the regions are drawn once in the model's frontal plane
// and every point looks its label up there. Frontal plane: q = (x, −y) of
// the model frame (+y up, the face looks down +z), rasterised at
// `resolution_mm`. Only points that face the front (n_z ≥ min_facing) and
// lie no deeper than `depth_margin_m` behind the deepest landmark can take a
// label, so the back of the head and the ears never do.
//
// Inputs: a Surfels model (positions and normals, model frame) and 58 IMM
// landmarks in the same frame. Output: one FeatureLabel per point.
// YAML: `features.model_frame` of the pipeline config (ModelLabelConfig);
// region shapes come from FeatureRegionConfig.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "facestream/core/config.h"
#include "facestream/features/feature_regions.h"
#include "facestream/geometry/surfels.h"

namespace facestream {

struct ModelLabelConfig {
  float resolution_mm = 1.0f;     ///< model_frame.resolution_mm: frontal raster pixel size, (0, 10]
  float min_facing = 0.1f;        ///< model_frame.min_facing: least n_z (cosine to +z) of a labelled point, [−1, 1]
  float depth_margin_m = 0.035f;  ///< model_frame.depth_margin_m: how far behind the deepest landmark a point may be, ≥ 0
  /// Reads `model_frame` (every key optional; unknown keys are errors).
  static ModelLabelConfig from_config(const ConfigNode& node);
};

/// The frontal label raster of one set of landmarks and the lookup that
/// carries it onto points: label_model_points() for every point, or for the
/// few a caller knows can take a feature label (the streaming weight stage
/// labels only the points inside feature_bounds(), see FrontalPointIndex and
/// DeformableFaceModel::deform_within).
class FrontalLabelRaster {
 public:
  /// Draws the regions of the 58 IMM landmarks `landmarks` (model frame,
  /// metres). Throws std::invalid_argument if they are not 58 finite points.
  FrontalLabelRaster(std::span<const glm::dvec3> landmarks, const FeatureRegionConfig& regions,
                     const ModelLabelConfig& config);

  /// The label of a point at `position` with unit normal `normal` (model
  /// frame): kNone if it faces away (n_z < min_facing), lies deeper than
  /// depth_margin_m behind the deepest landmark or off the raster, else the
  /// raster's label at its pixel.
  std::uint8_t label(const glm::vec3& position, const glm::vec3& normal) const {
    if (normal.z < min_facing_ || position.z < z_limit_) return static_cast<std::uint8_t>(FeatureLabel::kNone);
    const long x = std::lround((position.x - ox_) * px_per_m_);
    const long y = std::lround((-position.y - oy_) * px_per_m_);
    if (x < 0 || y < 0 || x >= raster_.cols || y >= raster_.rows) return static_cast<std::uint8_t>(FeatureLabel::kNone);
    return raster_.ptr<std::uint8_t>(static_cast<int>(y))[x];
  }

  /// Model-frame bounds outside which label() gives no feature label (only
  /// kSkin or kNone, which weigh the same): one box per group of the
  /// raster's feature pixels (eyes with brows, lips; a group without pixels
  /// has none). x and y span the group's pixels, widened by one pixel on
  /// each side for the rounding to pixels; z starts a pixel before the depth
  /// limit and max.z is +inf.
  std::span<const Bounds> feature_bounds() const noexcept { return {feature_bounds_.data(), feature_bound_count_}; }

  /// The raster: FeatureLabel values, column = (x − origin x)·px_per_m, row = (−y − origin y)·px_per_m.
  const cv::Mat& raster() const noexcept { return raster_; }

 private:
  cv::Mat raster_;
  double ox_ = 0, oy_ = 0, px_per_m_ = 1;
  double z_limit_ = 0;
  float min_facing_ = 0;
  std::array<Bounds, 2> feature_bounds_{};
  std::size_t feature_bound_count_ = 0;
};

/// Labels every point of `model` (positions and normals required) from the
/// 58 IMM landmarks `landmarks` (model frame, metres): kEyes, kBrows, kLips,
/// kSkin inside the face polygon, kNone elsewhere. Cost: one raster of the
/// landmarks' extent plus one lookup per point. Throws std::invalid_argument
/// if the model has no normals or the landmarks are not 58 finite points.
std::vector<std::uint8_t> label_model_points(const Surfels& model, std::span<const glm::dvec3> landmarks,
                                             const FeatureRegionConfig& regions, const ModelLabelConfig& config);

/// The points of a fixed model that can take a label, bucketed by their
/// frontal position, so that the few inside a FrontalLabelRaster's
/// feature_bounds() are found without visiting the rest: points facing
/// away (n_z < min_facing) never take one and are left out once, the others
/// sit in square cells of the (x, y) plane.
class FrontalPointIndex {
 public:
  /// Indexes `model` (positions and normals required, else
  /// std::invalid_argument) with cells of `cell_m` metres (> 0).
  FrontalPointIndex(const Surfels& model, const ModelLabelConfig& config, float cell_m = 0.01f);
  /// Writes to `out` (cleared first) every indexed point whose cell meets
  /// one of `bounds` in x and y: a superset of the front-facing points
  /// inside them (z is not tested), each once, ascending within a cell.
  void points_within(std::span<const Bounds> bounds, std::vector<std::uint32_t>& out) const;
  std::size_t size() const noexcept { return points_.size(); }

 private:
  float cell_m_;
  float origin_x_ = 0, origin_y_ = 0;
  int cols_ = 0, rows_ = 0;
  std::vector<std::uint32_t> cell_start_;  ///< rows_·cols_ + 1 offsets into points_, row-major
  std::vector<std::uint32_t> points_;      ///< point indices grouped by cell
};

}  // namespace facestream
