// AAM training: shape model, per-level reference frames and warp tables,
// feature-image appearance PCA and the project-out IC precomputation.
//
// Matthews & Baker, "Active Appearance Models Revisited", IJCV 60(2), 2004
// (sec. 2 model, 4.2 project-out inverse compositional algorithm); Kim et al.,
// ETRI J. 2012, sec. II (feature images).
//
// YAML blocks read (configs/aam.yaml): aam.shape, aam.reference,
// aam.appearance, aam.features.
#pragma once

#include <filesystem>

#include "facestream/detect/face_detector.h"

#include <optional>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "facestream/aam/aam_model.h"
#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"

namespace facestream {

struct AamTrainingConfig {
  FeatureVariant variant = FeatureVariant::kIntensity;  ///< chosen per model (CLI --variant), not in YAML
  FeatureConfig features;                               ///< aam.features
  ShapeModelConfig shape;                               ///< aam.shape
  float mean_shape_width_px = 80.0f;   ///< aam.reference.mean_shape_width_px: width of s0 at the finest level, >= 16
  int levels = 2;                      ///< aam.reference.levels: 1..4 resolution levels
  float level_scale = 0.5f;            ///< aam.reference.level_scale: frame scale of level l+1 over level l, (0, 1)
  float frame_margin_px = 2.0f;        ///< aam.reference.frame_margin_px: frame border around s0, >= 1
  float crop_margin = 0.3f;            ///< aam.reference.crop_margin: crop margin / shape size, >= 0.05
  double appearance_retained_variance = 0.95;  ///< aam.appearance.retained_variance: (0, 1]
  int appearance_max_components = 40;          ///< aam.appearance.max_components: >= 1
  /// aam.appearance.residual_variance: expected per-pixel variance σ² of the
  /// normalised, projected-out residual; weights the shape prior in the
  /// precomputed update (0 = plain project-out), >= 0.
  double appearance_residual_variance = 10.0;

  /// Reads the aam.shape, aam.reference, aam.appearance and aam.features
  /// blocks of the `aam` mapping (every key optional).
  static AamTrainingConfig from_config(const ConfigNode& aam);
};

/// One annotated training image. `image` is 8-bit grey or BGR (shared, not
/// copied); `detection` is the detector's box on it if any.
struct AamTrainingSample {
  cv::Mat image;
  Landmarks landmarks;
  std::optional<cv::Rect2f> detection;
};

/// True if the detection box plausibly frames the shape: it contains the
/// shape's centroid and its width is within [0.5, 2] × the shape's width.
bool detection_matches_shape(const cv::Rect2f& box, const Landmarks& shape);

/// Reads `image` as 8-bit grey and its landmarks from `annotation` (.asf or
/// .pts, read_landmarks), and attaches the first box of `detector` that
/// matches the shape (detection_matches_shape), if any. Throws Error(kData)
/// naming the image if it cannot be decoded, and read_landmarks' errors.
AamTrainingSample load_training_sample(const std::filesystem::path& image, const std::filesystem::path& annotation,
                                       FaceDetector& detector);

/// Trains an AAM of `config.variant`. Returns the model. The box
/// initialisation is learned from the samples whose detection matches their
/// shape (detection_matches_shape); with none, box_init.samples is 0 and
/// pose_from_box is unusable. Throws std::invalid_argument for fewer than 2
/// samples or inconsistent point counts; Error(kInput) if a sample's image
/// is empty. Reports progress per image and level.
AamModel train_aam(std::span<const AamTrainingSample> samples, const AamTrainingConfig& config,
                   const ProgressFn& progress = {});

/// A person-specific AAM from a generic one (Gross, Matthews & Baker,
/// "Generic vs. person specific active appearance models", IVC 23(12),
/// 2005: a generic model fits an unseen face far worse than one built on
/// that face). Each level's mean appearance A0 becomes (1 − `blend`)·A0 +
/// `blend`·Ā, with Ā the mean of `samples`' normalised appearances warped
/// at their landmarks (the face, fitted); the steepest-descent images, the
/// bias and gain directions and the project-out update are then recomputed
/// from it, with the shape prior the model was trained with. The shape
/// model, the appearance basis and the box initialisation stay. Samples
/// whose face crop is empty or flat at a level are skipped there; a level
/// with none keeps its A0. `blend` in [0, 1] (0: a copy of `generic`).
/// Throws std::invalid_argument for a blend outside [0, 1] or a sample
/// with the wrong point count.
AamModel adapt_mean_appearance(const AamModel& generic, std::span<const AamTrainingSample> samples, double blend);

}  // namespace facestream
