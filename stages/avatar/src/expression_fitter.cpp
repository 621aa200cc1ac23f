// Expression-and-pose fitting (see expression_fitter.h for the objective).
//
// References:
//  * Umeyama, IEEE TPAMI 13(4), 1991: rigid alignment (rigid_pose.cpp).
//  * Nocedal & Wright, Numerical Optimization, 2nd ed., §16.5: the primal
//    active-set QP that solves the bounded weight problems (box_qp.cpp).
//  * Marquardt, J. SIAM 11(2), 1963: the scaled damping of fit_2d's steps.
//  * Terzakis & Lourakis, "A consistently fast and globally optimal solution
//    to the perspective-n-point problem", ECCV 2020: SQPnP, fit_2d's cold start.
#include "facestream/avatar/expression_fitter.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/calib3d.hpp>

#include "box_qp.h"
#include "facestream/avatar/rigid_pose.h"
#include "facestream/core/error.h"

namespace facestream {

using avatar_detail::solve_box_qp;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// A pose needs 3 non-collinear points; a 4th makes it overdetermined (and is
// what PnP needs for a unique solution).
constexpr int kMinValidLandmarks = 4;
// Nearer than this (metres) a point counts as behind the camera.
constexpr double kMinDepth = 1e-9;
// Ridge added to every weight's curvature, relative to s²: keeps the normal
// equations positive definite when a shape moves no observed landmark and
// λ = λ_t = 0 (such a weight then goes to 0), and is far too small to bias
// an observed weight (1e-10 of a full shape's cost).
constexpr double kRidgeRel = 1e-10;
// The range of Config::relaxed_min_weight, relaxed_penalty_scale and output_prior_scale, for a
// value from a file (Config::from_config) and one set in code (the constructor).
const ValueRange kRelaxedRange = ValueRange::closed(0.0, 1.0);

bool finite(const glm::dvec3& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
bool finite(const glm::dvec2& v) { return std::isfinite(v.x) && std::isfinite(v.y); }

/// The per-landmark weights c_l as doubles, checked. `what` names the call.
template <typename Point>
std::vector<double> checked_landmark_weights(const char* what, const std::vector<Point>& points,
                                             const std::vector<float>& weights, std::size_t landmarks,
                                             bool allow_too_few = false) {
  if (points.size() != landmarks)
    fail(ErrorCode::kInput, "{}: {} observed landmarks for a model with {}", what, points.size(), landmarks);
  if (!weights.empty() && weights.size() != landmarks)
    fail(ErrorCode::kInput, "{}: {} landmark weights for {} landmarks (give one per landmark, or none for all 1)", what,
         weights.size(), landmarks);
  std::vector<double> c(landmarks, 1.0);
  int valid = 0;
  for (std::size_t l = 0; l < landmarks; ++l) {
    if (!weights.empty()) {
      if (!(weights[l] >= 0.0f) || !std::isfinite(weights[l]))
        fail(ErrorCode::kInput, "{}: weight of landmark {} is {} (must be finite and >= 0)", what, l, weights[l]);
      c[l] = weights[l];
    }
    if (c[l] == 0.0) continue;
    if (!finite(points[l])) fail(ErrorCode::kInput, "{}: landmark {} has weight {} but is not finite", what, l, c[l]);
    ++valid;
  }
  if (valid < kMinValidLandmarks && !allow_too_few)
    fail(ErrorCode::kInput, "{}: {} landmarks have weight > 0, need at least {} to determine the head pose", what,
         valid, kMinValidLandmarks);
  return c;
}

// Camera checks and projection with its Jacobian ---------------------------

void check_camera(const MonoCamera& cam) {
  for (int i = 0; i < 9; ++i)
    if (!std::isfinite(cam.K.val[i])) fail(ErrorCode::kInput, "camera: K has a non-finite entry");
  if (cam.K(2, 0) != 0.0 || cam.K(2, 1) != 0.0 || cam.K(2, 2) != 1.0 || cam.K(1, 0) != 0.0)
    fail(ErrorCode::kInput, "camera: K must be [fx s cx; 0 fy cy; 0 0 1], got last rows [{} {} {}; {} {} {}]",
         cam.K(1, 0), cam.K(1, 1), cam.K(1, 2), cam.K(2, 0), cam.K(2, 1), cam.K(2, 2));
  if (!(cam.K(0, 0) > 0.0) || !(cam.K(1, 1) > 0.0))
    fail(ErrorCode::kInput, "camera: focal lengths must be > 0, got fx {} fy {}", cam.K(0, 0), cam.K(1, 1));
  const std::size_t nd = cam.distortion.size();
  if (nd != 0 && nd != 4 && nd != 5 && nd != 8 && nd != 12)
    fail(ErrorCode::kInput, "camera: {} distortion coefficients (supported: 0, 4, 5, 8 or 12)", nd);
  for (double d : cam.distortion)
    if (!std::isfinite(d)) fail(ErrorCode::kInput, "camera: a distortion coefficient is not finite");
  for (int c = 0; c < 3; ++c)
    if (!finite(cam.R[c])) fail(ErrorCode::kInput, "camera: R has a non-finite entry");
  if (!finite(cam.t)) fail(ErrorCode::kInput, "camera: t is not finite");
  const glm::dmat3 rtr = glm::transpose(cam.R) * cam.R;
  double off = 0.0;
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) off = std::max(off, std::abs(rtr[c][r] - (c == r ? 1.0 : 0.0)));
  // 1e-6: rotations read from calibration files carry ~1e-9 of rounding.
  if (off > 1e-6 || glm::determinant(cam.R) < 0.0)
    fail(ErrorCode::kInput, "camera: R is not a rotation (|RᵀR − I| = {:.3g}, det {:.3g})", off,
         glm::determinant(cam.R));
}

/// Pixel of camera-space point `pc` (z > kMinDepth) and, if `jac` is given,
/// ∂pixel/∂pc as a 2 × 3 row-major matrix. Follows cv::projectPoints.
glm::dvec2 project_camera_point(const MonoCamera& cam, const glm::dvec3& pc, double* jac) {
  const double iz = 1.0 / pc.z;
  const double x = pc.x * iz, y = pc.y * iz;
  double k[12] = {};
  std::copy(cam.distortion.begin(), cam.distortion.end(), k);
  const double k1 = k[0], k2 = k[1], p1 = k[2], p2 = k[3], k3 = k[4], k4 = k[5], k5 = k[6], k6 = k[7];
  const double s1 = k[8], s2 = k[9], s3 = k[10], s4 = k[11];
  const double r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
  const double den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6;
  const double radial = num / den;
  const double xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) + s1 * r2 + s2 * r4;
  const double yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y + s3 * r2 + s4 * r4;
  const double fx = cam.K(0, 0), skew = cam.K(0, 1), fy = cam.K(1, 1);
  const glm::dvec2 uv{fx * xd + skew * yd + cam.K(0, 2), fy * yd + cam.K(1, 2)};
  if (jac != nullptr) {
    // ∂(xd, yd)/∂(x, y), with ∂r²/∂x = 2x.
    const double dnum = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4, dden = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4;
    const double dradial = (dnum * den - num * dden) / (den * den);  // ∂radial/∂r²
    const double dxd_dx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x + 2.0 * s1 * x + 4.0 * s2 * r2 * x;
    const double dxd_dy = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * s1 * y + 4.0 * s2 * r2 * y;
    const double dyd_dx = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y + 2.0 * s3 * x + 4.0 * s4 * r2 * x;
    const double dyd_dy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x + 2.0 * s3 * y + 4.0 * s4 * r2 * y;
    // ∂pixel/∂(x, y) = [fx skew; 0 fy]·∂(xd, yd)/∂(x, y); ∂(x, y)/∂pc = [1/z 0 −x/z; 0 1/z −y/z].
    const double a00 = fx * dxd_dx + skew * dyd_dx, a01 = fx * dxd_dy + skew * dyd_dy;
    const double a10 = fy * dyd_dx, a11 = fy * dyd_dy;
    jac[0] = a00 * iz;
    jac[1] = a01 * iz;
    jac[2] = -(a00 * x + a01 * y) * iz;
    jac[3] = a10 * iz;
    jac[4] = a11 * iz;
    jac[5] = -(a10 * x + a11 * y) * iz;
  }
  return uv;
}

