#include "facestream/track/multiview_face_tracker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <glm/geometric.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>

#include "facestream/aam/aam_training.h"
#include "facestream/aam/landmarks.h"
#include "facestream/avatar/rigid_pose.h"
#include "facestream/core/clock.h"
#include "facestream/core/error.h"

namespace facestream {
namespace {

constexpr std::size_t kModelLandmarks = 68;
const double kNaN = std::numeric_limits<double>::quiet_NaN();
// A fraction or relative weight: 0 ... 1.
const ValueRange kUnitRange = ValueRange::closed(0.0, 1.0);

bool finite(glm::dvec2 p) { return std::isfinite(p.x) && std::isfinite(p.y); }

glm::dvec3 rotation_log(const glm::dmat3& R) {
  cv::Matx33d r;
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) r(row, col) = R[col][row];
  cv::Vec3d w;
  cv::Rodrigues(r, w);
  return {w[0], w[1], w[2]};
}

}  // namespace

MonoCamera mono_camera(const PinholeCamera& c) {
  MonoCamera m;
  m.K = cv::Matx33d(c.fx, 0, c.cx, 0, c.fy, c.cy, 0, 0, 1);
  m.distortion.assign(c.distortion.begin(), c.distortion.end());
  m.R = c.R;
  m.t = c.t;
  return m;
}

MultiViewTrackerConfig MultiViewTrackerConfig::from_config(const ConfigNode& node) {
  MultiViewTrackerConfig c;
  node.read_in_range("constraint_weight", c.constraint_weight, ValueRange::at_least(0.0));
  node.read_in_range("passes", c.passes, ValueRange::closed(1, 4));
  node.read_in_range("max_disagreement_rel_iod", c.max_disagreement_rel_iod, ValueRange::above(0.0));
  node.read_in_range("coast_frames", c.coast_frames, ValueRange::at_least(0));
  node.read_in_range("verify_every_frames", c.verify_every_frames, ValueRange::at_least(0));
  node.read_in_range("verify_max_offset_rel", c.verify_max_offset_rel, ValueRange::above(0.0));
  node.read_in_range("verify_min_facing_cos", c.verify_min_facing_cos, ValueRange::closed(-1.0, 1.0));

  node.read_in_range("velocity_damping", c.velocity_damping, kUnitRange);
  node.read_in_range("weight_velocity_damping", c.weight_velocity_damping, kUnitRange);
  node.read_in_range("reacquire_start_level", c.reacquire_start_level, ValueRange::at_least(0));
  read_ibug_landmarks(node, "rigid_landmarks", c.rigid_landmarks);
  if (c.rigid_landmarks.size() < 4) node.fail("rigid_landmarks", "need at least 4 for a pose");
  node.read_in_range("rigid_expression_scale_m", c.rigid_expression_scale_m, ValueRange::at_least(0.0));
  node.read("free_shapes", c.free_shapes);
  node.read("joint_pose", c.joint_pose);
  node.read("shape_prior_at_start", c.shape_prior_at_start);
  node.read_in_range("joint_shape_prior_scale", c.joint_shape_prior_scale, kUnitRange);
  read_ibug_landmarks(node, "weak_landmarks", c.weak_landmarks);
  node.read_in_range("weak_landmark_weight", c.weak_landmark_weight, kUnitRange);
  node.read_in_range("neutral_calibration_frames", c.neutral_calibration_frames, ValueRange::at_least(0));
  node.read_in_range("neutral_calibration_max_offset_m", c.neutral_calibration_max_offset_m, ValueRange::above(0.0));
  node.read_in_range("neutral_calibration_ridge", c.neutral_calibration_ridge, ValueRange::above(0.0));
  node.read_in_range("person_appearance_blend", c.person_appearance_blend, kUnitRange);
  node.read_in_range("person_appearance_min_facing_cos", c.person_appearance_min_facing_cos, ValueRange::closed(-1.0, 1.0));
  node.read_in_range("max_step_deg", c.max_step_deg, ValueRange::above(0.0));
  node.read_in_range("max_step_m", c.max_step_m, ValueRange::above(0.0));
  node.read_in_range("min_facing_cos", c.min_facing_cos, ValueRange::closed(-1.0, 1.0));
  node.read_in_range("view_min_facing_cos", c.view_min_facing_cos, ValueRange::closed(-1.0, 1.0));
  node.read_in_range("view_full_facing_cos", c.view_full_facing_cos, ValueRange::closed(-1.0, 1.0));
  node.reject_unknown_keys();
  return c;
}

