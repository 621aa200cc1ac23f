// Tests of the virtual rig's calibration-board scene: (1) corners detected in
// the rendered images sit where the true calibration projects them, without
// bias, for both board types — the property calibration tests rely on;
// (2) the trajectory shows the whole board, printed side first, to every
// camera, varies the pose as configured and is deterministic in the seed;
// (3) a board config rejects the face keys it would ignore.
#include "facestream/replay/calibration_board_renderer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include "facestream/capture/rig_calibration.h"
#include "test_support.h"

namespace facestream {
namespace {

BoardRigConfig board_config(CalibrationBoard::Type type) {
  BoardRigConfig c = BoardRigConfig::load(project_config_dir() / "rig-calibration-board.yaml");
  if (type == CalibrationBoard::Type::kCharuco) {
    c.scene.board.type = CalibrationBoard::Type::kCharuco;
    c.scene.board.squares_x = 7;
    c.scene.board.squares_y = 5;
    c.scene.board.square_size_m = 0.028;
    c.scene.board.marker_size_m = 0.021;
    c.scene.board.dictionary = "DICT_4X4_50";
  }
  return c;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Renders a few views through both rig cameras and compares every detected
// corner with the exact projection of the same board corner.
void expect_unbiased_corners(CalibrationBoard::Type type) {
  BoardRigConfig config = board_config(type);
  config.scene.views = 4;
  const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
  const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, config.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, config.scene, config.rig.noise);
  BoardDetector::Config detection;
  detection.chessboard_flags = {"normalize_image"};
  const BoardDetector detector(config.scene.board, detection);
  std::vector<double> errors;
  glm::dvec2 bias(0.0);
  std::size_t expected = 0;
  for (std::size_t v = 0; v < poses.size(); ++v)
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      const cv::Mat image = renderer.render(c, poses[v], v);
      ASSERT_EQ(image.size(), cv::Size(cameras[c].width, cameras[c].height));
      const BoardDetection d = detector.detect(image);
      ASSERT_TRUE(d.found()) << "view " << v << " camera " << c;
      const std::vector<glm::dvec2> truth = renderer.project_corners(c, poses[v]);
      expected += truth.size();
      for (std::size_t k = 0; k < d.image_points.size(); ++k) {
        // Same id = same board corner: for the chessboard this also checks the
        // detector's canonical order against the renderer's board frame.
        const glm::dvec2 delta = glm::dvec2(d.image_points[k].x, d.image_points[k].y) - truth[static_cast<std::size_t>(d.corner_ids[k])];
        errors.push_back(glm::length(delta));
        bias += delta;
      }
    }
  bias /= static_cast<double>(errors.size());
  const double max = *std::max_element(errors.begin(), errors.end());
  std::printf("%s: %zu of %zu corners, error median %.4f px, max %.4f px, mean (%.4f, %.4f) px\n",
              config.scene.board.describe().c_str(), errors.size(), expected, median(errors), max, bias.x, bias.y);
  // Measured (seed 11, 4 views x 2 cameras, read + shot noise, cornerSubPix
  // at 0.4 of the local square size): chessboard median 0.036 px, max 0.19,
  // mean offset ≤ 0.002; ChArUco median 0.051, max 0.33, mean ≤ 0.003. (Without
  // the refinement OpenCV 4.6's ChArUco corners are off by (0.48, 0.47) px.)
  // The bounds leave room for other seeds, not for a bias.
  EXPECT_LT(median(errors), 0.08);
  EXPECT_LT(max, 0.45);
  EXPECT_LT(std::abs(bias.x), 0.02);
  EXPECT_LT(std::abs(bias.y), 0.02);
  // A ChArUco corner needs its neighbouring markers decoded; nearly all are.
  EXPECT_GE(static_cast<double>(errors.size()), 0.9 * static_cast<double>(expected));
}

TEST(CalibrationBoardRenderer, ChessboardCornersLandWhereTheCalibrationProjectsThem) {
  expect_unbiased_corners(CalibrationBoard::Type::kChessboard);
}

TEST(CalibrationBoardRenderer, CharucoCornersLandWhereTheCalibrationProjectsThem) {
  expect_unbiased_corners(CalibrationBoard::Type::kCharuco);
}

TEST(BoardTrajectory, ShowsTheWholeBoardToEveryCameraAtVariedPoses) {
  for (const auto type : {CalibrationBoard::Type::kChessboard, CalibrationBoard::Type::kCharuco}) {
    BoardRigConfig config = board_config(type);
    config.scene.views = 60;
    const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
    const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, 5);
    ASSERT_EQ(poses.size(), 60u);
    const double front = BoardPattern(config.scene.board, config.scene.margin_m).front_normal_z();
    const cv::Point2d grid = config.scene.board.grid_size_m();
    double min_distance = 1e9, max_distance = 0, max_tilt_deg = 0;
    for (const BoardPose& pose : poses) {
      const glm::dvec3 centre = pose.R * glm::dvec3(0.5 * grid.x, 0.5 * grid.y, 0) + pose.t;
      const glm::dvec3 normal = pose.R * glm::dvec3(0, 0, front);
      for (const PinholeCamera& cam : cameras) {
        // The printed side faces the camera.
        EXPECT_GT(glm::dot(normal, cam.center() - centre), 0);
        for (const double x : {0.0, grid.x})
          for (const double y : {0.0, grid.y}) {
            const auto p = cam.project(pose.R * glm::dvec3(x, y, 0) + pose.t);
            ASSERT_TRUE(p.has_value());
            EXPECT_GE(p->x, config.scene.edge_margin_px);
            EXPECT_GE(p->y, config.scene.edge_margin_px);
            EXPECT_LE(p->x, cam.width - 1 - config.scene.edge_margin_px);
            EXPECT_LE(p->y, cam.height - 1 - config.scene.edge_margin_px);
          }
      }
      const double d = glm::length(centre - 0.5 * (cameras[0].center() + cameras[1].center()));
      min_distance = std::min(min_distance, d);
      max_distance = std::max(max_distance, d);
      // Tilt: the board normal against the direction to the rig.
      const glm::dvec3 to_rig = glm::normalize(0.5 * (cameras[0].center() + cameras[1].center()) - centre);
      max_tilt_deg = std::max(max_tilt_deg, std::acos(std::clamp(glm::dot(normal, to_rig), -1.0, 1.0)) * 180 / 3.14159265358979);
    }
    // Distances span most of [0.40, 0.70] m (measured along the axis, so the
    // Euclidean distance may exceed the upper bound a little), tilts reach
    // well past 25°.
    EXPECT_LT(min_distance, 0.47);
    EXPECT_GT(max_distance, 0.63);
    EXPECT_GT(max_tilt_deg, 25.0);
    // Deterministic in the seed.
    const std::vector<BoardPose> again = board_trajectory(cameras, config.scene, 5);
    const std::vector<BoardPose> other = board_trajectory(cameras, config.scene, 6);
    EXPECT_EQ(again.front().t, poses.front().t);
    EXPECT_NE(other.front().t, poses.front().t);
  }
}

TEST(BoardTrajectory, ImpossibleSceneIsAConfigError) {
  BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard);
  config.scene.board.square_size_m = 0.2;  // a 1.8 m board at 0.4-0.7 m: never in view
  config.scene.max_pose_attempts = 50;
  EXPECT_FACESTREAM_ERROR(board_trajectory(rig_cameras(config.rig), config.scene, 1), ErrorCode::kConfig,
                          "no pose for view 0");
}

TEST(BoardRigConfig, RejectsTheFaceKeysABoardSceneWouldIgnore) {
  const auto dir = test::temp_dir("board_rig_config");
  const auto file = dir / "board.yaml";
  std::ofstream(file) << "rig:\n  fps: 2\n  face:\n    points: 1000\nboard:\n  type: chessboard\n";
  EXPECT_FACESTREAM_ERROR(BoardRigConfig::load(file), ErrorCode::kConfig, "rig.face: not used by a board scene");
  std::ofstream(file) << "rig:\n  fps: 2\nboard:\n  type: circles\n";
  EXPECT_FACESTREAM_ERROR(BoardRigConfig::load(file), ErrorCode::kConfig, "accepted: chessboard, charuco");
  EXPECT_TRUE(BoardRigConfig::describes_board(file));
  EXPECT_FALSE(BoardRigConfig::describes_board(project_config_dir() / "rig-2cam.yaml"));
}

}  // namespace
}  // namespace facestream
