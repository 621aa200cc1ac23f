// Feature regions (eyes, brows, lips) from fitted landmarks, projected back
// onto the 3D points that the renderer showed at each pixel.
//
// Kim et al. 2012, section III: the detected facial features get weight
// w = 0.5 and the rest of the face w = 1, so spectral sampling puts about 4×
// the density on them. This stage turns 2D landmarks into per-point labels
// and weights:
//   landmarks (IMM 58, per view) → region polygons (closed eye and lip
//   contours; brows, which IMM marks as open 5-point curves, thickened),
//   dilated by a margin → a label image per view → through the renderer's
//   point-index image onto the visible points → unseen points within a 3D
//   radius of labelled points inherit the nearest labelled point's label.
//
// Inputs: Landmarks per view (stages/aam), point-index images (gpu/).
// Outputs: Surfels::labels (FeatureLabel) and Surfels::weights.
// Config: a `features:` section (configs/feature-adaptive.yaml, and
// pipeline.features in configs/demo.yaml and the avatar configs).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"
#include "facestream/geometry/surfels.h"

namespace facestream {

struct FeatureRegionConfig {
  /// features.margin_rel_iod: dilation of every region, as a fraction of the
  /// inter-ocular (outer eye corner) distance, ≥ 0. Fits are off by a few
  /// pixels; a margin keeps the eyelid and lip border inside the region.
  float margin_rel_iod = 0.05f;
  /// features.brow_half_thickness_rel_iod: half thickness of the band around
  /// IMM's open brow curve, as a fraction of the inter-ocular distance, > 0.
  float brow_half_thickness_rel_iod = 0.06f;
  /// features.forehead_rel_iod: how far above the brows the face (skin)
  /// region extends, as a fraction of the inter-ocular distance, ≥ 0.
  float forehead_rel_iod = 0.6f;
  /// features.skin_weight / feature_weight: w of Kim et al. (1 and 0.5), in (0, 1].
  float skin_weight = 1.0f;
  float feature_weight = 0.5f;
  /// features.propagation_radius_rel_spacing: an unseen point inherits the
  /// label of the nearest labelled point within this many median
  /// nearest-neighbour spacings of the cloud, ≥ 0 (0 disables inheritance).
  float propagation_radius_rel_spacing = 4.0f;

  /// Reads the `features` section; errors name file, key and line.
  static FeatureRegionConfig from_config(const ConfigNode& root);
};

/// The weight a label gets: feature_weight for eyes, brows and lips,
/// skin_weight otherwise (skin and unlabelled points alike).
float weight_for(FeatureLabel label, const FeatureRegionConfig& config);

/// Region polygons in image pixels, built from 58 IMM landmarks.
struct FeaturePolygons {
  std::vector<std::vector<cv::Point2f>> eyes;   ///< two closed contours
  std::vector<std::vector<cv::Point2f>> brows;  ///< two bands around the brow curves
  std::vector<cv::Point2f> lips;                ///< outer lip contour
  std::vector<cv::Point2f> face;                ///< convex hull of all points, raised to the forehead
  float inter_ocular_px = 0;                    ///< outer eye corner distance
};

/// Builds the polygons from IMM-58 landmarks (paths as in facestream/aam/landmarks.h).
/// Throws std::invalid_argument if `landmarks` does not hold 58 finite points
/// or the eye corners coincide.
FeaturePolygons feature_polygons(const Landmarks& landmarks, const FeatureRegionConfig& config);

/// Rasterises the polygons into a CV_8U image of FeatureLabel values:
/// face → kSkin, then brows, eyes, lips on top (each dilated by the margin).
/// Pixels outside the face are kNone.
cv::Mat rasterize_feature_labels(const FeaturePolygons& polygons, cv::Size size, const FeatureRegionConfig& config);

/// One rendered view: its label image and the renderer's point-index image
/// (CV_32SC1, the index of the sample visible at each pixel, −1 for none),
/// of the same size.
struct LabelledView {
  cv::Mat labels;
  cv::Mat point_index;
};

struct LabellingStats {
  std::array<std::size_t, 5> points_per_label{};  ///< indexed by FeatureLabel
  std::size_t seen = 0;        ///< points visible in at least one view
  std::size_t inherited = 0;   ///< unseen points that took a neighbour's label
  float propagation_radius_m = 0;
  std::size_t feature_points() const {
    return points_per_label[2] + points_per_label[3] + points_per_label[4];
  }
};

/// Sets cloud.labels and cloud.weights from the views. A point seen in
/// several views keeps the most specific label (a feature beats skin, skin
/// beats none), since regions are dilated and a grazing view may see an eye
/// corner as skin. Unseen points inherit as described in the file comment.
/// Returns counts. Throws std::invalid_argument on mismatched image sizes or
/// types, or an index ≥ cloud.size().
LabellingStats label_points(Surfels& cloud, std::span<const LabelledView> views, const FeatureRegionConfig& config);

/// Re-derives weights from labels after a label change and returns the
/// indices whose weight changed (the incremental update of the streaming
/// stage: only those points are re-sampled). `labels` must match `cloud`.
std::vector<std::uint32_t> apply_labels(Surfels& cloud, std::span<const std::uint8_t> labels,
                                        const FeatureRegionConfig& config);

/// The weights apply_labels() gives from a relabelling that looked only at
/// the points that can be in a feature region: point `visited[k]` takes
/// weight_for(labels[k]), every other point the skin weight (kSkin and
/// kNone weigh the same). Returns the indices whose weight changed,
/// ascending, as apply_labels() does, at the cost of the visited points and
/// those in a feature before. `visited` names each point once; `featured`
/// lists (once each, in any order) every point whose weight is not the skin
/// weight, and is replaced by the new list. Weights are > 0. Throws
/// Error(kPrecondition) for sizes that do not match or an index ≥
/// weights.size(); the weights are then unchanged.
std::vector<std::uint32_t> apply_partial_weights(std::vector<float>& weights, std::span<const std::uint32_t> visited,
                                                 std::span<const std::uint8_t> labels,
                                                 std::vector<std::uint32_t>& featured, const FeatureRegionConfig& config);

}  // namespace facestream
