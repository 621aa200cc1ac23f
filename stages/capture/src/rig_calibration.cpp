// Rig calibration (rig_calibration.h): board detection, per-camera
// intrinsics, extrinsics relative to camera 0.
//
// References:
//  * Z. Zhang, "A flexible new technique for camera calibration", IEEE PAMI
//    22(11), 2000 — the planar-target method behind cv::calibrateCamera.
//  * D. Duda, U. Frese, "Accurate detection and localization of checkerboard
//    corners for calibration", BMVC 2018 — cv::findChessboardCornersSB.
//  * S. Garrido-Jurado et al., "Automatic generation and detection of highly
//    reliable fiducial markers under occlusion", Pattern Recognition 47(6),
//    2014 — ArUco markers and ChArUco corner interpolation.
#include "facestream/capture/rig_calibration.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>
#include <opencv2/aruco.hpp>
#include <opencv2/aruco/charuco.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/core/error.h"

namespace facestream {
namespace {

constexpr std::pair<std::string_view, int> kChessboardFlags[] = {
    {"normalize_image", cv::CALIB_CB_NORMALIZE_IMAGE},
    {"exhaustive", cv::CALIB_CB_EXHAUSTIVE},
    {"accuracy", cv::CALIB_CB_ACCURACY},
};

constexpr std::pair<std::string_view, int> kCalibrateFlags[] = {
    {"fix_k1", cv::CALIB_FIX_K1},
    {"fix_k2", cv::CALIB_FIX_K2},
    {"fix_k3", cv::CALIB_FIX_K3},
    {"zero_tangent_dist", cv::CALIB_ZERO_TANGENT_DIST},
    {"fix_principal_point", cv::CALIB_FIX_PRINCIPAL_POINT},
    {"fix_aspect_ratio", cv::CALIB_FIX_ASPECT_RATIO},
};

// Ors the named flags of `table`; an unknown name is an error naming the key.
template <std::size_t N>
int flags_from_names(const std::vector<std::string>& names, const std::pair<std::string_view, int> (&table)[N],
                     const ConfigNode* node, std::string_view key) {
  int flags = 0;
  for (const std::string& name : names) {
    const auto* it = std::find_if(std::begin(table), std::end(table), [&](const auto& e) { return e.first == name; });
    if (it == std::end(table)) {
      std::string accepted;
      for (const auto& [n, f] : table) accepted += (accepted.empty() ? "" : ", ") + std::string(n);
      const std::string message = fmt::format("unknown flag '{}' (accepted: {})", name, accepted);
      if (node) node->fail(key, message);
      precondition_failed("{}: {}", key, message);
    }
    flags |= it->second;
  }
  return flags;
}

cv::Mat to_gray(const cv::Mat& image) {
  if (image.type() == CV_8UC1) return image;
  if (image.type() == CV_8UC3) {
    cv::Mat gray;
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
    return gray;
  }
  precondition_failed("BoardDetector: image type {} is neither CV_8UC1 nor CV_8UC3", image.type());
}

// Puts a full chessboard grid (w × h corners, row-major) into the canonical
// order of BoardDetector::detect: rows run so that the grid's x × y has the
// sign of image right × down (the board seen from its −z side), and of the
// two orders that remain (a 180° turn), the one whose first corner is nearer
// the top left.
void canonicalise_grid(std::vector<cv::Point2f>& p, int w, int h) {
  const cv::Point2f a = p[1] - p[0];
  const cv::Point2f b = p[static_cast<std::size_t>(w)] - p[0];
  if (a.x * b.y - a.y * b.x < 0)
    for (int j = 0; j < h; ++j) std::reverse(p.begin() + j * w, p.begin() + (j + 1) * w);
  const cv::Point2f diagonal = p.back() - p.front();
  if (diagonal.x + diagonal.y < 0) std::reverse(p.begin(), p.end());
}

// Evenly spread `count` of `items` (all of them if count ≥ size), keeping order.
std::vector<std::size_t> spread(const std::vector<std::size_t>& items, std::size_t count) {
  if (items.size() <= count) return items;
  std::vector<std::size_t> out;
  for (std::size_t k = 0; k < count; ++k)
    out.push_back(items[count == 1 ? 0 : (k * (items.size() - 1) + (count - 1) / 2) / (count - 1)]);
  return out;
}

const cv::TermCriteria kSolveCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, DBL_EPSILON);

}  // namespace