MultiViewFaceTracker::MultiViewFaceTracker(std::shared_ptr<const AamModel> aam, const IcAamFitter::Config& fit,
                                           const FaceDetector::Config& detect, LandmarkBlendshapeModel face,
                                           const ExpressionFitter::Config& expression,
                                           std::vector<PinholeCamera> cameras,
                                           std::span<const int> ignore_model_landmarks, MultiViewTrackerConfig config,
                                           std::string_view aam_name)
    : aam_(aam),
      fitter_(aam, fit),
      expression_(std::move(face), expression),
      cameras_(std::move(cameras)),
      links_(aam_model_links(aam_->shape.point_count(), ignore_model_landmarks, aam_name)),
      config_(config) {
  if (cameras_.empty()) throw std::invalid_argument("MultiViewFaceTracker: no cameras");
  if (expression_.model().landmark_count() != kModelLandmarks)
    throw std::invalid_argument("MultiViewFaceTracker: the face model must have the 68 iBUG landmarks");
  rigid_.assign(kModelLandmarks, 0);
  for (int l : config_.rigid_landmarks) rigid_.at(static_cast<std::size_t>(l)) = 1;
  check_in_range("MultiViewFaceTracker: weak_landmark_weight", config_.weak_landmark_weight, kUnitRange);
  joint_weight_.assign(kModelLandmarks, 1.0f);
  for (int l : config_.weak_landmarks) {
    if (l < 0 || l >= static_cast<int>(kModelLandmarks))
      precondition_failed("MultiViewFaceTracker: weak_landmarks holds {}; iBUG indices are 0 ... 67", l);
    joint_weight_[static_cast<std::size_t>(l)] = static_cast<float>(config_.weak_landmark_weight);
  }
  free_shapes_ = free_shape_mask(expression_.model(), config_.free_shapes, "pipeline.tracking.multiview.free_shapes");
  for (const PinholeCamera& c : cameras_) {
    mono_.push_back(mono_camera(c));
    detectors_.push_back(std::make_unique<FaceDetector>(detect));
  }
  frontal_cascade_only_ = detect.profile_cascade_path.empty();
  check_detector_ = std::make_unique<FaceDetector>(detect);
}

MultiViewFaceTracker::~MultiViewFaceTracker() = default;

void MultiViewFaceTracker::reset() {
  last_.reset();
  before_last_.reset();
  previous_index_.reset();
  weights_.clear();
  shown_weights_.clear();
  coasted_ = 0;
  expression_.reset();
  check_ = {};  // a check of the face forgotten here would judge the next one (waits for it to finish)
}

void MultiViewFaceTracker::warm_up() {
  const auto blank = [&](std::size_t v) {
    return cv::Mat(std::max(1, cameras_[v].height), std::max(1, cameras_[v].width), CV_8UC3, cv::Scalar(0, 0, 0));
  };
  tbb::parallel_for(std::size_t{0}, cameras_.size(), [&](std::size_t v) { detectors_[v]->detect(blank(v)); });
  check_detector_->detect(blank(0));
}

std::vector<glm::dvec2> MultiViewFaceTracker::project_face(std::size_t v, const Pose& pose,
                                                           std::span<const float> weights) const {
  const std::vector<glm::dvec3> model =
      weights.empty() ? face().neutral : face().landmarks(weights);
  std::vector<glm::dvec2> px(model.size(), glm::dvec2(kNaN));
  for (std::size_t l = 0; l < model.size(); ++l)
    if (const auto p = project(mono_[v], pose.R * model[l] + pose.t)) px[l] = *p;
  return px;
}

double MultiViewFaceTracker::face_scale_px(std::span<const glm::dvec2> model_px) const {
  const glm::dvec2 a = model_px[static_cast<std::size_t>(links_.scale_landmarks[0])];
  const glm::dvec2 b = model_px[static_cast<std::size_t>(links_.scale_landmarks[1])];
  return finite(a) && finite(b) ? glm::length(a - b) : 0.0;
}

bool MultiViewFaceTracker::shape_from_projection(std::size_t v, std::span<const glm::dvec2> model_px,
                                                 Landmarks& shape) const {
  const PinholeCamera& cam = cameras_[v];
  // The tied vertices whose partners land in the image; the rest are free.
  std::vector<glm::dvec2> target = aam_vertex_targets(links_, model_px);
  for (glm::dvec2& p : target)
    if (finite(p) && (p.x < 0 || p.y < 0 || p.x > cam.width - 1 || p.y > cam.height - 1)) p = glm::dvec2(kNaN);
  return aam_shape_through(aam_->shape, target, fitter_.config().shape_clamp_sigma, shape);
}

double MultiViewFaceTracker::disagreement(const Landmarks& aam, std::span<const glm::dvec2> model_px) const {
  double sum = 0;
  int count = 0;
  for (std::size_t i = 0; i < links_.vertex_landmark.size() && i < aam.size(); ++i) {
    const int l = links_.vertex_landmark[i];
    if (l < 0 || !finite(model_px[static_cast<std::size_t>(l)])) continue;
    const glm::dvec2 d = glm::dvec2(aam.x[i], aam.y[i]) - model_px[static_cast<std::size_t>(l)];
    sum += glm::dot(d, d);
    ++count;
  }
  return count ? std::sqrt(sum / count) : std::numeric_limits<double>::infinity();
}

std::optional<AamFitResult> MultiViewFaceTracker::fit_to_projection(const cv::Mat& image, std::size_t v,
                                                                    std::span<const glm::dvec2> model_px,
                                                                    const Landmarks* start, int start_level, float prior_scale) const {
  Landmarks projected;
  if (!shape_from_projection(v, model_px, projected)) return std::nullopt;
  AamShapeConstraint constraint =
      tied_constraint(projected, aam_vertex_targets(links_, model_px), static_cast<float>(config_.constraint_weight));
  constraint.prior_at_start = config_.shape_prior_at_start;
  constraint.prior_scale = prior_scale;
  return fitter_.fit(image, start ? *start : projected, start_level, config_.constraint_weight > 0 ? &constraint : nullptr);
}

void MultiViewFaceTracker::fit_views_from_projection(std::span<const cv::Mat> frames, MultiViewFrame& out,
                                                     const Pose& pose, std::span<const float> weights,
                                                     int start_level, bool from_previous_fit, float prior_scale) {
  tbb::parallel_for(std::size_t{0}, cameras_.size(), [&](std::size_t v) {
    MultiViewView& view = out.views[v];
    if (v >= frames.size() || frames[v].empty()) {
      view.outcome = MultiViewView::Outcome::kNoFrame;
      return;
    }
    const std::int64_t cpu0 = thread_cpu_now_ns();
    view.model_px = project_face(v, pose, weights);
    const double facing = facing_cos(v, pose);
    if (facing < config_.view_min_facing_cos) {
      view.outcome = MultiViewView::Outcome::kTurnedAway;
      view.cpu_ns += thread_cpu_now_ns() - cpu0;
      return;
    }
    const double fade = config_.view_full_facing_cos - config_.view_min_facing_cos;
    view.facing_weight = fade > 0 ? std::clamp((facing - config_.view_min_facing_cos) / fade, 0.0, 1.0) : 1.0;
    const bool resume = from_previous_fit && !view.fit.landmarks.empty() && view.outcome != MultiViewView::Outcome::kNoFrame &&
                        view.outcome != MultiViewView::Outcome::kOutside;
    std::optional<AamFitResult> fit =
        fit_to_projection(frames[v], v, view.model_px, resume ? &view.fit.landmarks : nullptr, start_level, prior_scale);
    if (!fit) {
      view.outcome = MultiViewView::Outcome::kOutside;
      view.cpu_ns += thread_cpu_now_ns() - cpu0;
      return;
    }
    view.fit = std::move(*fit);
    if (view.fit.failed || view.fit.landmarks.empty()) {
      view.outcome = MultiViewView::Outcome::kFitFailed;
    } else {
      view.disagreement_px = disagreement(view.fit.landmarks, view.model_px);
      const double scale = face_scale_px(view.model_px);
      view.outcome = scale > 0 && view.disagreement_px <= config_.max_disagreement_rel_iod * scale
                         ? MultiViewView::Outcome::kUsed
                         : MultiViewView::Outcome::kDisagrees;
    }
    view.cpu_ns += thread_cpu_now_ns() - cpu0;
  });
}

