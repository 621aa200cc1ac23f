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

enum class FeatureVariant { kIntensity, kDog, kCanny, kIgo };

/// "intensity", "dog", "canny", "igo".
std::string_view to_string(FeatureVariant v);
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
  float igo_sigma_px = 1.0f;          ///< aam.features.igo_sigma_px: pre-smoothing before the gradient, >= 0

  static FeatureConfig from_config(const ConfigNode& features);
};

/// Computes the feature image of `gray` (CV_32FC1, grey levels 0..255).
/// Returns CV_32FC(feature_channels(variant)):
///  * intensity: the grey image;
///  * dog: L(kσ) − L(σ), L = Gaussian-smoothed grey image (eq. 4);
///  * canny: Canny edges of the grey image (0/255) smoothed by
///    canny_blur_sigma_px, so the fit has a basin of attraction;
///  * igo: (cos φ, sin φ) of the gradient orientation φ of the smoothed image.
/// An empty `gray` gives an empty result.
cv::Mat compute_feature_image(const cv::Mat& gray, FeatureVariant variant, const FeatureConfig& config);

}  // namespace facestream
