// Rig calibration: intrinsics and extrinsics of a multi-camera rig from
// synchronised views of a planar board (calibration_board.h).
//
// What it does, per camera: detects the board in every view
// (BoardDetector: cv::findChessboardCornersSB, or ArUco markers +
// cv::aruco::interpolateCornersCharuco, where partial views count), solves
// the intrinsics with cv::calibrateCamera (Zhang, "A flexible new technique
// for camera calibration", PAMI 2000; distortion k1 k2 p1 p2 k3 as
// PinholeCamera), drops corners whose reprojection error exceeds
// max_corner_error_rel × RMS and views whose own RMS exceeds max_view_rms_px,
// and solves again; then, with the intrinsics fixed, the pose of every camera
// by cv::stereoCalibrate against the calibrated camera it shares the most
// views with (camera 0 first: a spanning tree, so a wide ring whose ends never
// see the board together is chained through its middle). The world frame of
// the result is camera 0's (R = I, t = 0).
//
// Inputs: synchronised views (one image per camera, any may be missing),
// fed one at a time by add_view. Output: RigCalibration (cameras in
// PinholeCamera's OpenCV conventions, reprojection errors, view counts).
// Nothing is printed; the CLI (`facestream calibrate`) logs the report.
//
// YAML: the `calibrate:` section of configs/calibrate.yaml:
//   min_views: 10            views a camera (and a camera pair) needs
//   max_views: 40            at most this many go into one solve, evenly spread
//   max_view_rms_px: 1.0     views above are dropped and the camera solved again; 0 = keep all
//   max_corner_error_rel: 3  corners above 3 × RMS are dropped likewise; 0 = keep all
//   flags: [fix_k3]          cv::calibrateCamera flags, by name
//   detection: {chessboard_flags: [normalize_image], charuco_min_markers: 2,
//               min_corners_per_view: 8, refine_window_rel: 0.4}
#pragma once

#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/capture/calibration_board.h"
#include "facestream/core/config.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/camera.h"

namespace facestream {

/// The board found in one image.
struct BoardDetection {
  std::vector<cv::Point2f> image_points;  ///< pixels, OpenCV convention ((0, 0) = centre of the top-left pixel)
  std::vector<int> corner_ids;            ///< the matching ids into CalibrationBoard::corner_points(), increasing
  bool found() const noexcept { return !image_points.empty(); }
};

/// Finds a CalibrationBoard's inner corners in an image. detect() is const
/// and may run on several threads at once.
class BoardDetector {
 public:
  struct Config {
    /// detection.chessboard_flags: cv::findChessboardCornersSB flags by name:
    /// normalize_image, exhaustive, accuracy (upsamples: slower, less aliasing bias).
    std::vector<std::string> chessboard_flags;
    /// detection.charuco_min_markers: markers around a ChArUco corner needed to
    /// interpolate it (interpolateCornersCharuco's minMarkers), [1, 2].
    int charuco_min_markers = 2;
    /// detection.min_corners_per_view: fewer corners than this and the view
    /// does not count (a planar pose needs ≥ 4; more keeps the solve well posed), [4, ∞).
    int min_corners_per_view = 8;
    /// detection.refine_window_rel: cv::cornerSubPix on every corner, with a
    /// half window of this fraction of the local square size in pixels (on
    /// ChArUco boards also kept clear of the markers), [0, 0.5]; 0 = off.
    /// Both detectors of OpenCV 4.6 leave a bias this removes: ChArUco
    /// corners come out ~0.5 px off in x and y, SB corners ~0.1 px scattered.
    double refine_window_rel = 0.4;
    /// Reads the `detection:` mapping; errors name file, line, key.
    static Config from_config(const ConfigNode& node);
  };

  /// `board` is copied. Throws Error(kConfig) for an unknown dictionary.
  BoardDetector(const CalibrationBoard& board, const Config& config);
  ~BoardDetector();
  BoardDetector(BoardDetector&&) noexcept;
  BoardDetector& operator=(BoardDetector&&) noexcept;

  /// Detects the board in `image` (CV_8UC1 or CV_8UC3 BGR, any size).
  /// Returns the corners found (empty if the board is not there, or fewer
  /// than min_corners_per_view corners). A chessboard is all or nothing; its
  /// corners come in a canonical order — of findChessboardCornersSB's
  /// equivalent orders (it cannot tell a symmetric grid's 180° turn or which
  /// side it sees), the one whose rows run left-to-right-ish and whose first
  /// corner is nearest the image's top left — so every camera of a rig that
  /// sees the board upright-ish labels it alike.
  BoardDetection detect(const cv::Mat& image) const;