bool MultiViewFaceTracker::fit_3d(MultiViewFrame& out, const Pose* start, bool rigid) {
  const std::int64_t cpu0 = thread_cpu_now_ns();
  // While calibrating, the face is the neutral face: its weights stay 0.
  const bool neutral = calibrating();
  rigid = rigid || neutral;
  if (neutral) {
    if (std::optional<ExpressionFit> previous = expression_.previous()) {
      std::fill(previous->weights.begin(), previous->weights.end(), 0.0f);
      expression_.set_previous(std::move(previous));
    }
  }
  // The rigid pass trusts a rigid landmark as far as the expression the
  // frame starts from leaves it where the neutral face has it.
  std::vector<float> trust(kModelLandmarks, 1.0f);
  if (rigid && !neutral && config_.rigid_expression_scale_m > 0.0) {
    if (const std::optional<ExpressionFit> starting = expression_.previous()) {
      const std::vector<glm::dvec3> expressed = face().landmarks(starting->weights);
      for (std::size_t l = 0; l < kModelLandmarks; ++l) {
        if (!rigid_[l]) continue;
        const double q = glm::length(expressed[l] - face().neutral[l]) / config_.rigid_expression_scale_m;
        trust[l] = static_cast<float>(1.0 / (1.0 + q * q));
      }
    }
  }
  std::vector<Landmarks2d> observed(cameras_.size());
  std::size_t used = 0;
  for (std::size_t v = 0; v < cameras_.size(); ++v) {
    const MultiViewView& view = out.views[v];
    if (view.outcome != MultiViewView::Outcome::kUsed) {
      observed[v].pixels.assign(kModelLandmarks, glm::dvec2(kNaN));
      observed[v].weights.assign(kModelLandmarks, 0.0f);
      continue;
    }
    ++used;
    observed[v] = observed_model_landmarks(links_, view.fit.landmarks, rigid ? std::span<const std::uint8_t>(rigid_)
                                                                             : std::span<const std::uint8_t>());
    for (std::size_t l = 0; l < kModelLandmarks; ++l)
      observed[v].weights[l] *= static_cast<float>(view.facing_weight) * (rigid ? trust[l] : joint_weight_[l]);
  }
  out.views_used = used;
  bool ok = false;
  if (used > 0) {
    try {
      ExpressionFitter::PoseGuess guess;
      ExpressionFitter::ViewFitOptions options;
      if (start) {
        guess = {start->R, start->t};
        options.start = &guess;
      }
      options.pose_only = rigid;
      options.weights_only = !rigid && !config_.joint_pose && start != nullptr;
      options.free_shapes = free_shapes_;
      const ExpressionFit fit = expression_.fit_views(observed, mono_, options);
      out.head_R = fit.head_R;
      out.head_t = fit.head_t;
      out.weights = fit.output_weights;
      out.prior_weights = fit.weights;
      out.rms_px = fit.rms_residual;
      ok = true;
    } catch (const Error&) {
      ok = false;
    }
  }
  out.fit_3d_cpu_ns += thread_cpu_now_ns() - cpu0;
  return ok;
}

