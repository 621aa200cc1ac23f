// Expression-and-pose fitter for a live avatar: observed face landmarks →
// head pose (model → world) and blendshape weights in [0, 1].
//
// The avatar is a linear blendshape model seen only at its landmarks
// (LandmarkBlendshapeModel; the real one is the ICT FaceKit light model, 68
// landmark vertices and 53 ARKit expression shapes, built by the caller).
// For weights w the model's landmark l sits at
//   x_l(w) = n_l + Σ_k w_k·δ_kl            (model frame, metres)
// and in the world at R·x_l(w) + t. Per frame the fitter minimises
//   E(R, t, w) = Σ_l c_l·‖r_l‖² + s²·(λ·‖w‖² + λ_t·‖w − w_prev‖²) + λ₁·Σ_k h_k·w_k,
//   0 ≤ w_k ≤ 1,
// where r_l is the landmark residual (metres in 3D, pixels in 2D), c_l the
// landmark's weight (0 = missing), λ = Config::regularization, λ_t =
// Config::temporal_smoothing, w_prev the previous frame's weights (the term is
// dropped on the first frame and after reset()) and s² the data term's scale:
// the mean, over shapes, of the data term's curvature along one weight,
//   s² = (1/K)·Σ_k Σ_l c_l·‖∂r_l/∂w_k‖²,
// i.e. the cost of leaving the average shape's whole displacement unexplained.
// With this normalisation λ is dimensionless and independent of the units,
// the number of landmarks, the scale of c and the camera's focal length:
// λ = 1 penalises a weight of 1 as much as an average shape's full motion.
// The last term is a sparsity prior (an L1 norm, since w ≥ 0; as the
// blendshape trackers of Bouaziz, Wang & Pauly, SIGGRAPH 2013): λ₁ =
// Config::sparsity, h_k = Σ_l c_l·‖∂r_l/∂w_k‖² the data term's curvature along
// shape k alone. Scaled by h_k it is a dead zone in weight units for every
// shape alike: on its own (λ = λ_t = 0, no other shape moving) a shape whose
// landmarks show less than λ₁/2 of its full motion stays at 0, and one that
// shows more is lowered by λ₁/2. Noise on a still face then leaves the
// weights at 0 rather than shrinking every true expression towards 0.
// fit_2d and fit_views can then refit the shapes the penalties let move with less of
// the penalties on them (Config::relaxed_min_weight, a relaxed lasso), so
// the priors choose which shapes move and the landmarks how far; and the
// weights to show can be that support fitted once more with less of every
// prior still (Config::output_prior_scale), while the fit, which the next
// frame starts from, keeps them.
//
// Two inputs, two methods:
//  * fit_3d: landmarks triangulated in world coordinates (multi-camera).
//    Alternates (1) the rigid pose by weighted Kabsch/Umeyama without scale
//    (Umeyama 1991) between x(w) and the observations and (2) the weights, a
//    box-constrained linear least-squares problem in the model frame (the
//    observations mapped back by the inverse pose), solved exactly on its
//    normal equations by a primal active-set method (Nocedal & Wright,
//    Numerical Optimization, 2nd ed., §16.5). Step (2) also solves for an
//    infinitesimal rigid correction (6 unbounded unknowns, then discarded:
//    step (1) recomputes the pose exactly). Plain alternation crawls when a
//    shape resembles a rigid motion (jawOpen moves 20 landmarks the same way):
//    on the synthetic test face it needed over 200 alternations to meet a
//    1e-9 tolerance and 18 per tracked frame at the default 1e-4; with the
//    correction it needs 4 and 3. The K×K block Σ c_l·D_lᵀD_l
//    is cached while the landmark weights stay the same. Stops when no weight
//    moved by more than Config::tolerance in one alternation.
//  * fit_2d: pixels in one calibrated camera. Levenberg–Marquardt on the
//    reprojection error over the head pose (6 dof) and the weights jointly;
//    each damped Gauss–Newton step is itself the exact solution of a bounded
//    QP (same active-set solver, pose unbounded, weights kept in [0, 1]), so
//    iterates never leave the bounds. Initialised from the previous frame's
//    fit, else by cv::solvePnP (SQPnP) on the neutral model.
//
// Inputs: Landmarks3d (world metres) or Landmarks2d plus a MonoCamera.
// Outputs: ExpressionFit (pose, K weights, RMS residual, iteration count).
// Config: the `avatar.fit` mapping (ExpressionFitter::Config::from_config).
//
// Thread safety: none. A fitter keeps the previous frame's fit (for temporal
// smoothing and initialisation), so use one fitter per stream and call it
// from one thread at a time; distinct fitters share nothing.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <opencv2/core/matx.hpp>

