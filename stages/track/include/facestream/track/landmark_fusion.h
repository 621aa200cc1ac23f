// Landmark fusion: the IMM-58 landmarks tracked in several calibrated
// cameras become one set of 3D landmarks in the head (model) frame and the
// head pose.
//
//   Head pose (model → world): PnP (EPnP + Levenberg–Marquardt, with
//     distortion) of the rigid anchors in each tracked view; the best start
//     is refined by Levenberg–Marquardt on the reprojection error of the
//     anchors in every tracked view at once. The model's known shape makes
//     this far steadier than a rigid fit to triangulated points: with a 12 cm
//     baseline at 55 cm, 1 px of disagreement between the views moves a
//     triangulated point ~3.4 mm in depth, and AAM fits disagree by several.
//   Landmarks (model frame): each view's ray through the landmark, cut with
//     the plane z = z_ref of the model frame (z_ref: the model depth of the
//     landmark, or of the nearest anchored landmark on its contour), averaged
//     over the views. With ≥ 2 views each landmark is also triangulated
//     (linear DLT on undistorted normalised coordinates) and the triangulated
//     point replaces the ray–plane one when it reprojects within
//     max_reprojection_px and lies within max_triangulation_offset_m of it.
//   No tracked view, or no pose within max_pose_rms_m: kLost.
//
// Anchors tie the IMM markup to the model: each is a model point (e.g. an
// ICT landmark vertex) and the IMM indices whose mean corresponds to it
// (replay/RIG.md's IMM-58 ↔ ICT-68 table). Rigid anchors (eye corners, nose)
// do not move with expressions and alone determine the pose.
//
// Inputs: per camera ViewLandmarks. Output: FusedLandmarks. Stateless; const
// methods are safe to call from several threads.
// YAML: the `fusion:` section of the pipeline config (LandmarkFusionConfig).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"
#include "facestream/geometry/camera.h"

namespace facestream {

/// One camera's tracking result for a frame.
struct ViewLandmarks {
  bool tracked = false;  ///< false: no face in this camera (points ignored)
  Landmarks points;      ///< IMM-58, pixels of the recorded (distorted) image
  /// The multi-view 3D tracker's fitted face at its 68 iBUG landmarks,
  /// projected into this image (pixels; NaN where behind the camera); empty
  /// without that tracker.
  std::vector<glm::dvec2> model_px;
};

/// A model point and the IMM landmarks whose mean is that point.
struct PoseAnchor {
  std::vector<int> imm;  ///< IMM indices, each in [0, 58)
  glm::dvec3 model{0.0}; ///< model frame, metres
  bool rigid = true;     ///< used for the pose (does not move with expressions)
};

struct LandmarkFusionConfig {
  /// fusion.min_pose_anchors: rigid anchors needed for a pose, ≥ 4.
  int min_pose_anchors = 6;
  /// fusion.max_reprojection_px: a triangulated landmark whose RMS
  /// reprojection error over its views exceeds this (pixels) is not used, > 0.
  double max_reprojection_px = 12.0;
  /// fusion.max_pose_rms_m: a pose whose RMS anchor reprojection error,
  /// converted to metres at the head's depth, exceeds this is rejected (the
  /// frame is kLost), > 0.
  double max_pose_rms_m = 0.015;
  /// fusion.max_triangulation_offset_m: a triangulated landmark further than
  /// this from the ray–plane estimate is not used (metres), > 0.
  double max_triangulation_offset_m = 0.01;
  /// Reads `fusion` (every key optional; unknown keys are errors).
  static LandmarkFusionConfig from_config(const ConfigNode& fusion);
};

struct FusedLandmarks {
  enum class Source { kLost, kMono, kTriangulated };
  Source source = Source::kLost;
  int views = 0;                         ///< cameras that tracked the face
  glm::dmat3 head_R{1.0};                ///< model → world: x_w = head_R · x_m + head_t
  glm::dvec3 head_t{0.0};
  std::vector<glm::dvec3> model_points;  ///< 58 landmarks, model frame (empty when kLost)
  std::vector<glm::dvec3> world_points;  ///< the same in the world
  std::size_t triangulated = 0;          ///< landmarks from triangulation (the rest: ray–plane)
  double reprojection_rms_px = 0.0;      ///< over the triangulated landmarks
  double pose_rms_m = 0.0;               ///< RMS anchor reprojection error of the pose, in metres at the head's depth
};

/// A rigid motion y = R·x + t.
struct RigidTransform {
  glm::dmat3 R{1.0};
  glm::dvec3 t{0.0};
};

/// Least-squares rigid motion (no scale) taking `from` onto `to` (Kabsch /
/// Umeyama, reflection-corrected). Needs ≥ 3 non-collinear pairs of equal
/// count; throws std::invalid_argument otherwise.
RigidTransform fit_rigid_transform(std::span<const glm::dvec3> from, std::span<const glm::dvec3> to);

/// Linear (DLT) triangulation of one point seen at undistorted normalised
/// coordinates `xn[v]` (x/z, y/z in camera v) by cameras `cameras[v]` (only
/// R and t are used). Needs ≥ 2 views; returns nullopt if the views are
/// degenerate (parallel rays) or the point lands behind a camera.
std::optional<glm::dvec3> triangulate_dlt(std::span<const glm::dvec2> xn, std::span<const PinholeCamera* const> cameras);

/// Undistorted normalised coordinates of pixel `px` of `camera` (inverse of
/// its intrinsics and distortion, as cv::undistortPoints).
glm::dvec2 undistort_normalized(const PinholeCamera& camera, glm::dvec2 px);

class LandmarkFusion {
 public:
  /// `cameras`: the calibration, one per view in fuse() order. `anchors`:
  /// at least config.min_pose_anchors rigid ones. Throws
  /// std::invalid_argument naming the problem (no cameras, an IMM index out
  /// of range, too few rigid anchors).
  LandmarkFusion(std::vector<PinholeCamera> cameras, std::vector<PoseAnchor> anchors, LandmarkFusionConfig config);

  /// Fuses one synchronised set. `views.size()` must equal the camera count
  /// (std::invalid_argument otherwise); a tracked view must hold 58 points.
  /// With `known_pose` (e.g. the multi-view 3D tracker's), the pose is taken
  /// as given (never rejected) and only the landmarks are estimated.
  FusedLandmarks fuse(std::span<const ViewLandmarks> views, const RigidTransform* known_pose = nullptr) const;

  const std::vector<PinholeCamera>& cameras() const noexcept { return cameras_; }
  /// Model-frame depth used for the ray–plane estimate of each IMM landmark.
  const std::vector<double>& reference_depth() const noexcept { return z_ref_; }

 private:
  std::optional<RigidTransform> estimate_pose(std::span<const ViewLandmarks> views, std::span<const std::size_t> tracked,
                                              FusedLandmarks& out) const;
  std::optional<RigidTransform> pose_from_view(std::size_t view, const Landmarks& points, double* rms_m) const;
  RigidTransform refine_pose(const RigidTransform& start, std::span<const ViewLandmarks> views,
                             std::span<const std::size_t> tracked, double* rms_px) const;
  glm::dvec3 ray_plane(std::size_t view, const RigidTransform& model_to_world, glm::dvec2 px, int landmark) const;

  std::vector<PinholeCamera> cameras_;
  std::vector<PoseAnchor> anchors_;
  LandmarkFusionConfig config_;
  std::vector<double> z_ref_;
};

}  // namespace facestream
