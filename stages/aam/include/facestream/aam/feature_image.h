// Dense feature images for the AAM: the appearance is modelled on a feature
// image rather than on raw intensity, to resist illumination (Kim et al.,
// ETRI J. 2012, sec. II and eq. 4; Tzimiropoulos et al., "Subspace Learning
// from Image Gradient Orientations", IEEE TPAMI 34(12), 2012).
//
// Each feature image is computed once per frame and level on the face crop
// (a region resampled to the level's reference scale, so every σ below is in
// reference-frame pixels of that level), then warped by the AAM.
#pragma once

#include <string_view>

#include <opencv2/core.hpp>

#include "facestream/core/config.h"

namespace facestream {

/// The feature image an AAM is trained and fitted on. kDogLcn is the
/// illumination-robust variant (issue 25): the paper's DoG followed by local
/// contrast normalisation, in the manner of Tan & Triggs (IEEE TIP 19(6), 2010).
enum class FeatureVariant { kIntensity, kDog, kCanny, kIgo, kDogLcn };

/// "intensity", "dog", "canny", "igo", "dog_lcn".
std::string_view to_string(FeatureVariant v);

/// How the Canny variant turns its binary edges into a feature image
/// (aam.features.canny_map). A binary map is flat off the edges, so the
/// inverse-compositional fit's steepest-descent images vanish there; each
/// map below gives it a different slope to descend:
///  * kBlurred: the edges as 0/255, Gaussian-blurred (canny_blur_sigma_px);
///  * kDistance: the distance to the nearest edge, truncated at
///    canny_distance_px (a cone of slope 1), then blurred;
///  * kMagnitude: the gradient magnitude kept on the edges (0 elsewhere),
///    then blurred: a soft edge map, strong edges weigh more than weak ones;
///  * kFalloff: 255·exp(−d / canny_falloff_px) of the edge distance d, then
///    blurred: 255 on the edges, a slope everywhere that fades with distance.
enum class CannyMap { kBlurred, kDistance, kMagnitude, kFalloff };

/// "blurred", "distance", "magnitude", "falloff".
std::string_view to_string(CannyMap m);
/// Parses a variant name; Error(kInput) listing the accepted names otherwise.
FeatureVariant parse_feature_variant(std::string_view name);
/// Channels of a variant's feature image: 2 for igo (cos, sin), else 1.
int feature_channels(FeatureVariant v);

/// The `aam.features` block.
struct FeatureConfig {
  float dog_sigma_px = 1.0f;          ///< aam.features.dog_sigma_px: σ of eq. 4, > 0
  float dog_k = 1.6f;                 ///< aam.features.dog_k: k of eq. 4, > 1 (1.6 ≈ Marr–Hildreth LoG)
  /// aam.features.dog_gamma: power law on the grey levels before eq. 4, in
  /// (0, 1]; 1 is eq. 4 on linear grey levels. A light that varies across the
  /// face multiplies the image, which scales the DoG response down on the dark
  /// side; γ < 1 compresses that gain towards an additive, smooth term that
  /// the DoG removes (Tan & Triggs, IEEE TIP 19(6), 2010).
  float dog_gamma = 1.0f;
  float canny_low = 60.0f;            ///< aam.features.canny_low: hysteresis low threshold (grey levels), >= 0
  float canny_high = 150.0f;          ///< aam.features.canny_high: high threshold, > canny_low
  float canny_blur_sigma_px = 2.0f;   ///< aam.features.canny_blur_sigma_px: Gaussian spread of the edge map, >= 0
  /// aam.features.canny_distance_px: > 0 turns the edge map into the distance
  /// to the nearest edge, truncated at this many reference-frame pixels (then
  /// blurred by canny_blur_sigma_px): a cone with slope 1 around every edge,
  /// so inverse-compositional alignment has a gradient to descend out to
  /// this range. 0 = the blurred binary edge map. Range [0, 64].
  float canny_distance_px = 0.0f;
  /// aam.features.canny_map: blurred, distance, magnitude or falloff
  /// (CannyMap). Absent from a config (or a version-3 model file): distance
  /// when canny_distance_px > 0, else blurred, as before the key existed.
  CannyMap canny_map = CannyMap::kBlurred;
  /// aam.features.canny_falloff_px: λ of the falloff map exp(−d/λ),
  /// reference-frame pixels, in (0, 64].
  float canny_falloff_px = 3.0f;
  float igo_sigma_px = 1.0f;          ///< aam.features.igo_sigma_px: pre-smoothing before the gradient, >= 0
  /// aam.features.lcn_gamma: power law on the crop's grey levels, after they
  /// are stretched to 0..1 between their 0.5 and 99.5 % quantiles (so the
  /// result ignores a global gain and offset), before eq. 4; (0, 1].
  float lcn_gamma = 1.0f;
  /// aam.features.lcn_dog_sigma_px and lcn_dog_k: σ and k of dog_lcn's own
  /// eq. 4 (the dog variant keeps dog_sigma_px and dog_k); > 0 and > 1.
  float lcn_dog_sigma_px = 1.0f;
  float lcn_dog_k = 1.6f;
  /// aam.features.lcn_dog_coarse_sigma_px: σ of dog_lcn's eq. 4 at every
  /// level coarser than the finest, reference-frame pixels of that level;
  /// 0 = lcn_dog_sigma_px at every level. A fine σ holds the fit closer
  /// under hard light, but at the coarse level, where a fit from a detection
  /// box starts far off, it makes more IMM fits fail; σ 1 there does not.
  float lcn_dog_coarse_sigma_px = 0.0f;
  /// aam.features.lcn_sigma_px: σ of the Gaussian window over which the DoG
  /// response is divided by its local RMS, reference-frame pixels, > 0. A
  /// shadowed half of the face then carries as much contrast as the lit one.
  float lcn_sigma_px = 4.0f;
  /// aam.features.lcn_floor: the local RMS is floored at this fraction of the
  /// crop's global RMS, so flat regions (sensor noise only) are not blown up
  /// to full contrast; [0, 1].
  float lcn_floor = 0.1f;
  /// aam.features.lcn_clip: the normalised response is compressed by
  /// clip·tanh(x / clip) (Tan & Triggs' last step), so cast-shadow edges and
  /// specular spots do not dominate; in units of the local RMS, > 0.
  float lcn_clip = 3.0f;

