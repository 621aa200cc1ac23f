// MultiViewFaceTracker: one 3D face (head pose and expression weights)
// fitted in every calibrated camera at once: a multi-view 2D+3D AAM.
//
//   Xiao, Baker, Matthews & Kanade, "Real-time combined 2D+3D active
//   appearance models", CVPR 2004: a 2D AAM per view, tied by a soft
//   constraint K·‖s₂D − P(s₃D)‖² to the projection of a 3D shape.
//   Koterba et al., "Multi-view AAM fitting and camera calibration", ICCV
//   2005: one 3D shape and head pose shared by N calibrated views.
//
// The 3D shape is the avatar's own model at its 68 landmarks
// (LandmarkBlendshapeModel: the ICT FaceKit landmark vertices and their 53
// ARKit expression shapes), so the expression coefficients of the fit are
// the avatar's weights and no second fit is needed. Per frame:
//   1. Predict the head pose from the last two fits (constant velocity,
//      scaled by the frames since the last fit): a dropped frame costs
//      nothing, and a turned head starts where it was going.
//   2. In every view, start the 2D AAM at the projection of the 3D face
//      (through the camera's calibration, distortion included; the AAM's
//      vertices without a 3D partner are completed by the shape model) and
//      fit it under the constraint towards that projection.
//   3. Fit the pose and weights to the AAM shapes of all accepted views at
//      once (ExpressionFitter::fit_views: Levenberg–Marquardt on the
//      reprojection error, bounded weights), then repeat 2–3 with the new
//      projection (`passes`).
// A view is not used when its fit fails by appearance residual or shape
// (IcAamFitter's tests), or when its shape disagrees with the 3D face's
// projection by more than max_disagreement_rel_iod: one camera losing the
// face (occlusion, out of frame) never pulls the others off. With no view
// accepted the face coasts on the prediction for up to coast_frames frames,
// re-acquired from the 3D model in every view; only then is it lost, and the
// cascade searches each view again.
//
// Markup: the AAM's vertices are tied to the model's 68 landmarks by
// AamModelLinks: an IMM-58 AAM through imm_to_ibug68() (its jaw and the
// landmarks in `ignore_model_landmarks` left free), a 68-point (iBUG) AAM
// one to one.
//
// Inputs: one image per camera per frame (empty: no frame from that camera).
// Output: MultiViewFrame. Thread safety: none (one tracker per stream, one
// thread at a time; views are fitted in parallel inside track()).
// YAML: `pipeline.tracking.multiview` (MultiViewTrackerConfig).
#pragma once

#include <cstdint>
#include <future>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <opencv2/core/mat.hpp>

#include "facestream/aam/aam_model.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "facestream/avatar/expression_fitter.h"
#include "facestream/core/config.h"
#include "facestream/detect/face_detector.h"
#include "facestream/geometry/camera.h"
#include "facestream/track/aam_model_links.h"

namespace facestream {

/// The camera in MonoCamera's (OpenCV) form.
MonoCamera mono_camera(const PinholeCamera& camera);

struct MultiViewTrackerConfig {
  /// multiview.constraint_weight: K of the 2D+3D constraint, dimensionless,
  /// ≥ 0 (AamShapeConstraint): 0 fits each view freely from the
  /// projection; 1 meets the projection halfway every iteration.
  double constraint_weight = 1.0;
  /// multiview.passes: AAM + 3D fit rounds per frame, [1, 4]: the first
  /// fits the head pose alone (weights held) to the rigid landmarks, the
  /// others pose and weights jointly to all.
  int passes = 2;
  /// multiview.rigid_landmarks: iBUG-68 landmarks that move least with the
  /// expression (eye corners, nose, mouth corners); the rigid pass fits the
  /// pose to them, each weighed as rigid_expression_scale_m says.
  std::vector<int> rigid_landmarks{27, 33, 36, 39, 42, 45, 48, 54};
  /// multiview.rigid_expression_scale_m, metres, ≥ 0: in the rigid pass a
  /// rigid landmark counts 1 / (1 + (d / scale)²), d how far the weights the
  /// frame starts from (the prediction) move it off the neutral face. The
  /// mouth corners move with a smile or an open jaw, and the prediction
  /// knows only part of an expression under way: counted fully, the rest
  /// tilts the head, and the joint pass then reads the tilt as brows (an
  /// open jaw raised both brows by 0.15-0.3 on the 4-camera ring). 0 counts
  /// every rigid landmark fully.
  double rigid_expression_scale_m = 0.003;
  /// multiview.joint_pose: the joint passes also move the pose (true), or
  /// fit the weights at the rigid pass's pose (false: landmarks a 2D AAM
  /// places with a bias, brows and jaw, then cannot tilt the head).
  bool joint_pose = true;
  /// multiview.shape_prior_at_start: each view's AAM shape prior pulls
  /// towards the shape its fit starts from (the 3D face's projection, or the
  /// last pass's fit) rather than the mean shape (AamShapeConstraint::
  /// prior_at_start). Applies only with constraint_weight > 0: the
  /// constraint is what keeps the shape on a face.
  bool shape_prior_at_start = true;
  /// multiview.joint_shape_prior_scale, [0, 1]: the AAM shape prior's pull
  /// in the passes after the rigid one, as a fraction of the trained prior
  /// (AamShapeConstraint::prior_scale); the rigid pass keeps it whole. Those
  /// AAMs resume from the last pass's fits, where the prior only holds each
  /// view's shape where it was, short of the expression the image shows;
  /// the 2D+3D constraint already keeps it on a face. 1 leaves every pass
  /// as trained. Applies only with shape_prior_at_start: a prior at the mean
  /// shape is what keeps a generic model from drifting.
  double joint_shape_prior_scale = 1.0;
  /// multiview.weak_landmarks: iBUG-68 landmarks whose AAM placement the 3D
  /// fit of the weights trusts less (by weak_landmark_weight), e.g. the
  /// inner lip contour (60-67): a weakly textured edge that a turned or
  /// lit face shows unevenly, and on which the AAM's fits disagree most
  /// with the face (with the true 2D landmarks for every other landmark,
  /// rig-2cam's AAM inner lips alone left mouthPucker an error of 0.75 of
  /// its true mean and a neutral frame at 0.25). The rigid pass does not use
  /// them; the AAM constraint still ties them to the 3D face. Empty: every
  /// landmark counts fully.
  std::vector<int> weak_landmarks;
  /// multiview.weak_landmark_weight, [0, 1]: their weight wherever the
  /// weights are fitted (the passes after the rigid one, the acquisition's
  /// kept fit), relative to a landmark's 1 (0 leaves them out).
  double weak_landmark_weight = 1.0;
  /// multiview.neutral_calibration_frames: the first this many tracked
  /// frames are taken to show the face neutral, and the model's neutral
  /// landmarks then move to where the AAMs placed them (per landmark, one 3D
  /// offset in the model frame, least squares over those frames and views).
  /// A 2D AAM fits a face it was not trained on with small systematic
  /// offsets (rig-2cam, every AAM started at the true face: brows 1.5 px
  /// low, mouth corners 1.7 px high, nose 1.2 px high), which the 3D fit
  /// reads as browDown and a pitch; calibrated, the model expects them (as
  /// a live-capture app's "calibrate on a neutral face"). Until it is done
  /// the face is fitted as the neutral face it is taken to be: every weight
  /// held at 0 and the pose alone fitted to rigid_landmarks in every pass, so
  /// the offsets do not depend on what weights a first fit happened to read
  /// into the AAMs' biases (which differed with frames dropped after the
  /// first acquisition). The offsets keep no rigid motion (their best-fit
  /// rotation and translation are taken out): one would be the calibration
  /// frames' pose error, carried into every later pose. The calibration is
  /// kept when the face is lost (the same person); 0: none.
  int neutral_calibration_frames = 8;
  /// multiview.neutral_calibration_max_offset_m: longest offset of one
  /// landmark, metres (> 0); a longer solution is shortened to it (before
  /// the offsets' rigid motion is taken out).
  double neutral_calibration_max_offset_m = 0.005;
  /// multiview.neutral_calibration_ridge: Tikhonov weight on each offset,
  /// relative to the mean curvature of its data term, unitless (> 0): the
  /// depth of a landmark that every view sees head-on is barely observed,
  /// and stays near the model's.
  double neutral_calibration_ridge = 0.3;
  /// multiview.person_appearance_blend: when the neutral calibration is
  /// applied, the AAM's mean appearance moves this far towards the face's
  /// own, as the calibration frames' AAM fits show it
  /// (adapt_mean_appearance), and the calibration's views are refitted with
  /// it before the offsets are solved, [0, 1] (0: the generic model
  /// throughout). A generic AAM fits a face it was not trained on worse
  /// than one built on that face (Gross, Matthews & Baker 2005): a face
  /// coloured from IMM 33, outside the training split, lost its faint
  /// brows against the generic template's dark ones. Like the offsets, the
  /// appearance is learnt once and kept when the face is lost.
  double person_appearance_blend = 0.5;
  /// multiview.person_appearance_min_facing_cos: only views that see the
  /// calibration frame's face within this of straight on (cosine between
  /// the face's forward axis and the direction to the camera) give the
  /// person's appearance, [-1, 1]: a view 40° off warps the far cheek and
  /// the nose's side into the template, which then pulls the pose.
  double person_appearance_min_facing_cos = 0.97;
  /// multiview.free_shapes: expression shapes the fit may use (names of the
  /// face model's shapes); empty = all. Shapes that mimic a small head
  /// motion trade off against the pose in a 2D fit.
  std::vector<std::string> free_shapes;
  /// multiview.max_disagreement_rel_iod: a view whose AAM shape is further
  /// from the 3D face's projection than this (RMS over the tied vertices,
  /// relative to the projected outer-eye-corner distance) is not used, > 0.
  double max_disagreement_rel_iod = 0.08;
  /// multiview.max_step_deg, max_step_m: a fit whose head pose is further
  /// than this from the prediction, per frame since the last fit (degrees;
  /// metres), is a failed fit: a head does not turn 10° or move 3 cm in a
  /// thirtieth of a second, but a 2D fit slipping off the face does. > 0.
  double max_step_deg = 6.0;
  double max_step_m = 0.02;
  /// multiview.min_facing_cos: a fit whose face turns further from every
  /// camera than this (cosine between the face's forward axis and the
  /// direction to the camera) is a failed fit: a 2D fit of the back of a
  /// head is a fit gone wrong, [-1, 1].
  double min_facing_cos = 0.17;
  /// multiview.view_min_facing_cos: a camera that sees the face turned
  /// further from it than this (cosine between the face's forward axis and
  /// the direction to the camera, at the frame's starting pose) is not
  /// fitted, [-1, 1] (-1: every view). The 2D AAM is trained on faces turned
  /// up to ~45°; fitted far beyond that it still follows the 3D face it is
  /// tied to, so it passes the disagreement test and drags the pose: the
  /// 4-camera ring's outer camera, seeing the face at 65-80°, turned the fit
  /// 20° short of the head and slid it 3.5 cm sideways.
  double view_min_facing_cos = 0.5;
  /// multiview.view_full_facing_cos: between view_min_facing_cos and this
  /// cosine a fitted view's landmarks count in the 3D fit with a weight
  /// rising linearly from 0 to 1, so a view fades out as the face turns
  /// away instead of switching off in one frame, [-1, 1] (≤
  /// view_min_facing_cos: full weight everywhere it is fitted).
  double view_full_facing_cos = 0.77;
  /// multiview.coast_frames: frames the prediction carries the face with no
  /// view accepted before it counts as lost, ≥ 0.
  int coast_frames = 8;
  /// multiview.verify_every_frames: every this many frames a tracked face is
  /// checked against the cascade in the camera it faces most, ≥ 0 (0: never).
  /// The AAMs follow the 3D face they are tied to, so a face that slid off
  /// the head (after frame gaps on a loaded machine) passes every residual
  /// and disagreement test; a detection elsewhere is what shows it.
  int verify_every_frames = 15;
  /// multiview.verify_max_offset_rel: the face is lost when the cascade finds
  /// faces in that camera's frame but none centred within this of the
  /// projected face's centre, relative to the detection's width, > 0.
  /// Finding no face decides nothing (the frontal cascade misses turned faces).
  double verify_max_offset_rel = 0.35;
  /// multiview.verify_min_facing_cos: ... or when the frontal cascade finds the
  /// face there while the fitted face turns further from that camera than
  /// this (cosine), [-1, 1]: a frontal detection says the face looks at the
  /// camera, and a turn about the face's own centre moves no box. Not
  /// applied with a profile cascade (detect.profile_cascade_path).
  double verify_min_facing_cos = 0.77;
  /// multiview.velocity_damping: fraction of the last frame-to-frame motion
  /// the prediction extrapolates, [0, 1] (0: the last pose).
  double velocity_damping = 0.8;
  /// multiview.weight_velocity_damping: the same for the expression weights
  /// the frame starts from (and the rigid pass holds), [0, 1] (0: the last
  /// weights). The rigid landmarks (eye and mouth corners) move with a blink
  /// or a smile, so weights a frame late tilt the rigid pass.
  double weight_velocity_damping = 0.5;
  /// multiview.reacquire_start_level: AAM level a view starts at when the
  /// face was not accepted in the previous frame (coarser converges from
  /// further), ≥ 0 (clamped to the model's coarsest).
  int reacquire_start_level = 1;
  /// Reads `pipeline.tracking.multiview` (every key optional; unknown keys
  /// and out-of-range values are Error(kConfig) naming file, line and key).
  static MultiViewTrackerConfig from_config(const ConfigNode& multiview);
};

/// One camera's part of a frame.
struct MultiViewView {
  enum class Outcome {
    kNoFrame,       ///< no image from this camera
    kOutside,       ///< the 3D face does not project into the image
    kTurnedAway,    ///< the face turns further from this camera than view_min_facing_cos
    kFitFailed,     ///< the AAM failed (residual or shape)
    kDisagrees,     ///< the AAM shape is too far from the 3D face's projection
    kUsed,          ///< the view is in the 3D fit
  };
  Outcome outcome = Outcome::kNoFrame;
  AamFitResult fit;                      ///< the view's last AAM fit (image pixels)
  std::vector<glm::dvec2> model_px;      ///< the fitted 3D face's 68 landmarks in this image (empty: not projected)
  double disagreement_px = 0.0;          ///< RMS AAM − projection over the tied vertices
  double facing_weight = 1.0;            ///< the view's weight in the 3D fit (view_full_facing_cos), [0, 1]
  bool detector_ran = false;             ///< the cascade ran in this view (acquisition or the periodic check)
  std::int64_t cpu_ns = 0;               ///< thread CPU time of this view's AAM work
};

struct MultiViewFrame {
  enum class State {
    kTracking,   ///< fitted from the prediction
    kAcquired,   ///< fitted from fresh detections
    kCoasting,   ///< no view accepted: the pose is the prediction
    kLost,       ///< no face
  };
  State state = State::kLost;
  std::vector<MultiViewView> views;      ///< one per camera
  std::size_t views_used = 0;
  glm::dmat3 head_R{1.0};                ///< model → world (kTracking, kAcquired, kCoasting)
  glm::dvec3 head_t{0.0};
  std::vector<float> weights;            ///< K expression weights to show: the fitter's output_weights (the last ones while coasting)
  /// K weights as the 3D fit's priors leave them, shrunk: what the next
  /// frame starts from (ExpressionFitter::Config::output_prior_scale says
  /// why the two differ); equal to `weights` when that is off.
  std::vector<float> prior_weights;
  double rms_px = 0.0;                   ///< reprojection RMS of the 3D fit over the used views
  std::int64_t fit_3d_cpu_ns = 0;        ///< thread CPU time of the 3D fits
  bool fitted() const { return state == State::kTracking || state == State::kAcquired; }
};

class MultiViewFaceTracker {
 public:
  /// `cameras`: the calibration, one per view in track() order (≥ 1).
  /// `face`: the 3D model at its 68 landmarks. The AAM is shared; each view
  /// gets its own detector. Throws Error(kModel) if the AAM's markup has no
  /// links (aam_model_links), std::invalid_argument for no cameras or a
  /// face without 68 landmarks.
  MultiViewFaceTracker(std::shared_ptr<const AamModel> aam, const IcAamFitter::Config& fit,
                       const FaceDetector::Config& detect, LandmarkBlendshapeModel face,
                       const ExpressionFitter::Config& expression, std::vector<PinholeCamera> cameras,
                       std::span<const int> ignore_model_landmarks, MultiViewTrackerConfig config,
                       std::string_view aam_name = "the AAM");
  ~MultiViewFaceTracker();

  /// Tracks one synchronised set: `frames[v]` from camera v (empty: none),
  /// `frame_index` its frame number (a gap of several frames scales the
  /// prediction; a step backwards resets the tracker).
  MultiViewFrame track(std::span<const cv::Mat> frames, std::uint64_t frame_index);

  /// Forgets the face: the next frame searches every view with the cascade.
  void reset();

  /// One-time warm-up before the cameras' clock starts: runs every view's
  /// cascade (and the check's) once on a blank frame of its camera's size,
  /// so that their first-call set-up (OpenCV's buffers and thread pool,
  /// measured 7-10 ms of CPU) is not paid by the first tracked frame, whose
  /// acquisition is already the longest of the run. Changes no tracking state.
  void warm_up();

  std::size_t camera_count() const noexcept { return cameras_.size(); }
  const AamModelLinks& links() const noexcept { return links_; }
  /// The face model at its 68 landmarks, the 3D fit's own: the one passed
  /// in, its neutral moved by the neutral calibration once that is applied.
  const LandmarkBlendshapeModel& face() const noexcept { return expression_.model(); }

 private:
  struct Pose {
    glm::dmat3 R{1.0};
    glm::dvec3 t{0.0};
  };
  /// The 68 landmarks of the face at `pose`, `weights` in camera `v`
  /// (NaN where behind the camera).
  std::vector<glm::dvec2> project_face(std::size_t v, const Pose& pose, std::span<const float> weights) const;
  /// A full AAM shape whose tied vertices are `model_px`'s landmarks; false
  /// if too few tied landmarks project into the image.
  bool shape_from_projection(std::size_t v, std::span<const glm::dvec2> model_px, Landmarks& shape) const;
  double disagreement(const Landmarks& aam, std::span<const glm::dvec2> model_px) const;
  double face_scale_px(std::span<const glm::dvec2> model_px) const;
  /// Fits pose and weights to the used views (`rigid`, or calibrating():
  /// the pose alone, to the rigid landmarks, the weights held at the
  /// previous fit's, at 0 while calibrating); false if the fit throws.
  bool fit_3d(MultiViewFrame& out, const Pose* start, bool rigid);
  /// True until the neutral calibration is applied (config.neutral_calibration_frames > 0).
  bool calibrating() const { return config_.neutral_calibration_frames > 0 && !calibration_.applied; }
  /// Adds a tracked frame's used views (and, for person_appearance_blend,
  /// their images from `frames`) to the neutral calibration; at
  /// config.neutral_calibration_frames frames, learns the person's
  /// appearance from them and refits them with it, then moves the model's
  /// neutral landmarks by the solved offsets.
  void calibrate_neutral(std::span<const cv::Mat> frames, const MultiViewFrame& out);
  /// Camera v's AAM fit of `image` under the 2D+3D constraint to
  /// `model_px` (the 3D face's landmarks there), from `start` (nullptr: the
  /// projection itself) at levels start_level … 0, the AAM's shape prior
  /// scaled by `prior_scale`; nullopt if too few tied landmarks project into
  /// the image.
  std::optional<AamFitResult> fit_to_projection(const cv::Mat& image, std::size_t v, std::span<const glm::dvec2> model_px,
                                                const Landmarks* start, int start_level, float prior_scale = 1.0f) const;
  void fit_views_from_projection(std::span<const cv::Mat> frames, MultiViewFrame& out, const Pose& pose,
                                 std::span<const float> weights, int start_level, bool from_previous_fit,
                                 float prior_scale);
  /// The staged fit of one frame from `pose` and `weights` (updated in
  /// place): per pass, every view's AAM under the constraint to the face's
  /// projection, then the 3D fit (the first pass rigid when there are
  /// several). The first pass starts each AAM at `first_level` from the
  /// projection, later ones at the finest level from the last pass's fit.
  /// False if the first pass leaves no view (a later one that does keeps
  /// the earlier fit).
  bool fit_passes(std::span<const cv::Mat> frames, MultiViewFrame& out, Pose& pose, std::vector<float>& weights,
                  int first_level);
  bool acquire(std::span<const cv::Mat> frames, MultiViewFrame& out);
  /// The fraction of the last frame-to-frame motion (over last_step_
  /// frames) to add for a prediction `frames_ahead` frames after the last
  /// fit: damping · frames_ahead / last_step_ (last_step_ > 0).
  double extrapolation(double damping, std::uint64_t frames_ahead) const;
  std::optional<Pose> predict(std::uint64_t frames_ahead) const;
  /// The expression weights `frames_ahead` frames after the last fit, by a
  /// damped constant velocity (weight_velocity_damping), clamped to [0, 1]:
  /// a blink or smile under way is then already in the frame's start (the
  /// AAMs' starting projection and the weights the rigid pass holds), so it
  /// tilts the rigid pass less. The last weights without two fits in a row.
  std::vector<float> predict_weights(std::uint64_t frames_ahead) const;
  bool faces_a_used_camera(const Pose& pose) const;
  /// Cosine between the face's forward axis at `pose` and the direction from
  /// the face to camera v: 1 looking straight at it, 0 in profile.
  double facing_cos(std::size_t v, const Pose& pose) const;
  /// Starts the periodic check (verify_every_frames) of `out`'s fitted face
  /// in the camera it turns to most: the cascade runs on a copy of that
  /// frame beside track() (it costs ~15 ms, several tracked frames' worth),
  /// and check_ turns false if a detection contradicts the face.
  void start_check(std::span<const cv::Mat> frames, MultiViewFrame& out);

  std::shared_ptr<const AamModel> aam_;
  IcAamFitter fitter_;
  std::vector<std::unique_ptr<FaceDetector>> detectors_;
  bool frontal_cascade_only_ = true;  ///< no profile cascade: a detection is a face turned to the camera
  std::unique_ptr<FaceDetector> check_detector_;  ///< the periodic check's own: it runs beside track()
  std::future<bool> check_;  ///< the check in flight (declared after its detector: destroyed first, waiting for it)
  /// The 3D fit, and with it the one copy of the face model (its neutral
  /// calibrated in place, calibrate_neutral).
  ExpressionFitter expression_;
  /// The neutral calibration: the used views of its frames, kept until the
  /// last one, when the offsets are solved from them.
  struct NeutralCalibration {
    struct View {
      std::size_t camera = 0;
      glm::dmat3 R{1.0};            ///< the frame's fitted pose (model → world)
      glm::dvec3 t{0.0};
      double facing_weight = 1.0;   ///< the view's weight in that frame's 3D fit
      Landmarks landmarks;          ///< its AAM fit (image pixels)
      bool straight_on = false;     ///< within person_appearance_min_facing_cos of the face's forward axis
      cv::Mat gray;                 ///< its image, 8-bit grey (kept only for person_appearance_blend > 0)
    };
    std::vector<View> views;
    int frames = 0;
    bool applied = false;
  };
  NeutralCalibration calibration_;
  std::vector<PinholeCamera> cameras_;
  std::vector<MonoCamera> mono_;
  AamModelLinks links_;
  MultiViewTrackerConfig config_;
  std::vector<std::uint8_t> rigid_;        ///< per model landmark: in config.rigid_landmarks
  std::vector<float> joint_weight_;        ///< per model landmark: its weight in the weights' 3D fit (weak_landmarks)
  std::vector<std::uint8_t> free_shapes_;  ///< per shape: in config.free_shapes (empty: all)

  // Track state.
  std::optional<Pose> last_;         ///< the last fitted pose
  std::optional<Pose> before_last_;  ///< the one before (for the velocity)
  std::uint64_t last_index_ = 0;     ///< frame of last_
  std::uint64_t last_step_ = 1;      ///< frames between before_last_ and last_
  std::uint64_t verified_index_ = 0; ///< frame of the last detection check (or acquisition)
  std::optional<std::uint64_t> previous_index_;
  std::vector<float> weights_;       ///< the last fitted weights, with their priors (MultiViewFrame::prior_weights)
  std::vector<float> shown_weights_;  ///< the last shown ones (MultiViewFrame::weights), for coasting
  std::vector<float> weights_before_;  ///< the fit's before them (with before_last_)
  int coasted_ = 0;                  ///< frames since the last accepted fit
};

}  // namespace facestream