#include "facestream/core/config.h"

namespace facestream {

/// A linear blendshape face model sampled at its landmarks.
/// Invariant (checked by ExpressionFitter's constructor): L = neutral.size()
/// ≥ 4, names.size() == deltas.size() == K, every deltas[k].size() == L, all
/// coordinates finite.
struct LandmarkBlendshapeModel {
  std::vector<glm::dvec3> neutral;               ///< L landmarks, model frame, metres
  std::vector<std::string> names;                ///< K shape names (ARKit names for ICT)
  std::vector<std::vector<glm::dvec3>> deltas;   ///< K × L: offset of each landmark at weight 1, metres

  std::size_t landmark_count() const { return neutral.size(); }
  std::size_t shape_count() const { return deltas.size(); }

  /// Returns the L landmark positions x_l(w) in the model frame.
  /// `weights` must hold K values (not clamped; any real value is evaluated);
  /// throws std::invalid_argument otherwise.
  std::vector<glm::dvec3> landmarks(std::span<const float> weights) const;
};

/// Landmarks observed in 3D, in world coordinates (e.g. multi-camera triangulation).
struct Landmarks3d {
  std::vector<glm::dvec3> points;  ///< L points, world, metres; may be NaN where weight is 0
  /// L per-landmark weights c_l ≥ 0 (a confidence, or a 0/1 valid flag):
  /// 0 = missing. Empty means every landmark has weight 1.
  std::vector<float> weights;
};

/// Landmarks observed as pixels in one camera.
struct Landmarks2d {
  std::vector<glm::dvec2> pixels;  ///< L pixels (OpenCV convention); may be NaN where weight is 0
  /// L per-landmark weights c_l ≥ 0 (0/1 valid flags, or confidences): 0 =
  /// missing. Empty means every landmark has weight 1.
  std::vector<float> weights;
};

/// A calibrated pinhole camera in OpenCV's conventions (as cv::projectPoints):
/// x_c = R·x_w + t, x' = x_c.x/x_c.z, y' = x_c.y/x_c.z, distorted by the
/// coefficients, u = K(0,0)·x'' + K(0,1)·y'' + K(0,2), v = K(1,1)·y'' + K(1,2).
struct MonoCamera {
  cv::Matx33d K = cv::Matx33d::eye();  ///< intrinsics, pixels; last row must be (0, 0, 1), fx, fy > 0
  /// OpenCV distortion coefficients: empty (none), 4 (k1 k2 p1 p2), 5 (+k3),
  /// 8 (+k4 k5 k6, rational model) or 12 (+s1 s2 s3 s4, thin prism). The
  /// 14-coefficient tilted model is not supported (an Error).
  std::vector<double> distortion;
  glm::dmat3 R{1.0};  ///< world → camera rotation (orthonormal, det +1)
  glm::dvec3 t{0.0};  ///< world → camera translation, metres
};

/// Projects a world point to pixels with `camera`'s distortion. Returns
/// nullopt if the point is not in front of the camera (z ≤ 1e-9 m). Agrees
/// with cv::projectPoints. Throws Error(kInput) if the camera is invalid.
std::optional<glm::dvec2> project(const MonoCamera& camera, const glm::dvec3& world);

/// One frame's fit.
struct ExpressionFit {
  glm::dmat3 head_R{1.0};      ///< model → world rotation: x_w = head_R·x_m + head_t
  glm::dvec3 head_t{0.0};      ///< model → world translation, metres
  std::vector<float> weights;  ///< K blendshape weights, each in [0, 1]
  /// K weights to show (Config::output_prior_scale): `weights` refitted on
  /// the relaxed refit's support with less of the priors, at the same pose.
  /// Equal to `weights` when that is off, for fit_3d, for a pose_only fit
  /// and when no shape reached relaxed_min_weight.
  std::vector<float> output_weights;
  /// sqrt(Σ c_l‖r_l‖² / Σ c_l) over the landmarks with c_l > 0: metres for
  /// fit_3d, pixels for fit_2d (the data term only, no penalties).
  double rms_residual = 0.0;
  /// Alternations (fit_3d) or Levenberg–Marquardt linearisations (fit_2d;
  /// rejected, more damped retries of a step are not counted) used.
  int iterations = 0;
  bool converged = false;  ///< the stopping rule was met before Config::iterations ran out
};

/// Fits head pose and blendshape weights to one frame of landmarks at a
/// time, remembering the previous frame. See the file comment for the
/// objective and the methods.
class ExpressionFitter {
 public:
  struct Config {
    /// avatar.fit.regularization: λ, Tikhonov weight on ‖w‖², dimensionless,
    /// relative to the data term's scale s² (file comment), ≥ 0. Pulls
    /// shapes that the landmarks barely see (cheekPuff, tongueOut at 68
    /// landmarks) towards 0; the bounds already keep well-seen shapes sane.
    /// s² is a mean that the big shapes (jawOpen) dominate, so for a shape
    /// that moves 2–3 landmarks λ weighs far more than its value suggests:
    /// on the synthetic face of tests/avatar with 0.5 px noise, λ = 0.01
    /// raised the mean weight error from 0.030 to 0.053, λ = 1e-3 left it
    /// at 0.030.
    double regularization = 1e-3;
    /// avatar.fit.temporal_smoothing: λ_t, weight on ‖w − w_prev‖², same
    /// normalisation as regularization, ≥ 0. Trades jitter for lag; 0 fits
    /// every frame independently (the pose is never smoothed).
    double temporal_smoothing = 0.1;
    /// avatar.fit.sparsity: λ₁, weight of the sparsity prior Σ_k h_k·w_k
    /// (file comment), in weight units, [0, 1]: a shape whose landmarks
    /// show less than λ₁/2 of its motion at weight 1 stays at 0 (a dead
    /// zone against landmark noise), and every shape that moves is lowered
    /// by about λ₁/2. 0 turns it off.
    double sparsity = 0.0;
    /// avatar.fit.iterations: most alternations (fit_3d) or LM iterations
    /// (fit_2d) per frame, ≥ 1. A tracked face converges in a few.
    int iterations = 20;
    /// avatar.fit.tolerance: stopping rule, > 0. fit_3d stops when no weight
    /// changed by more than this in one alternation; fit_2d when an accepted
    /// step moves no weight by more than this, rotates by at most this many
    /// radians and translates by at most this fraction of the head's distance
    /// from the camera. Weights are dimensionless in [0, 1].
    double tolerance = 1e-4;
    /// avatar.fit.relaxed_min_weight: fit_2d and fit_views (fit_3d ignores
    /// it), weight units, [0, 1] (0: off). After the fit, the shapes at or above this weight are
    /// fitted again from it, the other weights held and the pose as free as
    /// before, with the Tikhonov and sparsity terms scaled by
    /// relaxed_penalty_scale on them (the relaxed lasso, Meinshausen 2007):
    /// the penalties pick which shapes move, and no longer shrink how far.
    /// Temporal smoothing is kept. pose_only fits skip it.
    double relaxed_min_weight = 0.0;
    /// avatar.fit.relaxed_penalty_scale: the fraction of λ and λ₁ the
    /// relaxed refit keeps, [0, 1] (1: the refit changes nothing).
    double relaxed_penalty_scale = 1.0;
    /// avatar.fit.output_prior_scale: fit_2d and fit_views, [0, 1] (1:
    /// off). After the relaxed refit, its support is fitted once more at
    /// its pose, with this fraction of every prior on those shapes (the
    /// Tikhonov, sparsity and temporal terms), into ExpressionFit::
    /// output_weights: 0 is least squares on the support, the relaxed
    /// lasso's estimate with φ = 0 (Meinshausen 2007). The fit itself, and
    /// what the fitter remembers for the next frame, keeps the priors: a
    /// tracker that starts its next frame from the shrunk weights stays as
    /// stable as before, and only what it shows loses the shrinkage.
    double output_prior_scale = 1.0;
    // Bounds are fixed: every weight lies in [0, 1] (ARKit's range).

    /// Reads an `avatar.fit`-style mapping (the node itself, not its parent).
    /// Every key is optional; unknown keys and out-of-range values throw
    /// Error(kConfig) naming file, line and key.
    static Config from_config(const ConfigNode& avatar_fit);
  };

  /// Takes the model (checked: Error(kModel) names the first inconsistency)
  /// and the default Config.
  explicit ExpressionFitter(LandmarkBlendshapeModel model);
  /// As above with `config`; throws std::invalid_argument if a field is out
  /// of the range documented in Config.
  ExpressionFitter(LandmarkBlendshapeModel model, const Config& config);

  /// Fits one frame of world-space landmarks. Returns the fit and remembers
  /// it as the previous frame. Throws Error(kInput), leaving the previous
  /// frame untouched, if `observed` does not hold L points (and L weights or
  /// none), a weight is negative or not finite, a landmark with weight > 0 is
  /// not finite, fewer than 4 landmarks have weight > 0, or they are
  /// collinear (the pose is undetermined); Error(kFit) if the normal
  /// equations are nonetheless singular.
  ExpressionFit fit_3d(const Landmarks3d& observed);

  /// Fits one frame of pixels seen by `camera`. Returns the fit (rms in
  /// pixels) and remembers it. Starts from the previous fit, so call reset()
  /// when the face was re-detected far from where it was tracked: a
  /// Gauss–Newton start far from the truth can end in a wrong minimum. Throws Error(kInput), leaving the previous
  /// frame untouched, on the same input faults as fit_3d or an invalid
  /// camera (non-finite values, fx or fy ≤ 0, K's last row not (0, 0, 1), R
  /// not a rotation, an unsupported distortion length), and Error(kFit) if
  /// no pose puts the observed landmarks in front of the camera or the
  /// normal equations are singular.
  ExpressionFit fit_2d(const Landmarks2d& observed, const MonoCamera& camera);