// ---------------------------------------------------------------- detection

BoardDetector::Config BoardDetector::Config::from_config(const ConfigNode& node) {
  Config c;
  node.read("chessboard_flags", c.chessboard_flags);
  flags_from_names(c.chessboard_flags, kChessboardFlags, &node, "chessboard_flags");
  node.read("charuco_min_markers", c.charuco_min_markers);
  node.read("min_corners_per_view", c.min_corners_per_view);
  node.read("refine_window_rel", c.refine_window_rel);
  if (!(c.refine_window_rel >= 0 && c.refine_window_rel <= 0.5))
    node.fail("refine_window_rel", fmt::format("must be in [0, 0.5], got {}", c.refine_window_rel));
  if (c.charuco_min_markers < 1 || c.charuco_min_markers > 2)
    node.fail("charuco_min_markers", fmt::format("must be 1 or 2, got {}", c.charuco_min_markers));
  if (c.min_corners_per_view < 4)
    node.fail("min_corners_per_view", fmt::format("must be >= 4 (a planar pose needs 4), got {}", c.min_corners_per_view));
  return c;
}

struct BoardDetector::Impl {
  CalibrationBoard board;
  Config config;
  int chessboard_flags = 0;
  cv::Ptr<cv::aruco::CharucoBoard> charuco;
  cv::Ptr<cv::aruco::DetectorParameters> marker_params;

  BoardDetection detect_chessboard(const cv::Mat& gray) const;
  BoardDetection detect_charuco(const cv::Mat& gray) const;
  void refine(const cv::Mat& gray, BoardDetection& d) const;
};

BoardDetector::BoardDetector(const CalibrationBoard& board, const Config& config) : impl_(std::make_unique<Impl>()) {
  impl_->board = board;
  impl_->config = config;
  impl_->chessboard_flags = flags_from_names(config.chessboard_flags, kChessboardFlags, nullptr, "chessboard_flags");
  if (board.type == CalibrationBoard::Type::kCharuco) {
    impl_->charuco = board.make_charuco();
    impl_->marker_params = cv::aruco::DetectorParameters::create();
  }
}

BoardDetector::~BoardDetector() = default;
BoardDetector::BoardDetector(BoardDetector&&) noexcept = default;
BoardDetector& BoardDetector::operator=(BoardDetector&&) noexcept = default;
const CalibrationBoard& BoardDetector::board() const noexcept { return impl_->board; }

BoardDetection BoardDetector::detect(const cv::Mat& image) const {
  if (image.empty()) precondition_failed("BoardDetector::detect: empty image");
  const cv::Mat gray = to_gray(image);
  BoardDetection d = impl_->board.type == CalibrationBoard::Type::kChessboard ? impl_->detect_chessboard(gray)
                                                                                : impl_->detect_charuco(gray);
  if (static_cast<int>(d.image_points.size()) < impl_->config.min_corners_per_view) return {};
  if (impl_->config.refine_window_rel > 0) impl_->refine(gray, d);
  return d;
}

void BoardDetector::Impl::refine(const cv::Mat& gray, BoardDetection& d) const {
  // The window must hold one saddle and nothing else: no neighbouring corner
  // (a square away) and, on a ChArUco board, none of the markers, which start
  // (s − m)/2 from each corner. The local square size in pixels is the
  // distance to the nearest detected corner (the more foreshortened side).
  double limit = config.refine_window_rel;
  if (board.type == CalibrationBoard::Type::kCharuco)
    limit = std::min(limit, 0.9 * 0.5 * (board.square_size_m - board.marker_size_m) / board.square_size_m);
  const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 50, 1e-4);
  for (std::size_t i = 0; i < d.image_points.size(); ++i) {
    double nearest = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < d.image_points.size(); ++j)
      if (j != i) nearest = std::min(nearest, cv::norm(d.image_points[i] - d.image_points[j]));
    const int half = static_cast<int>(std::floor(limit * nearest));
    if (half < 2) continue;  // too small to refine: keep the detector's estimate
    std::vector<cv::Point2f> one{d.image_points[i]};
    cv::cornerSubPix(gray, one, cv::Size(half, half), cv::Size(-1, -1), criteria);
    d.image_points[i] = one[0];
  }
}