void MultiViewFaceTracker::calibrate_neutral(std::span<const cv::Mat> frames, const MultiViewFrame& out) {
  // The frame's used views are kept (grey) until the last calibration
  // frame: the offsets are solved from them only once the AAM that will
  // track the face is known, since its bias is what they calibrate.
  for (std::size_t v = 0; v < cameras_.size(); ++v) {
    const MultiViewView& view = out.views[v];
    if (view.outcome != MultiViewView::Outcome::kUsed || v >= frames.size() || frames[v].empty()) continue;
    NeutralCalibration::View kept;
    kept.camera = v;
    kept.R = out.head_R;
    kept.t = out.head_t;
    kept.facing_weight = view.facing_weight;
    kept.landmarks = view.fit.landmarks;
    kept.straight_on = facing_cos(v, Pose{out.head_R, out.head_t}) >= config_.person_appearance_min_facing_cos;
    if (config_.person_appearance_blend > 0.0) {  // the image is needed only to learn the appearance and refit
      if (frames[v].channels() == 1)
        kept.gray = frames[v].clone();
      else
        cv::cvtColor(frames[v], kept.gray, frames[v].channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
    }
    calibration_.views.push_back(std::move(kept));
  }
  if (++calibration_.frames < config_.neutral_calibration_frames) return;

  std::vector<AamTrainingSample> samples;
  for (const NeutralCalibration::View& k : calibration_.views)
    if (k.straight_on && !k.gray.empty()) samples.push_back({k.gray, k.landmarks, std::nullopt});
  if (!samples.empty()) {
    // The person's own appearance, from the calibration views that see the
    // face straight on, at their fits (Gross, Matthews & Baker 2005: a
    // person-specific AAM fits that face far better than a generic one).
    // Every view the offsets are solved from is then refitted with it from
    // where it stood, under the same 2D+3D constraint to the neutral face:
    // the offsets calibrate the bias of the AAM that tracks from now on.
    aam_ = std::make_shared<const AamModel>(adapt_mean_appearance(*aam_, samples, config_.person_appearance_blend));
    fitter_ = IcAamFitter(aam_, fitter_.config());
    const std::vector<float> neutral_weights(face().shape_count(), 0.0f);
    tbb::parallel_for(std::size_t{0}, calibration_.views.size(), [&](std::size_t i) {
      NeutralCalibration::View& k = calibration_.views[i];
      if (k.gray.empty()) return;
      const std::optional<AamFitResult> refit = fit_to_projection(
          k.gray, k.camera, project_face(k.camera, Pose{k.R, k.t}, neutral_weights), &k.landmarks, 0);
      if (refit && !refit->failed && !refit->landmarks.empty()) k.landmarks = refit->landmarks;
    });
  }

  // Residual of landmark l in a view, linear in its model-frame offset d:
  // a − p(R(n + d) + t) ≈ (a − p(Rn + t)) − J·d, with J = ∂p/∂d by central
  // differences (millimetre steps; the projection is smooth at that scale).
  // The face is taken as neutral: its weights are 0 here, whatever the fit
  // read into the AAMs' offsets.
  const std::size_t L = kModelLandmarks;
  std::vector<glm::dmat3> curvature(L, glm::dmat3(0.0));
  std::vector<glm::dvec3> rhs(L, glm::dvec3(0.0));
  constexpr double kStep = 1e-3;
  for (const NeutralCalibration::View& k : calibration_.views) {
    const Landmarks2d seen = observed_model_landmarks(links_, k.landmarks, {});
    for (std::size_t l = 0; l < L; ++l) {
      const double c = seen.weights[l] * k.facing_weight;
      if (!(c > 0.0)) continue;
      const glm::dvec3 n = face().neutral[l];
      const auto p = project(mono_[k.camera], k.R * n + k.t);
      if (!p) continue;
      glm::dvec2 jac[3];
      bool ok = true;
      for (int j = 0; j < 3 && ok; ++j) {
        glm::dvec3 e(0.0);
        e[j] = kStep;
        const auto hi = project(mono_[k.camera], k.R * (n + e) + k.t);
        const auto lo = project(mono_[k.camera], k.R * (n - e) + k.t);
        ok = hi && lo;
        if (ok) jac[j] = (*hi - *lo) / (2.0 * kStep);
      }
      if (!ok) continue;
      const glm::dvec2 r = seen.pixels[l] - *p;
      for (int i = 0; i < 3; ++i) {
        rhs[l][i] += c * glm::dot(jac[i], r);
        for (int j = 0; j < 3; ++j) curvature[l][j][i] += c * glm::dot(jac[i], jac[j]);
      }
    }
  }
  std::vector<glm::dvec3> neutral = face().neutral;
  std::vector<double> seen(L, 0.0);  // 1: the landmark was calibrated
  for (std::size_t l = 0; l < L; ++l) {
    glm::dmat3 A = curvature[l];
    const double scale = (A[0][0] + A[1][1] + A[2][2]) / 3.0;
    if (!(scale > 0.0)) continue;  // a landmark no view saw keeps the model's place
    for (int i = 0; i < 3; ++i) A[i][i] += config_.neutral_calibration_ridge * scale;
    glm::dvec3 d = glm::inverse(A) * rhs[l];
    const double length = glm::length(d);
    if (!std::isfinite(length)) continue;
    if (length > config_.neutral_calibration_max_offset_m) d *= config_.neutral_calibration_max_offset_m / length;
    neutral[l] += d;
    seen[l] = 1.0;
  }
  // Offsets that together turn or shift the face are no AAM bias: they are
  // the calibration frames' pose error, which the model would then carry
  // into every later pose. Only what is not a rigid motion is kept (fast,
  // rig-2cam / ring: rotation median 1.18 / 1.56 -> 1.03 / 1.32 deg).
  if (const std::optional<RigidPose> rigid = weighted_kabsch(face().neutral, neutral, seen))
    for (glm::dvec3& x : neutral) x = glm::transpose(rigid->R) * (x - rigid->t);
  expression_.set_neutral(std::move(neutral));
  calibration_.applied = true;
  calibration_.views.clear();
  calibration_.views.shrink_to_fit();
}

void MultiViewFaceTracker::start_check(std::span<const cv::Mat> frames, MultiViewFrame& out) {
  // The camera the face turns to most, among those with a frame and the
  // face in view: the frontal cascade's best chance.
  std::optional<std::size_t> best;
  double best_cos = -2.0;
  for (std::size_t v = 0; v < cameras_.size(); ++v) {
    if (v >= frames.size() || frames[v].empty() || out.views[v].model_px.empty()) continue;
    const double c = facing_cos(v, {out.head_R, out.head_t});
    if (c > best_cos) {
      best_cos = c;
      best = v;
    }
  }
  if (!best) return;
  glm::dvec2 lo(std::numeric_limits<double>::infinity()), hi(-std::numeric_limits<double>::infinity());
  for (const glm::dvec2& p : out.views[*best].model_px)
    if (finite(p)) {
      lo = glm::min(lo, p);
      hi = glm::max(hi, p);
    }
  if (!(hi.x > lo.x && hi.y > lo.y)) return;
  out.views[*best].detector_ran = true;
  // The whole frame: a face that slid far has left any search window
  // around its projection (detect_near missed 1 run in 6 on a loaded
  // machine). Any detection at the face agrees (another person may be in
  // view); no detection at all decides nothing (the frontal cascade misses
  // turned faces).
  const bool facing_applies = frontal_cascade_only_;
  const double max_offset_rel = config_.verify_max_offset_rel, min_facing_cos = config_.verify_min_facing_cos;
  check_ = std::async(std::launch::async, [detector = check_detector_.get(), image = frames[*best].clone(),
                                           centre = 0.5 * (lo + hi), best_cos, facing_applies, max_offset_rel,
                                           min_facing_cos] {
    const std::vector<cv::Rect2f> faces = detector->detect(image);
    for (const cv::Rect2f& f : faces) {
      const glm::dvec2 box_centre(f.x + 0.5 * f.width, f.y + 0.5 * f.height);
      if (glm::length(centre - box_centre) <= max_offset_rel * f.width) return !facing_applies || best_cos >= min_facing_cos;
    }
    return faces.empty();
  });
}

double MultiViewFaceTracker::facing_cos(std::size_t v, const Pose& pose) const {
  // The model looks along +z: the face is seen by a camera in front of it.
  const glm::dvec3 forward = pose.R * glm::dvec3(0, 0, 1);
  return glm::dot(forward, glm::normalize(cameras_[v].center() - pose.t));
}

bool MultiViewFaceTracker::faces_a_used_camera(const Pose& pose) const {
  for (std::size_t v = 0; v < cameras_.size(); ++v)
    if (facing_cos(v, pose) > config_.min_facing_cos) return true;
  return false;
}

double MultiViewFaceTracker::extrapolation(double damping, std::uint64_t frames_ahead) const {
  return damping * static_cast<double>(frames_ahead) / static_cast<double>(last_step_);
}

std::optional<MultiViewFaceTracker::Pose> MultiViewFaceTracker::predict(std::uint64_t frames_ahead) const {
  if (!last_) return std::nullopt;
  if (!before_last_ || last_step_ == 0) return last_;
  const double f = extrapolation(config_.velocity_damping, frames_ahead);
  Pose p;
  p.R = rotation_exp(f * rotation_log(last_->R * glm::transpose(before_last_->R))) * last_->R;
  p.t = last_->t + f * (last_->t - before_last_->t);
  return p;
}

std::vector<float> MultiViewFaceTracker::predict_weights(std::uint64_t frames_ahead) const {
  if (!before_last_ || last_step_ == 0 || weights_before_.size() != weights_.size()) return weights_;
  const double f = extrapolation(config_.weight_velocity_damping, frames_ahead);
  std::vector<float> w(weights_.size());
  for (std::size_t k = 0; k < w.size(); ++k)
    w[k] = static_cast<float>(std::clamp(weights_[k] + f * (weights_[k] - weights_before_[k]), 0.0, 1.0));
  return w;
}

bool MultiViewFaceTracker::acquire(std::span<const cv::Mat> frames, MultiViewFrame& out) {
  tbb::parallel_for(std::size_t{0}, cameras_.size(), [&](std::size_t v) {
    MultiViewView& view = out.views[v];
    if (v >= frames.size() || frames[v].empty()) {
      view.outcome = MultiViewView::Outcome::kNoFrame;
      return;
    }
    const std::int64_t cpu0 = thread_cpu_now_ns();
    view.detector_ran = true;
    const std::vector<cv::Rect2f> boxes = detectors_[v]->detect(frames[v]);
    view.outcome = MultiViewView::Outcome::kFitFailed;
    if (!boxes.empty()) {
      view.fit = fitter_.fit_from_box(frames[v], boxes.front());
      if (!view.fit.failed && !view.fit.landmarks.empty()) view.outcome = MultiViewView::Outcome::kUsed;
    }
    view.cpu_ns += thread_cpu_now_ns() - cpu0;
  });
  expression_.reset();
  if (!fit_3d(out, nullptr, true)) return false;
  // The cold fit trusted every detected view's unconstrained AAM. Two ways
  // to refine it, the one whose used views the AAMs explain better (lower
  // mean appearance residual) wins:
  //  - the weights at the cold pose, every AAM resumed from its cold fit
  //    (holds when the cold pose is off by a lot: the 4-camera ring's wide
  //    views);
  //  - a tracked frame's passes from the cold face's projection, pose
  //    included (the first frame of a yaw sweep: 2.8 degrees off against
  //    8.6 the other way, 1.0-1.5 once tracking).
  const Pose cold_pose{out.head_R, out.head_t};
  const std::vector<float> cold_weights = out.prior_weights;
  const std::optional<ExpressionFit> cold = expression_.previous();
  MultiViewFrame kept = out;
  // The trained prior here too, not joint_shape_prior_scale: these AAMs resume
  // from unconstrained cold fits (the ring, fast: 0.567 against 0.578 scaled).
  fit_views_from_projection(frames, kept, cold_pose, cold_weights, 0, true, 1.0f);
  const bool kept_ok = fit_3d(kept, &cold_pose, false) && faces_a_used_camera({kept.head_R, kept.head_t});
  const std::optional<ExpressionFit> kept_fit = expression_.previous();
  expression_.set_previous(cold);
  Pose pose = cold_pose;
  std::vector<float> weights = cold_weights;
  const bool refined_ok = fit_passes(frames, out, pose, weights, 0) && faces_a_used_camera(pose);
  out.head_R = pose.R;
  out.head_t = pose.t;
  out.prior_weights = weights;  // out.weights: the last pass's, to show
  const auto mean_residual = [](const MultiViewFrame& f) {
    double sum = 0;
    int n = 0;
    for (const MultiViewView& v : f.views)
      if (v.outcome == MultiViewView::Outcome::kUsed) {
        sum += v.fit.residual_rms;
        ++n;
      }
    return n ? sum / n : std::numeric_limits<double>::infinity();
  };
  if (kept_ok && (!refined_ok || mean_residual(kept) < mean_residual(out))) {
    out = std::move(kept);
    expression_.set_previous(kept_fit);
  }
  return kept_ok || refined_ok;
}

bool MultiViewFaceTracker::fit_passes(std::span<const cv::Mat> frames, MultiViewFrame& out, Pose& pose,
                                      std::vector<float>& weights, int first_level) {
  // Every pass's 3D fit keeps its temporal prior to the previous frame.
  const std::optional<ExpressionFit> previous_frame = expression_.previous();
  // Only a prior at the start holds a shape short of its expression; one at
  // the mean is what keeps a generic model from drifting.
  const float joint_prior = config_.shape_prior_at_start ? static_cast<float>(config_.joint_shape_prior_scale) : 1.0f;
  for (int pass = 0; pass < config_.passes; ++pass) {
    fit_views_from_projection(frames, out, pose, weights, pass == 0 ? first_level : 0, pass > 0,
                              pass > 0 ? joint_prior : 1.0f);
    expression_.set_previous(previous_frame);
    if (pass == 0 && config_.passes > 1 && previous_frame && weights.size() == previous_frame->weights.size()) {
      // The rigid pass holds the weights the frame starts from (the
      // prediction), not the last frame's.
      ExpressionFit start = *previous_frame;
      start.weights = weights;
      expression_.set_previous(std::move(start));
    }
    if (!fit_3d(out, &pose, pass == 0 && config_.passes > 1)) return pass > 0;
    pose = {out.head_R, out.head_t};
    weights = out.prior_weights;
  }
  return true;
}

MultiViewFrame MultiViewFaceTracker::track(std::span<const cv::Mat> frames, std::uint64_t frame_index) {
  MultiViewFrame out;
  out.views.resize(cameras_.size());
  if (previous_index_ && frame_index <= *previous_index_) reset();  // a step back (a loop): start again
  previous_index_ = frame_index;

  bool fitted = false;
  if (last_) {
    const std::uint64_t ahead = frame_index - last_index_;
    const Pose predicted = *predict(ahead);
    // After a gap the prediction is further off: start coarser, as after coasting.
    const int level = coasted_ > 0 || ahead > 2 ? config_.reacquire_start_level : 0;
    const std::optional<ExpressionFit> previous_frame = expression_.previous();
    Pose pose = predicted;
    std::vector<float> weights = predict_weights(ahead);
    fitted = fit_passes(frames, out, pose, weights, level);
    // A fit that jumped away from the prediction slipped off the face.
    if (fitted) {
      const double steps = static_cast<double>(std::max<std::uint64_t>(1, ahead));
      const double turn_deg = glm::length(rotation_log(pose.R * glm::transpose(predicted.R))) * 57.29577951308232;
      if (turn_deg > config_.max_step_deg * steps || glm::length(pose.t - predicted.t) > config_.max_step_m * steps)
        fitted = false;
      if (fitted && !faces_a_used_camera(pose)) fitted = false;
    }
    // Now and then, the cascade on the face (start_check): a contradiction
    // means the face slid off the head, and the search starts again in
    // this frame. The answer comes some frames after its question.
    if (fitted && check_.valid() && check_.wait_for(std::chrono::seconds(0)) == std::future_status::ready && !check_.get()) {
      fitted = false;
      coasted_ = config_.coast_frames;  // no coasting on a face known to be wrong
    }
    if (fitted && config_.verify_every_frames > 0 && !check_.valid() &&
        frame_index >= verified_index_ + static_cast<std::uint64_t>(config_.verify_every_frames)) {
      verified_index_ = frame_index;
      out.head_R = pose.R;
      out.head_t = pose.t;
      start_check(frames, out);
    }
    if (fitted) {
      out.head_R = pose.R;
      out.head_t = pose.t;
      out.prior_weights = weights;  // out.weights: the last pass's, to show
      out.state = MultiViewFrame::State::kTracking;
    } else {
      expression_.set_previous(previous_frame);
      if (++coasted_ <= config_.coast_frames) {
        out.state = MultiViewFrame::State::kCoasting;
        out.head_R = predicted.R;
        out.head_t = predicted.t;
        out.weights = shown_weights_;
        out.prior_weights = weights_;
        for (std::size_t v = 0; v < cameras_.size(); ++v)
          if (out.views[v].outcome != MultiViewView::Outcome::kNoFrame) out.views[v].model_px = project_face(v, predicted, weights_);
        return out;
      }
      reset();  // truly lost: search every view again, now
      previous_index_ = frame_index;
      out = MultiViewFrame{};
      out.views.resize(cameras_.size());
    }
  }
  if (!fitted) {
    if (!acquire(frames, out)) {
      expression_.reset();
      out.state = MultiViewFrame::State::kLost;
      out.weights.clear();
      out.prior_weights.clear();
      return out;
    }
    out.state = MultiViewFrame::State::kAcquired;
    verified_index_ = frame_index;
    before_last_.reset();
    last_.reset();
  }
  // Remember the fit and project it into every view with a frame.
  if (last_) {
    before_last_ = last_;
    weights_before_ = weights_;
    last_step_ = std::max<std::uint64_t>(1, frame_index - last_index_);
  }
  last_ = Pose{out.head_R, out.head_t};
  last_index_ = frame_index;
  weights_ = out.prior_weights;
  shown_weights_ = out.weights;
  coasted_ = 0;
  if (calibrating() && out.state == MultiViewFrame::State::kTracking)
    calibrate_neutral(frames, out);
  for (std::size_t v = 0; v < cameras_.size(); ++v)
    if (out.views[v].outcome != MultiViewView::Outcome::kNoFrame) out.views[v].model_px = project_face(v, *last_, weights_);
  return out;
}

}  // namespace facestream