  /// A head pose to start from (model → world), e.g. predicted by a tracker.
  struct PoseGuess {
    glm::dmat3 R{1.0};
    glm::dvec3 t{0.0};
  };

  /// What fit_views may change.
  struct ViewFitOptions {
    const PoseGuess* start = nullptr;  ///< start pose (with the previous weights), if in front of the cameras
    bool pose_only = false;            ///< keep the weights at the start's (the rigid stage of a staged fit)
    bool weights_only = false;         ///< keep the pose at the start's (needs a start or a previous fit)
    /// Per shape (K values, or empty for all): 0 keeps that weight at 0.
    /// Fewer free shapes keep a 2D fit stable (shapes that mimic a small
    /// head motion trade off against the pose).
    std::span<const std::uint8_t> free_shapes;
  };

  /// Fits one frame of pixels seen by several calibrated cameras at once:
  /// fit_2d's Levenberg–Marquardt with the residuals of every view stacked
  /// (one pose and one set of weights explain all views; rms in pixels over
  /// all views). `observed[v]` is seen by `cameras[v]`; a view may hold no
  /// landmark with weight > 0 (it then adds nothing), but some view must.
  /// Starts at options.start (with the previous weights) if given and in
  /// front of the cameras, else at the previous fit, else by SQPnP on the
  /// neutral face in the view with the most landmarks. Remembers the fit.
  /// Throws as fit_2d, and Error(kInput) if the spans differ in size or are
  /// empty, or free_shapes is neither empty nor K long.
  ExpressionFit fit_views(std::span<const Landmarks2d> observed, std::span<const MonoCamera> cameras,
                          const ViewFitOptions& options);
  ExpressionFit fit_views(std::span<const Landmarks2d> observed, std::span<const MonoCamera> cameras) {
    return fit_views(observed, cameras, ViewFitOptions{});
  }

  /// Replaces the remembered previous frame (a tracker that fits a frame in
  /// several passes restores the previous frame's fit before each pass, so
  /// the temporal prior is always to the last frame, not the last pass).
  void set_previous(std::optional<ExpressionFit> fit) { previous_ = std::move(fit); }

  /// Forgets the previous frame (call when the face was lost): the next fit
  /// starts from the neutral face without temporal smoothing.
  void reset();
  /// True if a previous frame's fit is remembered.
  bool has_previous() const { return previous_.has_value(); }
  /// The previous frame's fit, if any.
  const std::optional<ExpressionFit>& previous() const { return previous_; }

  const LandmarkBlendshapeModel& model() const { return model_; }
  /// Replaces the model's neutral landmarks (a tracker adapting the model to
  /// the face it sees); the expression shapes stay. Throws
  /// std::invalid_argument unless `neutral` has the model's landmark count
  /// and every point is finite.
  void set_neutral(std::vector<glm::dvec3> neutral);
  const Config& config() const { return config_; }

 private:
  LandmarkBlendshapeModel model_;
  Config config_;
  /// Shape deltas as a (3L) × K row-major matrix: row 3l+a holds δ_kl[a].
  std::vector<double> basis_;
  std::optional<ExpressionFit> previous_;
  /// fit_3d's data Hessian Σ_l c_l·D_lᵀD_l (K × K) for the weights it was
  /// built with: reused while the landmark weight pattern does not change.
  std::vector<float> cached_pattern_;
  std::vector<double> cached_hessian_;
};

}  // namespace facestream