BoardDetection BoardDetector::Impl::detect_chessboard(const cv::Mat& gray) const {
  const int w = board.squares_x - 1, h = board.squares_y - 1;
  std::vector<cv::Point2f> corners;
  if (!cv::findChessboardCornersSB(gray, cv::Size(w, h), corners, chessboard_flags)) return {};
  if (corners.size() != board.corner_count()) return {};
  canonicalise_grid(corners, w, h);
  BoardDetection d;
  d.image_points = std::move(corners);
  d.corner_ids.resize(d.image_points.size());
  for (std::size_t i = 0; i < d.corner_ids.size(); ++i) d.corner_ids[i] = static_cast<int>(i);
  return d;
}

BoardDetection BoardDetector::Impl::detect_charuco(const cv::Mat& gray) const {
  std::vector<std::vector<cv::Point2f>> marker_corners, rejected;
  std::vector<int> marker_ids;
  cv::aruco::detectMarkers(gray, charuco->dictionary, marker_corners, marker_ids, marker_params, rejected);
  if (marker_ids.empty()) return {};
  // Markers the first pass missed, found again where the board says they must be.
  cv::aruco::refineDetectedMarkers(gray, charuco, marker_corners, marker_ids, rejected);
  std::vector<cv::Point2f> corners;
  std::vector<int> ids;
  cv::aruco::interpolateCornersCharuco(marker_corners, marker_ids, gray, charuco, corners, ids, cv::noArray(),
                                       cv::noArray(), config.charuco_min_markers);
  std::vector<std::size_t> order(ids.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return ids[a] < ids[b]; });
  BoardDetection d;
  for (const std::size_t i : order) {
    d.image_points.push_back(corners[i]);
    d.corner_ids.push_back(ids[i]);
  }
  return d;
}

// ---------------------------------------------------------------- calibration

RigCalibrator::Config RigCalibrator::Config::from_config(const ConfigNode& node) {
  Config c;
  if (const auto detection = node.optional_child("detection")) c.detection = BoardDetector::Config::from_config(*detection);
  std::uint64_t min_views = c.min_views, max_views = c.max_views;
  node.read("min_views", min_views);
  node.read("max_views", max_views);
  node.read("max_view_rms_px", c.max_view_rms_px);
  node.read("max_corner_error_rel", c.max_corner_error_rel);
  if (!(c.max_corner_error_rel == 0 || c.max_corner_error_rel >= 2))
    node.fail("max_corner_error_rel", fmt::format("must be 0 (off) or >= 2 (x RMS), got {}", c.max_corner_error_rel));
  node.read("flags", c.flags);
  if (min_views < 3) node.fail("min_views", fmt::format("must be >= 3, got {}", min_views));
  if (max_views < min_views)
    node.fail("max_views", fmt::format("must be >= min_views ({}), got {}", min_views, max_views));
  if (!(c.max_view_rms_px >= 0)) node.fail("max_view_rms_px", fmt::format("must be >= 0 pixels, got {}", c.max_view_rms_px));
  flags_from_names(c.flags, kCalibrateFlags, &node, "flags");
  c.min_views = static_cast<std::size_t>(min_views);
  c.max_views = static_cast<std::size_t>(max_views);
  return c;
}

struct RigCalibrator::Impl {
  CalibrationBoard board;
  Config config;
  BoardDetector detector;
  std::vector<std::string> ids;
  std::vector<cv::Size> sizes;                          // per camera: size of its first image
  std::vector<std::string> labels;                      // per view
  std::vector<std::vector<BoardDetection>> detections;  // [view][camera]

  Impl(const CalibrationBoard& b, const Config& c) : board(b), config(c), detector(b, c.detection) {}
};

RigCalibrator::RigCalibrator(const CalibrationBoard& board, const Config& config, std::vector<std::string> camera_ids)
    : impl_(std::make_unique<Impl>(board, config)) {
  if (camera_ids.empty()) precondition_failed("RigCalibrator: no cameras");
  if (config.min_views < 3 || config.max_views < config.min_views)
    precondition_failed("RigCalibrator: min_views {} must be >= 3 and <= max_views {}", config.min_views, config.max_views);
  flags_from_names(config.flags, kCalibrateFlags, nullptr, "flags");
  impl_->ids = std::move(camera_ids);
  impl_->sizes.assign(impl_->ids.size(), cv::Size());
}