double max_abs_difference(std::span<const double> a, std::span<const double> b) {
  double m = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

}  // namespace

// Model and config ----------------------------------------------------------

std::vector<glm::dvec3> LandmarkBlendshapeModel::landmarks(std::span<const float> weights) const {
  if (weights.size() != deltas.size())
    precondition_failed("LandmarkBlendshapeModel::landmarks: {} weights for {} shapes", weights.size(), deltas.size());
  std::vector<glm::dvec3> x = neutral;
  for (std::size_t k = 0; k < deltas.size(); ++k) {
    if (weights[k] == 0.0f) continue;
    for (std::size_t l = 0; l < x.size(); ++l) x[l] += static_cast<double>(weights[k]) * deltas[k][l];
  }
  return x;
}

ExpressionFitter::Config ExpressionFitter::Config::from_config(const ConfigNode& avatar_fit) {
  Config c;
  avatar_fit.read("regularization", c.regularization);
  avatar_fit.read("temporal_smoothing", c.temporal_smoothing);
  avatar_fit.read("sparsity", c.sparsity);
  avatar_fit.read("iterations", c.iterations);
  avatar_fit.read("tolerance", c.tolerance);
  avatar_fit.read_in_range("relaxed_min_weight", c.relaxed_min_weight, kRelaxedRange);
  avatar_fit.read_in_range("relaxed_penalty_scale", c.relaxed_penalty_scale, kRelaxedRange);
  avatar_fit.read_in_range("output_prior_scale", c.output_prior_scale, kRelaxedRange);
  for (auto [key, v] : {std::pair{"regularization", c.regularization}, std::pair{"temporal_smoothing", c.temporal_smoothing}})
    if (!(v >= 0.0) || !std::isfinite(v)) avatar_fit.fail(key, fmt::format("must be a finite value >= 0, got {}", v));
  if (!(c.sparsity >= 0.0 && c.sparsity <= 1.0))
    avatar_fit.fail("sparsity", fmt::format("must be in [0, 1], got {}", c.sparsity));
  if (c.iterations < 1) avatar_fit.fail("iterations", fmt::format("must be >= 1, got {}", c.iterations));
  if (!(c.tolerance > 0.0) || !std::isfinite(c.tolerance))
    avatar_fit.fail("tolerance", fmt::format("must be a finite value > 0, got {}", c.tolerance));
  avatar_fit.reject_unknown_keys();
  return c;
}