  const CalibrationBoard& board() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The reprojection error of one view in one camera.
struct CalibrationViewError {
  std::string label;         ///< the view's label (add_view), e.g. "frame 12"
  std::size_t corners = 0;   ///< corners detected
  double rms_px = 0;         ///< RMS reprojection error of its corners, pixels (after the final solve; 0 if not used)
  bool used = false;         ///< false: dropped by max_views spreading or as an outlier (max_view_rms_px)
};

/// One calibrated camera and how well the solve fits.
struct CameraCalibration {
  PinholeCamera camera;             ///< intrinsics, distortion, pose (world = camera 0's frame)
  std::size_t views_detected = 0;   ///< views in which the board was found
  std::size_t views_used = 0;       ///< of those, views in the final intrinsic solve
  std::size_t views_rejected = 0;   ///< dropped as outliers (RMS > max_view_rms_px, or too few corners left)
  std::size_t corners_rejected = 0; ///< corners dropped as outliers (error > max_corner_error_rel × RMS)
  std::size_t corners_used = 0;     ///< corners in the final intrinsic solve
  double rms_px = 0;                ///< RMS reprojection error of the intrinsic solve, pixels
  /// Standard deviations of fx, fy, cx, cy (pixels) and k1, k2, p1, p2, k3, as
  /// estimated by cv::calibrateCamera (0 for fixed parameters).
  std::vector<double> intrinsics_stddev;
  std::string stereo_reference;     ///< the calibrated camera this one's pose was solved against ("" for camera 0)
  std::size_t stereo_views = 0;     ///< views shared with it in that solve (0 for camera 0)
  double stereo_rms_px = 0;         ///< RMS over both cameras of that solve, pixels (0 for camera 0)
  std::vector<CalibrationViewError> views;  ///< every view where the board was found, in add_view order
};

/// The calibrated rig.
struct RigCalibration {
  std::vector<CameraCalibration> cameras;  ///< in the order of the calibrator's camera ids
  std::size_t views_total = 0;             ///< views added
  /// RMS reprojection error over every corner of every camera's intrinsic
  /// solve, pixels: sqrt(Σ rms_c² · corners_c / Σ corners_c).
  double rms_px = 0;
};

class RigCalibrator {
 public:
  struct Config {
    BoardDetector::Config detection;  ///< calibrate.detection
    std::size_t min_views = 10;       ///< calibrate.min_views, [3, ∞): per camera and per pair with camera 0
    std::size_t max_views = 40;       ///< calibrate.max_views, ≥ min_views: views per solve (the solve is O(views²))
    double max_view_rms_px = 1.0;     ///< calibrate.max_view_rms_px: outlier views, pixels; 0 = keep all
    /// calibrate.max_corner_error_rel: after the first solve, corners whose
    /// reprojection error exceeds this multiple of the camera's RMS are
    /// dropped (0 = keep all, else ≥ 2). For Gaussian corner noise 3 drops
    /// one corner in 8,000 (P = e^(−k²)); a corner refined onto the wrong
    /// edge sits far beyond.
    double max_corner_error_rel = 3.0;
    /// calibrate.flags: cv::calibrateCamera flags by name: fix_k1, fix_k2,
    /// fix_k3, zero_tangent_dist, fix_principal_point, fix_aspect_ratio.
    /// fix_k3 by default: with a few dozen views of a board that does not fill
    /// the image, k3 trades off against k1/k2 and extrapolates badly.
    std::vector<std::string> flags{"fix_k3"};
    /// Reads the keys above from the `calibrate:` mapping (not `board`,
    /// which is CalibrationBoard::from_config's); errors name file, line, key.
    static Config from_config(const ConfigNode& node);
  };

  /// A calibrator for the cameras `camera_ids` (≥ 1, camera 0 first: it
  /// defines the world frame). Throws std::invalid_argument if empty.
  RigCalibrator(const CalibrationBoard& board, const Config& config, std::vector<std::string> camera_ids);
  ~RigCalibrator();
  RigCalibrator(const RigCalibrator&) = delete;
  RigCalibrator& operator=(const RigCalibrator&) = delete;

  /// Detects the board in one synchronised view: images[c] from camera c
  /// (CV_8UC1 or CV_8UC3; an empty Mat: no frame from that camera). Cameras
  /// are detected in parallel. Returns the number of cameras that found the
  /// board. Throws Error(kFormat) naming the camera and the view if an image's
  /// size differs from that camera's earlier images, std::invalid_argument if
  /// images.size() differs from the number of cameras.
  std::size_t add_view(std::span<const cv::Mat> images, const std::string& label);

  /// Views added so far.
  std::size_t view_count() const noexcept;

  /// Solves (see the file comment). Returns the rig. Throws Error(kDetection)
  /// naming the camera when the board was never found in it, or found (or
  /// kept after outlier removal, or shared with any calibrated camera) in
  /// fewer than min_views views. `progress` may be empty.
  RigCalibration calibrate(const ProgressFn& progress = {}) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream
