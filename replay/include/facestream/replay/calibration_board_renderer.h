// Calibration-board scenes for the virtual rig (replay/RIG.md, "Calibration
// boards"): a planar chessboard or ChArUco board (capture/calibration_board.h)
// seen by the rig's cameras in a deterministic series of synchronised poses,
// rendered exactly through each camera's distorted pinhole model and recorded
// as a normal sequence whose sequence.yaml holds the true calibration.
//
// Rendering, per output pixel: S×S stratified sub-pixel samples (a box
// filter centred on the pixel, so edge and corner positions are unbiased);
// each sample's ray is the exact inverse of the camera's distortion (Newton
// on the OpenCV model at the pixel centre, first-order across the pixel),
// intersected with the board plane; the board's sharp reflectance (ink 0,
// paper 1) is looked up there and mapped to 8-bit levels. Then an optional
// Gaussian blur (optics), then the rig's sensor noise (read + shot noise, as
// VirtualRig). No GL: the board is analytic.
//
// YAML: a rig config with a `board:` section (configs/rig-calibration-board.yaml):
//   rig:   fps, seed, cameras, noise (as configs/rig-2cam.yaml; no face keys)
//   board: the CalibrationBoard keys, plus margin_m, views, distance_min_m,
//          distance_max_m, tilt_max_deg, roll_max_deg, coverage, levels,
//          supersampling, blur_sigma_px, edge_margin_px, max_view_angle_deg,
//          max_pose_attempts (BoardSceneConfig).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <opencv2/core/mat.hpp>

#include "facestream/capture/calibration_board.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/camera.h"
#include "facestream/replay/virtual_rig.h"

namespace facestream {

/// The `board:` section: the target and how it moves in front of the rig.
struct BoardSceneConfig {
  CalibrationBoard board;          ///< board.type, squares_x, ... (CalibrationBoard::from_config)
  double margin_m = 0.015;         ///< board.margin_m: white paper beyond the squares, metres, ≥ 0
  std::size_t views = 20;          ///< board.views: synchronised poses (frames), [1, 100000]
  /// board.distance_min_m / distance_max_m: board centre's distance from the
  /// camera centroid along the rig's mean optical axis, metres, uniform.
  double distance_min_m = 0.40;
  double distance_max_m = 0.70;
  double tilt_max_deg = 40;        ///< board.tilt_max_deg: out-of-plane rotation about each in-plane axis, uniform in ±, [0, 80]
  double roll_max_deg = 30;        ///< board.roll_max_deg: in-plane rotation, uniform in ±, [0, 60] (the chessboard labelling needs upright-ish views)
  /// board.coverage: the board centre's offset from the mean optical axis,
  /// uniform in ± this fraction of camera 0's half field of view, [0, 1].
  double coverage = 0.6;
  double ink_level = 30;           ///< board.ink_level: 8-bit value of the black squares, [0, 255]
  double paper_level = 215;        ///< board.paper_level: 8-bit value of the paper, > ink_level
  double background_level = 110;   ///< board.background_level: 8-bit value where no board is, [0, 255]
  int supersampling = 4;           ///< board.supersampling: samples per pixel along each axis, [1, 16]
  double blur_sigma_px = 0.5;      ///< board.blur_sigma_px: Gaussian optical blur, pixels, [0, 5]; 0 = none
  double edge_margin_px = 4;       ///< board.edge_margin_px: the paper's corners stay this far inside every image, pixels, ≥ 0
  /// board.max_view_angle_deg: every camera sees the printed side at most
  /// this obliquely (board normal vs the ray to the board centre), [1, 89]:
  /// beyond ~70° the squares foreshorten to a few pixels and detectors give up.
  double max_view_angle_deg = 70;
  int max_pose_attempts = 2000;    ///< board.max_pose_attempts: random poses tried per view before giving up, ≥ 1

  /// Reads the `board:` mapping; absent keys keep their defaults; errors name file, line, key.
  static BoardSceneConfig from_config(const ConfigNode& node);
};

/// A rig config with a `board:` section.
struct BoardRigConfig {
  RigConfig rig;                   ///< fps (one view per frame), seed, cameras, noise
  BoardSceneConfig scene;

  /// Loads `file`: `rig:` as RigConfig::from_config except that the face
  /// keys (duration_s, face, motion, expressions, blink_interval_s,
  /// lighting) are errors — a board scene has no face and its length is
  /// board.views — and `board:`; rejects unknown keys. Errors name file, line, key.
  static BoardRigConfig load(const std::filesystem::path& file);
  /// True if `file` (a YAML file) has a top-level `board:` section.
  static bool describes_board(const std::filesystem::path& file);
};

/// Board → world pose: x_w = R·x_b + t (metres).
struct BoardPose {
  glm::dmat3 R{1.0};
  glm::dvec3 t{0.0};
};

/// `scene.views` poses, each showing the whole board (the paper's corners
/// edge_margin_px inside the image) printed side first to every camera, at
/// varied distance, tilt, roll and position; deterministic in `seed`.
/// Returns the poses. Throws Error(kConfig) if no pose is found for a view
/// within max_pose_attempts (the board is too large for the rig's common
/// field of view at these distances).
std::vector<BoardPose> board_trajectory(const std::vector<PinholeCamera>& cameras, const BoardSceneConfig& scene,
                                        std::uint64_t seed);

/// Renders a board through calibrated cameras (see the file comment).
/// render() is const and may run on several threads at once.
class CalibrationBoardRenderer {
 public:
  /// Precomputes every camera's pixel rays (8 floats per pixel). `cameras`
  /// non-empty. Throws Error(kConfig) as BoardPattern.
  CalibrationBoardRenderer(std::vector<PinholeCamera> cameras, const BoardSceneConfig& scene, const RigConfig::Noise& noise);

  const std::vector<PinholeCamera>& cameras() const noexcept { return cameras_; }
  const BoardPattern& pattern() const noexcept { return pattern_; }

  /// Camera `camera`'s image of the board at `pose`: CV_8UC3 BGR (grey
  /// levels with independent noise per channel), the camera's size. Noise is
  /// a function of `noise_seed` (same seed, same image).
  cv::Mat render(std::size_t camera, const BoardPose& pose, std::uint64_t noise_seed) const;

  /// The board's inner corners (CalibrationBoard::corner_points order) at
  /// `pose` projected into camera `camera`, pixels, distortion applied.
  std::vector<glm::dvec2> project_corners(std::size_t camera, const BoardPose& pose) const;

 private:
  std::vector<PinholeCamera> cameras_;
  BoardSceneConfig scene_;
  RigConfig::Noise noise_;
  BoardPattern pattern_;
  // Per camera, per pixel: the undistorted normalised ray at the pixel centre
  // (x, y) and d(x, y)/d(u, v) (4 values), row-major.
  std::vector<std::vector<float>> rays_;
};

/// Renders `config.scene.views` synchronised views of the board through
/// rig_cameras(config.rig) into a new sequence in `out_dir` (a new or empty
/// directory), one view per frame at rig.fps. Its sequence.yaml holds the
/// true calibration; ground_truth.jsonl holds per view the board pose
/// (head_pose "board->world"), the corners in the world and their exact
/// projections (landmark_scheme "board-corners"; visible = inside the image).
/// Writes preview_frame0000.png (the first view, cameras side by side).
/// Returns the report (face_model = the board's description, points = corners).
RigReport run_board_rig(const BoardRigConfig& config, const std::filesystem::path& out_dir, const std::string& source_label,
                        const ProgressFn& progress);

}  // namespace facestream