  static FeatureConfig from_config(const ConfigNode& features);

  /// The settings that level `level` (0 = finest) computes its feature
  /// image with: these, with lcn_dog_coarse_sigma_px (when > 0) as
  /// dog_lcn's σ at the coarser levels.
  [[nodiscard]] FeatureConfig at_level(int level) const;
};

/// Computes the feature image of `gray` (CV_32FC1, grey levels 0..255).
/// Returns CV_32FC(feature_channels(variant)):
///  * intensity: the grey image;
///  * dog: L(kσ) − L(σ), L = Gaussian-smoothed grey image (eq. 4);
///  * canny: Canny edges of the grey image made into a map with a slope
///    (canny_map: blurred 0/255, truncated distance, gradient magnitude on
///    the edges, or exponential falloff of the distance; then smoothed by
///    canny_blur_sigma_px), so the fit has a basin of attraction (the
///    thresholds are absolute grey-level gradients: stretching the crop to
///    its quantiles first was tried and raised IMM well-lit NME 0.065 → 0.092);
///  * igo: (cos φ, sin φ) of the gradient orientation φ of the smoothed image;
///  * dog_lcn: eq. 4 (lcn_dog_sigma_px, lcn_dog_k) on the stretched,
///    γ-compressed crop, divided by its
///    local RMS (lcn_sigma_px, floored) and tanh-compressed (lcn_clip).
/// An empty `gray` gives an empty result.
cv::Mat compute_feature_image(const cv::Mat& gray, FeatureVariant variant, const FeatureConfig& config);

}  // namespace facestream
