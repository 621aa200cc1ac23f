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

/// Labels every point of `model` (positions and normals required) from the
/// 58 IMM landmarks `landmarks` (model frame, metres): kEyes, kBrows, kLips,
/// kSkin inside the face polygon, kNone elsewhere. Cost: one raster of the
/// landmarks' extent plus one lookup per point. Throws std::invalid_argument
/// if the model has no normals or the landmarks are not 58 finite points.
std::vector<std::uint8_t> label_model_points(const Surfels& model, std::span<const glm::dvec3> landmarks,
                                             const FeatureRegionConfig& regions, const ModelLabelConfig& config);

}  // namespace facestream