RigCalibrator::~RigCalibrator() = default;
std::size_t RigCalibrator::view_count() const noexcept { return impl_->labels.size(); }

std::size_t RigCalibrator::add_view(std::span<const cv::Mat> images, const std::string& label) {
  Impl& s = *impl_;
  if (images.size() != s.ids.size())
    precondition_failed("RigCalibrator::add_view: {} images for {} cameras", images.size(), s.ids.size());
  for (std::size_t c = 0; c < images.size(); ++c) {
    if (images[c].empty()) continue;
    if (s.sizes[c].area() == 0) s.sizes[c] = images[c].size();
    if (images[c].size() != s.sizes[c])
      fail(ErrorCode::kFormat, "{}: {}: image is {}x{}, the camera's earlier views are {}x{}", s.ids[c], label,
           images[c].cols, images[c].rows, s.sizes[c].width, s.sizes[c].height);
  }
  std::vector<BoardDetection> found(images.size());
  // One camera per task: the detectors are independent and each costs tens of ms.
  cv::parallel_for_(cv::Range(0, static_cast<int>(images.size())), [&](const cv::Range& range) {
    for (int c = range.start; c < range.end; ++c)
      if (!images[static_cast<std::size_t>(c)].empty())
        found[static_cast<std::size_t>(c)] = s.detector.detect(images[static_cast<std::size_t>(c)]);
  });
  s.labels.push_back(label);
  const auto seen = static_cast<std::size_t>(std::count_if(found.begin(), found.end(), [](const BoardDetection& d) { return d.found(); }));
  s.detections.push_back(std::move(found));
  return seen;
}

namespace {

struct PointSets {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
};

PointSets point_sets(const std::vector<cv::Point3f>& corners, const std::vector<const BoardDetection*>& views) {
  PointSets p;
  for (const BoardDetection* d : views) {
    std::vector<cv::Point3f> obj;
    for (const int id : d->corner_ids) obj.push_back(corners[static_cast<std::size_t>(id)]);
    p.object.push_back(std::move(obj));
    p.image.push_back(d->image_points);
  }
  return p;
}

}  // namespace

RigCalibration RigCalibrator::calibrate(const ProgressFn& progress) const {
  const Impl& s = *impl_;
  const std::size_t cameras = s.ids.size();
  const std::size_t views = s.labels.size();
  const std::vector<cv::Point3f> corners = s.board.corner_points();
  const int flags = flags_from_names(s.config.flags, kCalibrateFlags, nullptr, "flags");
  RigCalibration rig;
  rig.views_total = views;
  rig.cameras.resize(cameras);
  std::vector<std::vector<bool>> used(cameras, std::vector<bool>(views, false));
  std::vector<cv::Mat> K(cameras), D(cameras);
  // Per camera, per view: the corners that survive outlier removal.
  std::vector<std::vector<BoardDetection>> work(cameras, std::vector<BoardDetection>(views));

  // Intrinsics, camera by camera.
  for (std::size_t c = 0; c < cameras; ++c) {
    CameraCalibration& out = rig.cameras[c];
    std::vector<std::size_t> detected;
    for (std::size_t v = 0; v < views; ++v)
      if (s.detections[v][c].found()) detected.push_back(v);
    out.views_detected = detected.size();
    if (detected.empty())
      fail(ErrorCode::kDetection, "{}: the board ({}) was not found in any of the {} views", s.ids[c], s.board.describe(),
           views);
    if (detected.size() < s.config.min_views)
      fail(ErrorCode::kDetection, "{}: the board ({}) was found in {} of {} views, calibrate.min_views is {}", s.ids[c],
           s.board.describe(), detected.size(), views, s.config.min_views);

    std::vector<std::size_t> chosen = spread(detected, s.config.max_views);
    for (const std::size_t v : chosen) work[c][v] = s.detections[v][c];
    cv::Mat k, d, std_intrinsics, std_extrinsics, per_view;
    std::vector<cv::Mat> rvecs, tvecs;
    double rms = 0;
    // Solve; drop the corners whose residual exceeds max_corner_error_rel × RMS
    // (a corner refined onto a marker edge or a noise blob) and then the views
    // whose own RMS exceeds max_view_rms_px; solve once more. One round: a
    // second would only trim the tail of the noise.
    for (int round = 0; round < 2; ++round) {
      std::vector<const BoardDetection*> sets;
      for (const std::size_t v : chosen) sets.push_back(&work[c][v]);
      const PointSets p = point_sets(corners, sets);
      k = cv::Mat();
      d = cv::Mat::zeros(1, 5, CV_64F);
      rms = cv::calibrateCamera(p.object, p.image, s.sizes[c], k, d, rvecs, tvecs, std_intrinsics, std_extrinsics,
                                per_view, flags, kSolveCriteria);
      if (round == 1) break;
      bool changed = false;
      std::vector<std::size_t> kept;
      for (std::size_t i = 0; i < chosen.size(); ++i) {
        BoardDetection& det = work[c][chosen[i]];
        if (s.config.max_corner_error_rel > 0) {
          std::vector<cv::Point2f> projected;
          cv::projectPoints(p.object[i], rvecs[i], tvecs[i], k, d, projected);
          BoardDetection inliers;
          double sum2 = 0;
          for (std::size_t j = 0; j < projected.size(); ++j) {
            const double e = cv::norm(projected[j] - det.image_points[j]);
            if (e > s.config.max_corner_error_rel * rms) continue;
            inliers.image_points.push_back(det.image_points[j]);
            inliers.corner_ids.push_back(det.corner_ids[j]);
            sum2 += e * e;
          }
          out.corners_rejected += det.image_points.size() - inliers.image_points.size();
          changed |= inliers.image_points.size() != det.image_points.size();
          const double view_rms = inliers.image_points.empty() ? 0.0 : std::sqrt(sum2 / static_cast<double>(inliers.image_points.size()));
          det = std::move(inliers);
          if (static_cast<int>(det.image_points.size()) < s.config.detection.min_corners_per_view ||
              (s.config.max_view_rms_px > 0 && view_rms > s.config.max_view_rms_px))
            continue;
        } else if (s.config.max_view_rms_px > 0 && per_view.at<double>(static_cast<int>(i)) > s.config.max_view_rms_px) {
          continue;
        }
        kept.push_back(chosen[i]);
      }
      out.views_rejected = chosen.size() - kept.size();
      if (kept.size() < s.config.min_views)
        fail(ErrorCode::kDetection,
             "{}: {} of {} views fail calibrate.max_view_rms_px = {} px or keep fewer than {} corners within "
             "calibrate.max_corner_error_rel = {} x RMS; {} remain, calibrate.min_views is {}",
             s.ids[c], out.views_rejected, chosen.size(), s.config.max_view_rms_px,
             s.config.detection.min_corners_per_view, s.config.max_corner_error_rel, kept.size(), s.config.min_views);
      if (!changed && kept.size() == chosen.size()) break;
      chosen = std::move(kept);
    }
    out.rms_px = rms;
    out.views_used = chosen.size();
    for (const std::size_t v : chosen) {
      used[c][v] = true;
      out.corners_used += work[c][v].image_points.size();
    }
    for (const std::size_t v : detected) {
      CalibrationViewError e;
      e.label = s.labels[v];
      e.corners = s.detections[v][c].image_points.size();
      const auto it = std::find(chosen.begin(), chosen.end(), v);
      e.used = it != chosen.end();
      if (e.used) e.rms_px = per_view.at<double>(static_cast<int>(it - chosen.begin()));
      out.views.push_back(e);
    }
    for (int i = 0; i < 9; ++i) out.intrinsics_stddev.push_back(std_intrinsics.at<double>(i));
    K[c] = k;
    D[c] = d;
    PinholeCamera& cam = out.camera;
    cam.id = s.ids[c];
    cam.width = s.sizes[c].width;
    cam.height = s.sizes[c].height;
    cam.fx = k.at<double>(0, 0);
    cam.fy = k.at<double>(1, 1);
    cam.cx = k.at<double>(0, 2);
    cam.cy = k.at<double>(1, 2);
    for (int i = 0; i < 5; ++i) cam.distortion[static_cast<std::size_t>(i)] = d.at<double>(i);
    report(progress, 0.8 * static_cast<double>(c + 1) / static_cast<double>(cameras), "intrinsics");
  }

  // Extrinsics, intrinsics fixed: a spanning tree grown from camera 0. Each
  // step joins the unsolved camera that shares the most usable views with a
  // solved one (the best-determined pair) and solves that pair with
  // cv::stereoCalibrate over the views both kept, on the corners both found
  // (ChArUco views may be partial); its pose follows by composition. With
  // every camera seeing the board together, every camera joins camera 0
  // directly; a wide ring whose ends never see the board at once is chained
  // through its middle cameras.
  std::vector<bool> solved(cameras, false);
  solved[0] = true;
  rig.cameras[0].camera.R = glm::dmat3(1.0);
  rig.cameras[0].camera.t = glm::dvec3(0.0);
  for (std::size_t step = 1; step < cameras; ++step) {
    struct Pair {
      std::size_t parent = 0, child = 0;
      PointSets parent_points, child_points;
      std::size_t views = 0;
    } best;
    bool any = false;
    for (std::size_t p = 0; p < cameras; ++p) {
      if (!solved[p]) continue;
      for (std::size_t c = 0; c < cameras; ++c) {
        if (solved[c]) continue;
        std::vector<std::size_t> shared;
        for (std::size_t v = 0; v < views; ++v)
          if (used[p][v] && used[c][v]) shared.push_back(v);
        Pair pair;
        pair.parent = p;
        pair.child = c;
        for (const std::size_t v : spread(shared, s.config.max_views)) {
          const BoardDetection& a = work[p][v];
          const BoardDetection& b = work[c][v];
          std::vector<cv::Point3f> obj;
          std::vector<cv::Point2f> ia, ib;
          for (std::size_t i = 0, j = 0; i < a.corner_ids.size() && j < b.corner_ids.size();) {
            if (a.corner_ids[i] < b.corner_ids[j]) {
              ++i;
            } else if (a.corner_ids[i] > b.corner_ids[j]) {
              ++j;
            } else {
              obj.push_back(corners[static_cast<std::size_t>(a.corner_ids[i])]);
              ia.push_back(a.image_points[i++]);
              ib.push_back(b.image_points[j++]);
            }
          }
          if (static_cast<int>(obj.size()) < s.config.detection.min_corners_per_view) continue;
          pair.parent_points.object.push_back(std::move(obj));
          pair.parent_points.image.push_back(std::move(ia));
          pair.child_points.image.push_back(std::move(ib));
          ++pair.views;
        }
        if (!any || pair.views > best.views) {
          best = std::move(pair);
          any = true;
        }
      }
    }
    if (best.views < s.config.min_views)
      fail(ErrorCode::kDetection,
           "{} kept the board in at most {} views together with an already calibrated camera ({}), "
           "calibrate.min_views is {}",
           s.ids[best.child], best.views, s.ids[best.parent], s.config.min_views);
    const std::size_t p = best.parent, c = best.child;
    cv::Mat R, T, E, F, per_view;
    const double rms = cv::stereoCalibrate(best.parent_points.object, best.parent_points.image, best.child_points.image,
                                           K[p], D[p], K[c], D[c], s.sizes[p], R, T, E, F, per_view,
                                           cv::CALIB_FIX_INTRINSIC, kSolveCriteria);
    CameraCalibration& out = rig.cameras[c];
    out.stereo_reference = s.ids[p];
    out.stereo_views = best.views;
    out.stereo_rms_px = rms;
    // x_c = R·x_p + T and x_p = R_p·x_w + t_p, so x_c = (R·R_p)·x_w + (R·t_p + T).
    glm::dmat3 R_pc;
    glm::dvec3 T_pc;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R_pc[j][i] = R.at<double>(i, j);  // glm is column-major: [col][row]
      T_pc[i] = T.at<double>(i);
    }
    out.camera.R = R_pc * rig.cameras[p].camera.R;
    out.camera.t = R_pc * rig.cameras[p].camera.t + T_pc;
    solved[c] = true;
    report(progress, 0.8 + 0.2 * static_cast<double>(step) / static_cast<double>(cameras - 1), "extrinsics");
  }

  double sum = 0;
  std::size_t n = 0;
  for (const CameraCalibration& c : rig.cameras) {
    sum += c.rms_px * c.rms_px * static_cast<double>(c.corners_used);
    n += c.corners_used;
  }
  rig.rms_px = n ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
  report(progress, 1.0, "extrinsics");
  return rig;
}

}  // namespace facestream