ExpressionFitter::ExpressionFitter(LandmarkBlendshapeModel model) : ExpressionFitter(std::move(model), Config{}) {}

ExpressionFitter::ExpressionFitter(LandmarkBlendshapeModel model, const Config& config)
    : model_(std::move(model)), config_(config) {
  if (!(config_.regularization >= 0.0) || !std::isfinite(config_.regularization))
    precondition_failed("ExpressionFitter: regularization must be finite and >= 0, got {}", config_.regularization);
  if (!(config_.temporal_smoothing >= 0.0) || !std::isfinite(config_.temporal_smoothing))
    precondition_failed("ExpressionFitter: temporal_smoothing must be finite and >= 0, got {}",
                        config_.temporal_smoothing);
  if (!(config_.sparsity >= 0.0 && config_.sparsity <= 1.0))
    precondition_failed("ExpressionFitter: sparsity must be in [0, 1], got {}", config_.sparsity);
  if (config_.iterations < 1) precondition_failed("ExpressionFitter: iterations must be >= 1, got {}", config_.iterations);
  if (!(config_.tolerance > 0.0) || !std::isfinite(config_.tolerance))
    precondition_failed("ExpressionFitter: tolerance must be finite and > 0, got {}", config_.tolerance);
  check_in_range("ExpressionFitter: relaxed_min_weight", config_.relaxed_min_weight, kRelaxedRange);
  check_in_range("ExpressionFitter: relaxed_penalty_scale", config_.relaxed_penalty_scale, kRelaxedRange);
  check_in_range("ExpressionFitter: output_prior_scale", config_.output_prior_scale, kRelaxedRange);

  const std::size_t L = model_.neutral.size(), K = model_.deltas.size();
  if (L < static_cast<std::size_t>(kMinValidLandmarks))
    fail(ErrorCode::kModel, "blendshape model: {} landmarks, need at least {}", L, kMinValidLandmarks);
  if (model_.names.size() != K)
    fail(ErrorCode::kModel, "blendshape model: {} shape names for {} delta shapes", model_.names.size(), K);
  for (std::size_t l = 0; l < L; ++l)
    if (!finite(model_.neutral[l])) fail(ErrorCode::kModel, "blendshape model: neutral landmark {} is not finite", l);
  basis_.assign(3 * L * K, 0.0);
  for (std::size_t k = 0; k < K; ++k) {
    if (model_.deltas[k].size() != L)
      fail(ErrorCode::kModel, "blendshape model: shape {} '{}' has {} deltas for {} landmarks", k, model_.names[k],
           model_.deltas[k].size(), L);
    for (std::size_t l = 0; l < L; ++l) {
      if (!finite(model_.deltas[k][l]))
        fail(ErrorCode::kModel, "blendshape model: shape {} '{}' delta of landmark {} is not finite", k,
             model_.names[k], l);
      for (int a = 0; a < 3; ++a) basis_[(3 * l + a) * K + k] = model_.deltas[k][l][a];
    }
  }
}

void ExpressionFitter::reset() { previous_.reset(); }

void ExpressionFitter::set_neutral(std::vector<glm::dvec3> neutral) {
  if (neutral.size() != model_.landmark_count())
    precondition_failed("ExpressionFitter::set_neutral: {} landmarks for a model of {}", neutral.size(),
                        model_.landmark_count());
  for (const glm::dvec3& p : neutral)
    if (!finite(p)) precondition_failed("ExpressionFitter::set_neutral: a landmark is not finite");
  model_.neutral = std::move(neutral);
}

// fit_3d ----------------------------------------------------------------------

ExpressionFit ExpressionFitter::fit_3d(const Landmarks3d& observed) {
  const std::size_t L = model_.landmark_count(), K = model_.shape_count();
  const std::vector<double> c = checked_landmark_weights("fit_3d", observed.points, observed.weights, L);

  // Data Hessian Σ_l c_l·D_lᵀD_l: depends only on which landmarks are seen
  // (and how strongly), so a steady tracker builds it once.
  std::vector<float> pattern(c.begin(), c.end());
  if (pattern != cached_pattern_ || cached_hessian_.size() != K * K) {
    cached_hessian_.assign(K * K, 0.0);
    for (std::size_t row = 0; row < 3 * L; ++row) {
      const double cl = c[row / 3];
      if (cl == 0.0) continue;
      const double* b = &basis_[row * K];
      for (std::size_t i = 0; i < K; ++i) {
        if (b[i] == 0.0) continue;  // ARKit shapes leave most landmarks still
        const double v = cl * b[i];
        for (std::size_t j = 0; j <= i; ++j) cached_hessian_[i * K + j] += v * b[j];
      }
    }
    for (std::size_t i = 0; i < K; ++i)
      for (std::size_t j = 0; j < i; ++j) cached_hessian_[j * K + i] = cached_hessian_[i * K + j];
    cached_pattern_ = std::move(pattern);
  }

  double s2 = 0.0;  // data term's scale: mean curvature per weight
  for (std::size_t k = 0; k < K; ++k) s2 += cached_hessian_[k * K + k];
  s2 = K > 0 ? s2 / static_cast<double>(K) : 0.0;
  if (!(s2 > 0.0)) s2 = 1.0;  // no shape moves a seen landmark: penalties only
  const bool smooth = previous_.has_value() && config_.temporal_smoothing > 0.0;
  const double lambda = config_.regularization * s2;
  const double lambda_t = smooth ? config_.temporal_smoothing * s2 : 0.0;
  // Unknowns of the weights step: θ = (w (K, in [0, 1]), δr (3), δt (3)),
  // the last six an infinitesimal rigid correction, unbounded. Without them
  // the alternation crawls whenever a shape resembles a rigid motion
  // (jawOpen and the brow shapes move many landmarks the same way): the
  // weights step would explain part of that motion with the stale pose, and
  // each Kabsch step would give only a little of it back. With them the
  // step is a Gauss–Newton step on the joint problem; its δr, δt are then
  // dropped and Kabsch solves the pose exactly for the new weights.
  const std::size_t n = K + 6;
  std::vector<double> hessian(n * n), rhs(n), theta(n), lo(n, -kInf), hi(n, kInf);
  for (std::size_t k = 0; k < K; ++k) {
    lo[k] = 0.0;
    hi[k] = 1.0;
  }

  std::vector<double> w_prev(K, 0.0);
  if (previous_) std::copy(previous_->weights.begin(), previous_->weights.end(), w_prev.begin());
  std::vector<double> w = w_prev;
  std::vector<glm::dvec3> x(L);
  const auto evaluate_model = [&] {
    for (std::size_t l = 0; l < L; ++l) {
      glm::dvec3 p = model_.neutral[l];
      for (std::size_t k = 0; k < K; ++k)
        if (w[k] != 0.0) p += w[k] * model_.deltas[k][l];
      x[l] = p;
    }
  };
  const auto align = [&] {
    const auto pose = weighted_kabsch(x, observed.points, c);
    if (!pose)
      fail(ErrorCode::kInput, "fit_3d: the landmarks with weight > 0 are collinear or coincident: pose undetermined");
    return *pose;
  };

  evaluate_model();
  RigidPose pose = align();
  ExpressionFit fit;
  for (int it = 1; it <= config_.iterations; ++it) {
    fit.iterations = it;
    // Observations into the model frame, z = Rᵀ(y − t) (R is orthonormal, so
    // residual norms are unchanged). Residual of landmark l, linear in θ:
    //   D_l·w − [x_l]×·δr + δt − (z_l − n_l),   x_l = x_l(current w).
    // Normal equations: H = Σ c_l A_lᵀA_l + penalties, rhs = Σ c_l A_lᵀ(z_l − n_l) + λ_t·w_prev.
    std::fill(hessian.begin(), hessian.end(), 0.0);
    std::fill(rhs.begin(), rhs.end(), 0.0);
    for (std::size_t i = 0; i < K; ++i) {
      for (std::size_t j = 0; j < K; ++j) hessian[i * n + j] = cached_hessian_[i * K + j];
      hessian[i * n + i] += lambda + lambda_t + kRidgeRel * s2;
      // The sparsity prior is linear in w (w ≥ 0): it only shifts the rhs
      // (these normal equations minimise half the objective).
      rhs[i] = lambda_t * w_prev[i] - 0.5 * config_.sparsity * cached_hessian_[i * K + i];
    }
    const glm::dmat3 rt = glm::transpose(pose.R);
    for (std::size_t l = 0; l < L; ++l) {
      if (c[l] == 0.0) continue;
      const glm::dvec3 e = rt * (observed.points[l] - pose.t) - model_.neutral[l];
      const glm::dvec3& q = x[l];
      const double rigid[3][6] = {{0, q.z, -q.y, 1, 0, 0}, {-q.z, 0, q.x, 0, 1, 0}, {q.y, -q.x, 0, 0, 0, 1}};
      for (int a = 0; a < 3; ++a) {
        const double* b = &basis_[(3 * l + a) * K];
        const double ce = c[l] * e[a];
        for (std::size_t k = 0; k < K; ++k) {
          rhs[k] += b[k] * ce;
          if (b[k] == 0.0) continue;
          for (int j = 0; j < 6; ++j) hessian[k * n + K + j] += c[l] * b[k] * rigid[a][j];
        }
        for (int i = 0; i < 6; ++i) {
          rhs[K + i] += rigid[a][i] * ce;
          for (int j = 0; j <= i; ++j) hessian[(K + i) * n + K + j] += c[l] * rigid[a][i] * rigid[a][j];
        }
      }
    }
    for (std::size_t i = K; i < n; ++i)
      for (std::size_t j = 0; j < i; ++j) {
        if (j < K) hessian[i * n + j] = hessian[j * n + i];
        else hessian[j * n + i] = hessian[i * n + j];
      }
    // Warm start: the current weights (so the last frame's / alternation's
    // active set) and no rigid correction.
    std::copy(w.begin(), w.end(), theta.begin());
    std::fill(theta.begin() + static_cast<std::ptrdiff_t>(K), theta.end(), 0.0);
    if (!solve_box_qp(hessian, rhs, lo, hi, theta, static_cast<int>(10 * n + 10)).positive_definite)
      fail(ErrorCode::kFit, "fit_3d: the normal equations are singular (landmarks nearly collinear?)");
    const double change = max_abs_difference(std::span<const double>(theta).first(K), w);
    std::copy(theta.begin(), theta.begin() + static_cast<std::ptrdiff_t>(K), w.begin());
    evaluate_model();
    pose = align();  // the exact pose for the new weights
    if (change <= config_.tolerance) {
      fit.converged = true;
      break;
    }
  }

  double sum_sq = 0.0, sum_c = 0.0;
  for (std::size_t l = 0; l < L; ++l) {
    if (c[l] == 0.0) continue;
    const glm::dvec3 r = pose.R * x[l] + pose.t - observed.points[l];
    sum_sq += c[l] * (r.x * r.x + r.y * r.y + r.z * r.z);
    sum_c += c[l];
  }
  fit.head_R = pose.R;
  fit.head_t = pose.t;
  fit.weights.assign(w.begin(), w.end());
  fit.output_weights = fit.weights;
  fit.rms_residual = std::sqrt(sum_sq / sum_c);
  previous_ = fit;
  return fit;
}

// fit_2d ----------------------------------------------------------------------

std::optional<glm::dvec2> project(const MonoCamera& camera, const glm::dvec3& world) {
  check_camera(camera);
  const glm::dvec3 pc = camera.R * world + camera.t;
  if (!(pc.z > kMinDepth)) return std::nullopt;
  return project_camera_point(camera, pc, nullptr);
}

ExpressionFit ExpressionFitter::fit_2d(const Landmarks2d& observed, const MonoCamera& camera) {
  return fit_views(std::span<const Landmarks2d>(&observed, 1), std::span<const MonoCamera>(&camera, 1));
}

ExpressionFit ExpressionFitter::fit_views(std::span<const Landmarks2d> observed, std::span<const MonoCamera> cameras,
                                          const ViewFitOptions& options) {
  const std::size_t L = model_.landmark_count(), K = model_.shape_count();
  const PoseGuess* start = options.start;
  if (options.pose_only && options.weights_only) fail(ErrorCode::kInput, "fit_views: pose_only and weights_only leave nothing to fit");
  if (!options.free_shapes.empty() && options.free_shapes.size() != K)
    fail(ErrorCode::kInput, "fit_views: {} free-shape flags for {} shapes", options.free_shapes.size(), K);
  // A weight that may not move: pose_only keeps every weight where it
  // starts, a shape that is not free stays at 0.
  const auto fixed = [&](std::size_t k) { return options.pose_only || (!options.free_shapes.empty() && !options.free_shapes[k]); };
  if (observed.empty() || observed.size() != cameras.size())
    fail(ErrorCode::kInput, "fit_views: {} landmark sets for {} cameras (need one per camera, at least one)",
         observed.size(), cameras.size());
  const std::size_t V = observed.size();
  // c[v·L + l]: the weight of landmark l in view v.
  std::vector<double> c;
  c.reserve(V * L);
  std::size_t used_views = 0;
  for (std::size_t v = 0; v < V; ++v) {
    check_camera(cameras[v]);
    const std::vector<double> cv = checked_landmark_weights("fit_views", observed[v].pixels, observed[v].weights, L,
                                                            /*allow_too_few=*/V > 1);
    bool any = false;
    for (double x : cv) any = any || x > 0.0;
    used_views += any ? 1 : 0;
    c.insert(c.end(), cv.begin(), cv.end());
  }
  if (used_views == 0) fail(ErrorCode::kInput, "fit_views: no view has a landmark with weight > 0");
  const std::size_t n = 6 + K;  // δ = (rotation 3, translation 3, weights K)

  // State: x_w = R·x(w) + t. Steps rotate about the head origin,
  // R ← exp([δr]×)·R, so rotation and translation stay decoupled.
  glm::dmat3 R(1.0);
  glm::dvec3 t(0.0);
  std::vector<double> w(K, 0.0), w_prev(K, 0.0);
  if (previous_) std::copy(previous_->weights.begin(), previous_->weights.end(), w_prev.begin());

  std::vector<glm::dvec3> x(L);
  const auto evaluate_model = [&](const std::vector<double>& weights) {
    for (std::size_t l = 0; l < L; ++l) {
      glm::dvec3 p = model_.neutral[l];
      for (std::size_t k = 0; k < K; ++k)
        if (weights[k] != 0.0) p += weights[k] * model_.deltas[k][l];
      x[l] = p;
    }
  };
  const auto in_front = [&](const glm::dmat3& rot, const glm::dvec3& trans) {
    for (std::size_t v = 0; v < V; ++v)
      for (std::size_t l = 0; l < L; ++l)
        if (c[v * L + l] > 0.0 && !((cameras[v].R * (rot * x[l] + trans) + cameras[v].t).z > kMinDepth)) return false;
    return true;
  };

  bool initialised = false;
  if (start || previous_) {
    R = start ? start->R : previous_->head_R;
    t = start ? start->t : previous_->head_t;
    w = w_prev;
    for (std::size_t k = 0; k < K; ++k)
      if (!options.pose_only && fixed(k)) w[k] = 0.0;
    evaluate_model(w);
    initialised = in_front(R, t);
  }
  if (!initialised) {
    // Cold start: PnP on the neutral face in the view with the most
    // landmarks. SQPnP is globally optimal and works from 3 points
    // (ITERATIVE's DLT would need 6).
    std::size_t best = 0, best_count = 0;
    for (std::size_t v = 0; v < V; ++v) {
      std::size_t count = 0;
      for (std::size_t l = 0; l < L; ++l) count += c[v * L + l] > 0.0 ? 1 : 0;
      if (count > best_count) {
        best = v;
        best_count = count;
      }
    }
    if (best_count < 4)
      fail(ErrorCode::kInput, "fit_views: no view has 4 landmarks with weight > 0 for a first pose (best: {})", best_count);
    const MonoCamera& camera = cameras[best];
    std::vector<cv::Point3d> object;
    std::vector<cv::Point2d> image;
    for (std::size_t l = 0; l < L; ++l) {
      if (c[best * L + l] == 0.0) continue;
      object.emplace_back(model_.neutral[l].x, model_.neutral[l].y, model_.neutral[l].z);
      image.emplace_back(observed[best].pixels[l].x, observed[best].pixels[l].y);
    }
    cv::Vec3d rvec, tvec;
    bool ok = false;
    try {
      ok = cv::solvePnP(object, image, cv::Mat(camera.K), camera.distortion, rvec, tvec, false, cv::SOLVEPNP_SQPNP);
    } catch (const cv::Exception& e) {
      fail(ErrorCode::kFit, "fit_2d: cv::solvePnP failed on {} landmarks: {}", object.size(), e.what());
    }
    if (!ok) fail(ErrorCode::kFit, "fit_2d: cv::solvePnP found no head pose for {} landmarks", object.size());
    cv::Matx33d r_mc;
    cv::Rodrigues(rvec, r_mc);
    glm::dmat3 model_to_camera;
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 3; ++col) model_to_camera[col][row] = r_mc(row, col);
    // x_c = R_mc·x_m + t_mc = R_c·(R·x_m + t) + t_c.
    R = glm::transpose(camera.R) * model_to_camera;
    t = glm::transpose(camera.R) * (glm::dvec3(tvec[0], tvec[1], tvec[2]) - camera.t);
    std::fill(w.begin(), w.end(), 0.0);
    evaluate_model(w);
    if (!in_front(R, t)) fail(ErrorCode::kFit, "fit_2d: no head pose puts the observed landmarks in front of the camera");
  }

  // Residuals r (2 per landmark and view) and, optionally, the Jacobian
  // (2VL × n) at (rot, trans) with the model evaluated into x. Returns the
  // data cost Σ c‖r‖², +∞ if a landmark is behind a camera.
  const std::size_t rows = 2 * V * L;
  std::vector<double> r(rows), jac(rows * n);
  const auto linearise = [&](const glm::dmat3& rot, const glm::dvec3& trans, bool with_jacobian) {
    double cost = 0.0;
    for (std::size_t v = 0; v < V; ++v) {
      const MonoCamera& camera = cameras[v];
      for (std::size_t l = 0; l < L; ++l) {
        const std::size_t vl = v * L + l;
        if (c[vl] == 0.0) continue;
        const glm::dvec3 q = rot * x[l];
        const glm::dvec3 pc = camera.R * (q + trans) + camera.t;
        if (!(pc.z > kMinDepth)) return kInf;
        double jp[6];
        const glm::dvec2 uv = project_camera_point(camera, pc, with_jacobian ? jp : nullptr);
        r[2 * vl] = uv.x - observed[v].pixels[l].x;
        r[2 * vl + 1] = uv.y - observed[v].pixels[l].y;
        cost += c[vl] * (r[2 * vl] * r[2 * vl] + r[2 * vl + 1] * r[2 * vl + 1]);
        if (!with_jacobian) continue;
        // m = ∂pixel/∂x_w = Jp·R_c (2 × 3); mr = m·R maps model-frame offsets.
        double m[2][3], mr[2][3];
        for (int i = 0; i < 2; ++i)
          for (int j = 0; j < 3; ++j) m[i][j] = jp[3 * i] * camera.R[j][0] + jp[3 * i + 1] * camera.R[j][1] + jp[3 * i + 2] * camera.R[j][2];
        for (int i = 0; i < 2; ++i)
          for (int j = 0; j < 3; ++j) mr[i][j] = m[i][0] * rot[j][0] + m[i][1] * rot[j][1] + m[i][2] * rot[j][2];
        for (int i = 0; i < 2; ++i) {
          double* row = &jac[(2 * vl + i) * n];
          // ∂x_w/∂δr_j = e_j × q.
          row[0] = m[i][1] * (-q.z) + m[i][2] * q.y;
          row[1] = m[i][0] * q.z + m[i][2] * (-q.x);
          row[2] = m[i][0] * (-q.y) + m[i][1] * q.x;
          row[3] = m[i][0];
          row[4] = m[i][1];
          row[5] = m[i][2];
          for (std::size_t k = 0; k < K; ++k) {
            const double* d = &basis_[(3 * l) * K + k];
            row[6 + k] = mr[i][0] * d[0] + mr[i][1] * d[K] + mr[i][2] * d[2 * K];
          }
        }
      }
    }
    return cost;
  };

  double data_cost = linearise(R, t, true);
  // The data term's curvature along each weight at the starting point, h_k,
  // held for the frame: its mean is the penalties' scale s², and the
  // sparsity prior weighs each shape by its own, λ₁·h_k.
  std::vector<double> lambda_1(K, 0.0);  // h_k, then λ₁·h_k
  for (std::size_t row = 0; row < rows; ++row) {
    if (c[row / 2] == 0.0) continue;
    for (std::size_t k = 0; k < K; ++k) lambda_1[k] += c[row / 2] * jac[row * n + 6 + k] * jac[row * n + 6 + k];
  }
  double s2 = 0.0;
  for (double& h : lambda_1) {
    s2 += h;
    h *= config_.sparsity;
  }
  s2 = K > 0 ? s2 / static_cast<double>(K) : 0.0;
  if (!(s2 > 0.0)) s2 = 1.0;
  const bool smooth = previous_.has_value() && config_.temporal_smoothing > 0.0;
  std::vector<double> lambda(K, config_.regularization * s2);  // per shape: the relaxed refit lowers some
  // Per shape, as lambda: the output refit lowers some.
  std::vector<double> lambda_t(K, smooth ? config_.temporal_smoothing * s2 : 0.0);
  // The weights a step may not move: the fixed ones, and in the relaxed
  // refit (Config::relaxed_min_weight) also those off its support.
  std::vector<std::uint8_t> held(K);
  for (std::size_t k = 0; k < K; ++k) held[k] = fixed(k) ? 1 : 0;
  const auto penalty = [&](const std::vector<double>& weights) {
    double p = 0.0;
    for (std::size_t k = 0; k < K; ++k)
      p += lambda[k] * weights[k] * weights[k] + lambda_t[k] * (weights[k] - w_prev[k]) * (weights[k] - w_prev[k]) +
           lambda_1[k] * weights[k];
    return p;
  };
  double cost = data_cost + penalty(w);

  std::vector<double> hessian(n * n), damped(n * n), gradient(n), neg_gradient(n), delta(n), lo(n, -kInf), hi(n, kInf);
  std::vector<double> w_try(K);
  double mu = 1e-3;  // Marquardt damping, relative to the Hessian's diagonal
  bool hold_pose = options.weights_only;  // the output refit holds it too
  ExpressionFit fit;
  // Levenberg–Marquardt from (R, t, w) under the current penalties.
  const auto descend = [&] {
    fit.converged = false;
    for (int it = 1; it <= config_.iterations; ++it) {
      ++fit.iterations;
      // Gauss–Newton model: ½δᵀHδ + gᵀδ with H = JᵀCJ + penalties' curvature.
      std::fill(hessian.begin(), hessian.end(), 0.0);
      std::fill(gradient.begin(), gradient.end(), 0.0);
      for (std::size_t row = 0; row < rows; ++row) {
        const double cl = c[row / 2];
        if (cl == 0.0) continue;
        const double* j = &jac[row * n];
        for (std::size_t a = 0; a < n; ++a) {
          if (j[a] == 0.0) continue;
          const double v = cl * j[a];
          gradient[a] += v * r[row];
          for (std::size_t b = 0; b <= a; ++b) hessian[a * n + b] += v * j[b];
        }
      }
      for (std::size_t k = 0; k < K; ++k) {
        hessian[(6 + k) * n + 6 + k] += lambda[k] + lambda_t[k] + kRidgeRel * s2;
        gradient[6 + k] += lambda[k] * w[k] + lambda_t[k] * (w[k] - w_prev[k]) + 0.5 * lambda_1[k];  // half the objective's gradient, as the rest
      }
      for (std::size_t a = 0; a < n; ++a)
        for (std::size_t b = 0; b < a; ++b) hessian[b * n + a] = hessian[a * n + b];
      double max_diag = 0.0;
      for (std::size_t a = 0; a < n; ++a) max_diag = std::max(max_diag, hessian[a * n + a]);

      bool stop = false;
      while (true) {
        // Damped, bounded step: minimise ½δᵀ(H + μ·diag H)δ + gᵀδ subject to
        // 0 ≤ w + δ_w ≤ 1, exactly; the diagonal is floored so an unobserved
        // weight is still damped.
        damped = hessian;
        for (std::size_t a = 0; a < n; ++a) damped[a * n + a] += mu * std::max(hessian[a * n + a], 1e-12 * max_diag);
        for (std::size_t k = 0; k < K; ++k) {
          lo[6 + k] = held[k] ? 0.0 : -w[k];
          hi[6 + k] = held[k] ? 0.0 : 1.0 - w[k];
        }
        for (std::size_t a = 0; a < 6; ++a) {
          lo[a] = hold_pose ? 0.0 : -kInf;
          hi[a] = hold_pose ? 0.0 : kInf;
        }
        for (std::size_t a = 0; a < n; ++a) neg_gradient[a] = -gradient[a];  // b of ½δᵀAδ − bᵀδ
        std::fill(delta.begin(), delta.end(), 0.0);
        if (!solve_box_qp(damped, neg_gradient, lo, hi, delta, static_cast<int>(10 * n + 10)).positive_definite)
          fail(ErrorCode::kFit, "fit_2d: the damped normal equations are singular (landmarks nearly collinear?)");

        const glm::dvec3 dr{delta[0], delta[1], delta[2]}, dt{delta[3], delta[4], delta[5]};
        const glm::dmat3 R_try = rotation_exp(dr) * R;
        const glm::dvec3 t_try = t + dt;
        for (std::size_t k = 0; k < K; ++k) w_try[k] = std::clamp(w[k] + delta[6 + k], 0.0, 1.0);
        evaluate_model(w_try);
        const double cost_try = linearise(R_try, t_try, false) + penalty(w_try);
        if (cost_try < cost) {
          const double depth = glm::length(cameras.front().R * t + cameras.front().t);
          double weight_step = 0.0;
          for (std::size_t k = 0; k < K; ++k) weight_step = std::max(weight_step, std::abs(w_try[k] - w[k]));
          R = R_try;
          t = t_try;
          w = w_try;
          cost = cost_try;
          data_cost = linearise(R, t, true);  // x already holds x(w)
          mu = std::max(mu / 3.0, 1e-12);
          fit.converged = weight_step <= config_.tolerance && glm::length(dr) <= config_.tolerance &&
                          glm::length(dt) <= config_.tolerance * depth;
          break;
        }
        evaluate_model(w);  // back to x(w) for the next try
        // Predicted decrease of the undamped model, −(gᵀδ + ½δᵀHδ): when even
        // that is lost in rounding we are at the minimum.
        double predicted = 0.0;
        for (std::size_t a = 0; a < n; ++a) {
          double hd = 0.0;
          for (std::size_t b = 0; b < n; ++b) hd += hessian[a * n + b] * delta[b];
          predicted -= gradient[a] * delta[a] + 0.5 * delta[a] * hd;
        }
        if (cost == 0.0 || predicted <= 1e-15 * cost) {
          fit.converged = true;
          stop = true;
          break;
        }
        mu *= 4.0;
        if (mu > 1e12) {  // no descent within any trust region: keep the best point
          stop = true;
          break;
        }
      }
      if (fit.converged || stop) break;
    }
  };
  descend();
  // Relaxed refit (Meinshausen, "Relaxed Lasso", CSDA 2007): the penalties
  // chose which shapes move; refitted with the penalties lowered on those
  // shapes alone (the others held, the pose as free as it was), the shapes'
  // amplitudes are no longer shrunk by them.
  if (config_.relaxed_min_weight > 0.0 && !options.pose_only) {
    bool any = false;
    for (std::size_t k = 0; k < K; ++k) {
      if (w[k] < config_.relaxed_min_weight) held[k] = 1;
      any = any || held[k] == 0;
    }
    if (any) {
      for (std::size_t k = 0; k < K; ++k) {
        if (held[k]) continue;
        lambda[k] *= config_.relaxed_penalty_scale;
        lambda_1[k] *= config_.relaxed_penalty_scale;
      }
      cost = data_cost + penalty(w);
      mu = 1e-3;
      descend();
    }
  }

  double sum_c = 0.0;
  for (double cl : c) sum_c += cl;
  fit.head_R = R;
  fit.head_t = t;
  fit.weights.assign(w.begin(), w.end());
  fit.rms_residual = std::sqrt(data_cost / sum_c);
  fit.output_weights = fit.weights;
  previous_ = fit;  // the fit with its priors: what the next frame starts from
  // Output refit (Config::output_prior_scale): the support the relaxed
  // refit moved, at its pose, with the priors lowered on it.
  bool support = false;
  for (std::size_t k = 0; k < K; ++k) support = support || held[k] == 0;
  if (config_.output_prior_scale < 1.0 && config_.relaxed_min_weight > 0.0 && !options.pose_only && support) {
    for (std::size_t k = 0; k < K; ++k) {
      if (held[k]) continue;
      lambda[k] *= config_.output_prior_scale;
      lambda_1[k] *= config_.output_prior_scale;
      lambda_t[k] *= config_.output_prior_scale;
    }
    hold_pose = true;
    cost = data_cost + penalty(w);
    mu = 1e-3;
    descend();
    const int iterations = fit.iterations;  // the work done, this refit's included
    fit = *previous_;
    fit.iterations = iterations;
    fit.output_weights.assign(w.begin(), w.end());
  }
  return fit;
}

}  // namespace facestream
