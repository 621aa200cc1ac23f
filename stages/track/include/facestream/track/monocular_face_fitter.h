// MonocularFaceFitter: the 2D+3D AAM of Xiao, Baker, Matthews & Kanade
// ("Real-time combined 2D+3D active appearance models", CVPR 2004) on one
// photo from an unknown camera: the single-image case of
// MultiViewFaceTracker, for `aam eval`'s IMM photos (the `rotated` set's
// faces turned by about 30°).
//
// The camera is a guess: a pinhole with focal focal_rel_diagonal × the
// image diagonal, the principal point at the image centre, no distortion
// (at a face's depth range a wrong focal length mostly rescales the depth).
// The 3D shape is the avatar's model at its 68 landmarks
// (LandmarkBlendshapeModel: ICT FaceKit's landmark vertices and expression
// shapes), tied to the AAM's vertices by AamModelLinks. Per image:
//   1. The 2D AAM from the detection box (IcAamFitter::fit_from_box), then
//      the head pose (SQPnP, then Levenberg–Marquardt on the rigid
//      landmarks) and pose + weights on all tied landmarks
//      (ExpressionFitter::fit_views with one camera).
//   2. Starts ("hypotheses"): the first fit's shape, and the neutral 3D
//      face projected at the first fit's position and depth (and, with
//      restart_from_box, at the box's initial shape's) with the head turned
//      to each of restart_yaws_deg (about the camera's vertical axis), each
//      AAM fitted from there. From each, `passes` rounds of: the AAM under
//      the constraint
//      K·‖s₂D − P(s₃D)‖² towards the current projection (AamShapeConstraint;
//      the projection's untied vertices completed by the AAM's shape model),
//      then pose + weights refitted to the new shape.
//   3. The start whose final AAM has the lowest appearance residual wins; its
//      AAM shape is the result (the 3D fit and the projection come with it).
// A turned face that the frontal box initialises badly is re-initialised
// from a 3D face already turned. On IMM's rotated photos (README, "One
// turned photo") the restarts are what lowers the error; the constraint
// alone moves it by less than 0.001 NME.
//
// Inputs: an 8-bit grey or BGR image and a Viola–Jones box of the face.
// Output: MonocularFit. Thread safety: fit() is const and keeps no state
// (its ExpressionFitter is per call), so one fitter may serve any number of
// threads.
// YAML: `aam.monocular` (MonocularFitConfig) in configs/aam.yaml.
#pragma once

#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <opencv2/core/mat.hpp>

#include "facestream/aam/aam_eval.h"
#include "facestream/aam/aam_model.h"
#include "facestream/aam/aam_training.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "facestream/avatar/expression_fitter.h"
#include "facestream/core/config.h"
#include "facestream/track/multiview_face_tracker.h"

namespace facestream {

struct MonocularFitConfig {
  /// aam.monocular.focal_rel_diagonal: the guessed camera's focal length in
  /// units of the image diagonal, > 0 (1 ≈ a 53° diagonal field of view).
  double focal_rel_diagonal = 1.0;
  /// aam.monocular.constraint_weight: K of the 2D+3D constraint,
  /// dimensionless, ≥ 0 (0: each round fits the AAM freely from the
  /// projection; 1 meets the projection halfway every iteration).
  double constraint_weight = 1.0;
  /// aam.monocular.passes: constrained AAM + 3D rounds per start, [0, 4]
  /// (0: only the first 2D fit and its 3D fit, no constrained refit).
  int passes = 2;
  /// aam.monocular.restart_yaws_deg: head yaws (degrees, + turns the face
  /// to the image's right) of the extra starts from the 3D face, each |y| ≤
  /// 80; empty: only the first fit's start.
  std::vector<double> restart_yaws_deg{-30.0, 0.0, 30.0};
  /// aam.monocular.restart_start_level: the AAM level the restarts begin at
  /// (coarser converges from further), ≥ 0 (clamped to the model's coarsest).
  int restart_start_level = 1;
  /// aam.monocular.restart_from_box: the restarts are also made at the
  /// position and size of the box's initial shape, not only at the first
  /// fit's (twice the starts).
  bool restart_from_box = false;
  /// aam.monocular.rigid_landmarks: iBUG-68 landmarks that do not move with
  /// the expression; the first 3D fit finds the pose from them alone.
  std::vector<int> rigid_landmarks{27, 33, 36, 39, 42, 45, 48, 54};
  /// aam.monocular.free_shapes: expression shapes the 3D fit may use (the
  /// face model's names); empty = all.
  std::vector<std::string> free_shapes;
  /// aam.monocular.ignore_ibug: iBUG-68 landmarks neither constrained nor
  /// observed. An IMM-58 model's jaw never is (its contour is spaced unlike
  /// iBUG 2-14: aam_model_links), so none need be listed for it.
  std::vector<int> ignore_ibug;

  /// Reads `aam.monocular` (every key optional; unknown keys and values out
  /// of range are Error(kConfig) naming file, line and key).
  static MonocularFitConfig from_config(const ConfigNode& monocular);
};

/// One photo's 2D+3D fit.
struct MonocularFit {
  AamFitResult aam;                  ///< the winning start's final AAM fit (image pixels)
  Landmarks initial;                 ///< the AAM's shape placed in the detection box
  AamFitResult first;                ///< the plain 2D fit from the box (hypothesis 0's start)
  bool fitted_3d = false;            ///< a 3D fit succeeded (else `aam` is `first`)
  glm::dmat3 head_R{1.0};            ///< model → camera, of the winner's last 3D fit
  glm::dvec3 head_t{0.0};            ///< metres, in the guessed camera
  std::vector<float> weights;        ///< K expression weights of that fit
  std::vector<glm::dvec2> model_px;  ///< the fitted 3D face's 68 landmarks in the image
  double yaw_deg = 0.0;              ///< the fitted head's yaw (+: faces the image's right)
  int hypothesis = 0;                ///< the winning start: 0 the first fit, 1 + i restart_yaws_deg[i]
  std::vector<AamFitResult> starts;  ///< every start's final AAM fit, in that order (empty landmarks: it failed)
  int iterations = 0;                ///< AAM iterations over every start and round
};

/// The pinhole camera MonocularFaceFitter assumes for a `width` × `height`
/// image: focal `focal_rel_diagonal` × the diagonal, centred, no distortion.
MonoCamera guessed_camera(int width, int height, double focal_rel_diagonal);

class MonocularFaceFitter {
 public:
  /// `face`: the 3D model at its 68 landmarks. Throws Error(kModel) naming
  /// `aam_name` if the AAM's markup has no links (aam_model_links),
  /// Error(kConfig) for a free shape the face does not have,
  /// std::invalid_argument for a face without 68 landmarks.
  MonocularFaceFitter(std::shared_ptr<const AamModel> aam, const IcAamFitter::Config& fit, LandmarkBlendshapeModel face,
                      const ExpressionFitter::Config& expression, MonocularFitConfig config,
                      std::string_view aam_name = "the AAM");

  /// Fits one photo from its detection box (see the file comment). Never
  /// throws for image content: a failed 3D fit leaves the plain 2D fit.
  MonocularFit fit(const cv::Mat& image, const cv::Rect2f& box) const;

  /// The same from one given start shape (image pixels, the AAM's point
  /// count) and no restarts: the AAM from `initial`, its 3D fit, then the
  /// constrained rounds (e.g. from a tracked shape, or the ground truth to
  /// measure the fit's own fixed point).
  MonocularFit fit_from_shape(const cv::Mat& image, const Landmarks& initial) const;

  const AamModelLinks& links() const noexcept { return links_; }
  const IcAamFitter& fitter() const noexcept { return fitter_; }

 private:
  struct Pose {
    glm::dmat3 R{1.0};
    glm::dvec3 t{0.0};
  };
  /// One start of a fit: its AAM, the 3D face fitted to it.
  struct Start {
    AamFitResult aam;
    Pose pose;
    std::vector<float> weights;
    bool ok = false;     ///< the 3D fit succeeded
    int iterations = 0;  ///< AAM iterations spent on it
  };
  /// `passes` constrained AAM + 3D rounds from `s`.
  Start refine(const cv::Mat& image, const MonoCamera& camera, ExpressionFitter& expression, Start s) const;
  /// The 3D fit of `aam` (from `guess`, else SQPnP and the rigid pose), then refine().
  Start start_from(const cv::Mat& image, const MonoCamera& camera, ExpressionFitter& expression, const AamFitResult& aam,
                   const Pose* guess) const;
  /// `out` completed by the start with the lowest appearance residual.
  MonocularFit finish(MonocularFit out, const MonoCamera& camera, std::vector<Start> starts) const;
  std::vector<glm::dvec2> project_face(const MonoCamera& camera, const Pose& pose, std::span<const float> weights) const;
  /// Pose (+ weights unless `rigid`) fitted to an AAM shape; false if it throws.
  bool fit_3d(ExpressionFitter& expression, const MonoCamera& camera, const Landmarks& aam, const Pose* start,
              bool rigid, Pose& pose, std::vector<float>& weights) const;

  std::shared_ptr<const AamModel> aam_;
  IcAamFitter fitter_;
  LandmarkBlendshapeModel face_;
  ExpressionFitter::Config expression_config_;
  MonocularFitConfig config_;
  AamModelLinks links_;
  std::vector<std::uint8_t> rigid_;        ///< per model landmark
  std::vector<std::uint8_t> free_shapes_;  ///< per shape (empty: all)
};

/// The `aam eval` row of the monocular 2D+3D fit (the AamEvalMethod seam)
/// named `name`: per fold, an AAM trained as `training` on the fold's
/// training images, fitted by a MonocularFaceFitter with `face` and
/// `config`; each test image's result is the winning start's AAM shape.
AamEvalMethod monocular_eval_method(std::string name, const AamTrainingConfig& training, const IcAamFitter::Config& fit,
                                    const LandmarkBlendshapeModel& face, const ExpressionFitter::Config& expression,
                                    const MonocularFitConfig& config);

}  // namespace facestream
