// IcAamFitter: project-out inverse compositional AAM fitting.
//
// Matthews & Baker, "Active Appearance Models Revisited", IJCV 60(2), 2004,
// sec. 4.2 (project-out IC with the similarity in the orthonormal basis) and
// 4.1.3 (composing with the inverted incremental warp through the mesh).
// Per iteration: one piecewise-affine warp of the level's feature image, one
// normalisation, one K × P·C matrix–vector product (the precomputed
// H⁻¹·SD'ᵀ), a 58-vertex composition and a projection onto the shape model.
// Levels run coarse to fine; each level computes its feature image once on a
// face crop resampled to that level's reference scale. The appearance
// parameters are recovered once after convergence (M&B eq. 45).
//
// Input: an 8-bit grey or BGR image and an initial shape (or a detection
// box). Output: AamFitResult. Never throws for image content: an empty, flat
// or out-of-frame input gives status kFailed.
//
// YAML block (configs/aam.yaml):
//   aam.fit:
//     max_iterations_per_level: 20   # hard cap, >= 1
//     convergence_px: 0.2            # stop when no base vertex moves more (frame px), > 0
//     shape_clamp_sigma: 3.0         # |p_i| <= this × sqrt(λ_i) after each update, > 0
//     failure_residual_rms: 0.75     # residual above this = failed fit (normalised appearance units)
//     failure_shape_mahalanobis: 6.0 # Mahalanobis distance of p above this = failed fit
//     init_hypotheses: 1             # 1, 3 or 5 starts from a detection box, best residual wins
//     init_jitter_scale: 0.08        # relative scale change of the extra hypotheses
//     init_jitter_shift: 0.05        # shift of the extra hypotheses, fraction of the box width
#pragma once

#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "facestream/aam/aam_model.h"
#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"

namespace facestream {

enum class AamFitStatus {
  kConverged,      ///< the convergence test passed at the finest level
  kMaxIterations,  ///< the finest level hit max_iterations_per_level
  kFailed,         ///< no usable appearance (empty/flat image, face outside the frame)
};

struct AamFitResult {
  AamFitStatus status = AamFitStatus::kFailed;
  Landmarks landmarks;                   ///< image pixels; empty if kFailed before any iteration
  Similarity pose;                       ///< global similarity T of the final shape
  std::vector<float> shape_params;       ///< p (model units), n values
  std::vector<float> appearance_params;  ///< λ of the finest level, m values
  float residual_rms = 0;        ///< RMS of the projected-out error at the finest level (normalised units)
  float shape_mahalanobis = 0;   ///< sqrt(Σ p_i²/λ_i) before clamping
  int iterations = 0;            ///< over all levels
  float confidence = 0;          ///< in [0, 1]; 0 if implausible (see IcAamFitter::Config)
  /// True if the fit failed or is implausible by residual or shape.
  bool failed = true;
};

/// A soft constraint on the fitted shape: the 2D+3D AAM's K·‖s − P(s₃D)‖²
/// (Xiao, Baker, Matthews & Kanade, CVPR 2004), with P(s₃D) the projection
/// of a 3D face into this image. Each iteration, after the appearance's
/// Gauss–Newton update and its composition, vertex v moves to the minimiser
/// of ‖s_v − s̃_v‖² + K_v·‖s_v − target_v‖² (s̃: the composed shape), then
/// the shape is projected onto the shape model: an alternating proximal
/// step on the constrained objective, which leaves the precomputed
/// project-out update untouched (the exact 2D+3D Gauss–Newton would need
/// the constraint's Hessian in every update).
struct AamShapeConstraint {
  Landmarks target;           ///< image pixels, the model's point count
  /// Per vertex K_v ≥ 0, dimensionless (the model's point count): 0 leaves
  /// the vertex free; K weighs the pull against the vertex's own update,
  /// so K = 1 meets halfway.
  std::vector<float> weight;
  /// Where the model's Gaussian shape prior (aam.appearance.residual_variance)
  /// pulls: false, towards the mean shape, as for a fit from a detection;
  /// true, towards the shape the fit starts from. Under a 2D+3D constraint
  /// the start is the 3D face's projection and the constraint already keeps
  /// the shape on a face, so a prior at the mean only shrinks every
  /// expression towards neutral (rig-2cam: the fitted mouth widened by
  /// 49-54 % of a smile's true widening at the mean, 74-81 % at the start).
  bool prior_at_start = false;
  /// Multiplies the shape prior's pull (its σ²Λ⁻¹·(p − p₀) term), ≥ 0 and
  /// finite: 1 as trained, 0 none. The fit converges where the image's pull
  /// meets the scaled prior's; each step keeps the trained prior's damping
  /// (M = (H + σ²Λ⁻¹)⁻¹ is precomputed), so a value above 1 can overshoot.
  /// A fit resuming from a constrained fit of the same frame needs less of
  /// it: there the prior holds the shape where the last fit left it, and
  /// shrinks what the image shows beyond.
  float prior_scale = 1.0f;
};

class IcAamFitter {
 public:
  struct Config {
    int max_iterations_per_level = 20;
    float convergence_px = 0.2f;
    float shape_clamp_sigma = 3.0f;
    float failure_residual_rms = 0.75f;
    float failure_shape_mahalanobis = 6.0f;
    int init_hypotheses = 1;
    float init_jitter_scale = 0.08f;
    float init_jitter_shift = 0.05f;
    /// Reads `aam.fit` (every key optional); errors name file, line and key.
    static Config from_config(const ConfigNode& fit);
  };

  /// `model` must hold at least one level; it is shared, not copied.
  IcAamFitter(std::shared_ptr<const AamModel> model, Config config);

  /// Fits from `initial` (image pixels, the model's point count) over levels
  /// `start_level` (clamped to the coarsest) down to 0, under `constraint`
  /// if given (then convergence is judged on the constrained shape's motion).
  /// Returns the result; throws std::invalid_argument only for a wrong point
  /// count (of `initial` or the constraint's target and weights).
  AamFitResult fit(const cv::Mat& image, const Landmarks& initial, int start_level = -1,
                   const AamShapeConstraint* constraint = nullptr) const;

  /// Fits from a detection box via the model's box initialisation, trying
  /// config.init_hypotheses starts and keeping the lowest residual.
  AamFitResult fit_from_box(const cv::Mat& image, const cv::Rect2f& box) const;

  /// The initial shape the model places in `box` (image pixels).
  Landmarks initial_shape(const cv::Rect2f& box) const;

  const AamModel& model() const { return *model_; }
  const Config& config() const { return config_; }

 private:
  AamFitResult fit_gray(const cv::Mat& gray, std::vector<float> shape_xy, int start_level,
                        const AamShapeConstraint* constraint = nullptr) const;

  std::shared_ptr<const AamModel> model_;
  Config config_;
  std::vector<std::vector<int>> vertex_triangles_;  ///< triangles incident on each vertex
  std::vector<std::vector<float>> base_inverse_;    ///< per level: 6 floats per triangle, frame px → barycentric
};

}  // namespace facestream
