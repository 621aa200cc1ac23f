// Tests of rig calibration on renders of a virtual board whose calibration
// is known (replay's board scene through the configs/rig-2cam.yaml stereo
// pair: 640x480, fov_y 36°, k1 −0.08, k2 0.02, baseline 0.12 m, toed in):
// (1) a chessboard recording, through the sequence format end to end, gives
// back the true intrinsics and the true pose of cam1 relative to cam0, and
// the calibration file it writes is read back exactly by the sequence
// reader's calibration loader; (2) the same for a ChArUco board, in memory;
// (3) the errors: board never found, too few views, image sizes that change,
// bad board configs.
//
// Tolerances (issue 9), and what was measured with seed 11 (see the printed lines):
//   fx, fy within 0.5 %; cx, cy within 2 px; k1 within 0.01; relative
//   rotation within 0.2°; relative translation within 1 mm; RMS < 0.5 px.
#include "facestream/capture/rig_calibration.h"

#include <cmath>
#include <cstdio>
#include <fstream>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>
#include <gtest/gtest.h>

#include "facestream/replay/calibration_board_renderer.h"
#include "facestream/replay/sequence_calibration.h"
#include "facestream/replay/sequence_reader.h"
#include "facestream/replay/sequence_writer.h"
#include "test_support.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;

BoardRigConfig board_config(CalibrationBoard::Type type, std::size_t views) {
  BoardRigConfig c = BoardRigConfig::load(project_config_dir() / "rig-calibration-board.yaml");
  c.scene.views = views;
  if (type == CalibrationBoard::Type::kCharuco) {
    c.scene.board.type = CalibrationBoard::Type::kCharuco;
    c.scene.board.squares_x = 7;
    c.scene.board.squares_y = 5;
    c.scene.board.square_size_m = 0.028;
    // Markers at 0.6 of the square leave a 5.6 mm white gap around each
    // corner, room for an 11x11 cornerSubPix window at the mean distance. At
    // 0.75 (21 mm), the windows shrink to 5x5-7x7 and with 20 views the
    // relative rotation came out 0.33° off (corner RMS 0.075 px vs 0.054).
    c.scene.board.marker_size_m = 0.0168;
    c.scene.board.dictionary = "DICT_4X4_50";
  }
  return c;
}

// Angle of the rotation a·bᵀ, degrees.
double angle_between_deg(const glm::dmat3& a, const glm::dmat3& b) {
  const glm::dmat3 d = a * glm::transpose(b);
  const double c = std::clamp((d[0][0] + d[1][1] + d[2][2] - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / kPi;
}

// Compares a calibration with the truth: intrinsics per camera, and every
// camera's pose relative to camera 0 (the calibration's world frame).
// Translations must be within 1 mm, or within translation_rel of the
// distance between the camera centres when translation_rel > 0.
void expect_matches_truth(const RigCalibration& rig, const std::vector<PinholeCamera>& truth, const char* what,
                          double translation_rel = 0) {
  ASSERT_EQ(rig.cameras.size(), truth.size());
  for (std::size_t c = 0; c < truth.size(); ++c) {
    const PinholeCamera& e = rig.cameras[c].camera;
    const PinholeCamera& t = truth[c];
    std::printf("%s %s: fx %+.3f %% fy %+.3f %% cx %+.3f px cy %+.3f px k1 %+.5f k2 %+.5f p1 %+.6f p2 %+.6f; rms %.4f px, "
                "%zu views\n",
                what, e.id.c_str(), 100 * (e.fx / t.fx - 1), 100 * (e.fy / t.fy - 1), e.cx - t.cx, e.cy - t.cy,
                e.distortion[0] - t.distortion[0], e.distortion[1] - t.distortion[1], e.distortion[2], e.distortion[3],
                rig.cameras[c].rms_px, rig.cameras[c].views_used);
    EXPECT_EQ(e.id, t.id);
    EXPECT_EQ(e.width, t.width);
    EXPECT_EQ(e.height, t.height);
    EXPECT_NEAR(e.fx / t.fx, 1.0, 0.005) << e.id;
    EXPECT_NEAR(e.fy / t.fy, 1.0, 0.005) << e.id;
    EXPECT_NEAR(e.cx, t.cx, 2.0) << e.id;
    EXPECT_NEAR(e.cy, t.cy, 2.0) << e.id;
    EXPECT_NEAR(e.distortion[0], t.distortion[0], 0.01) << e.id;
    // k2 is weakly determined by a board that spans part of the image (it
    // trades off against k1 at the edges); 0.1 keeps it meaningful.
    EXPECT_NEAR(e.distortion[1], t.distortion[1], 0.1) << e.id;
    EXPECT_LT(rig.cameras[c].rms_px, 0.5) << e.id;
    if (c == 0) {
      EXPECT_EQ(e.R, glm::dmat3(1.0));
      EXPECT_EQ(e.t, glm::dvec3(0.0));
      continue;
    }
    // Truth relative to camera 0: x_c = R_c·R_0ᵀ·x_0 + (t_c − R_c·R_0ᵀ·t_0).
    const glm::dmat3 R_rel = t.R * glm::transpose(truth[0].R);
    const glm::dvec3 t_rel = t.t - R_rel * truth[0].t;
    const double angle = angle_between_deg(e.R, R_rel);
    const double dt_mm = 1e3 * glm::length(e.t - t_rel);
    std::printf("%s %s vs %s: rotation %.4f deg, translation %.4f mm (baseline %.2f mm), stereo rms %.4f px, %zu views\n",
                what, e.id.c_str(), truth[0].id.c_str(), angle, dt_mm, 1e3 * glm::length(t_rel), rig.cameras[c].stereo_rms_px,
                rig.cameras[c].stereo_views);
    EXPECT_LT(angle, 0.2) << e.id;
    EXPECT_LT(dt_mm, translation_rel > 0 ? translation_rel * 1e3 * glm::length(t_rel) : 1.0) << e.id;
    EXPECT_LT(rig.cameras[c].stereo_rms_px, 0.5) << e.id;
  }
  EXPECT_LT(rig.rms_px, 0.5);
}

RigCalibrator::Config solver_config() { return CalibrateSettings::load(project_config_dir() / "calibrate.yaml").solver; }

std::vector<std::string> ids_of(const std::vector<PinholeCamera>& cameras) {
  std::vector<std::string> ids;
  for (const PinholeCamera& c : cameras) ids.push_back(c.id);
  return ids;
}

TEST(RigCalibrator, RecoversTheChessboardRigFromARecordedSequence) {
  const BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard, 20);
  const auto dir = test::temp_dir("calibration_chessboard") / "sequence";
  run_board_rig(config, dir, "test", {});
  const SequenceReader reader(dir);
  const CalibrateSettings settings = CalibrateSettings::load(project_config_dir() / "calibrate.yaml");
  // The shipped calibrate.yaml describes the shipped board scene.
  ASSERT_EQ(settings.board.describe(), config.scene.board.describe());
  std::vector<std::string> ids;
  for (const SequenceCamera& c : reader.description().cameras) ids.push_back(c.camera.id);
  RigCalibrator calibrator(settings.board, settings.solver, ids);
  EXPECT_EQ(add_sequence_views(reader, settings.views, calibrator), 20u);
  const RigCalibration rig = calibrator.calibrate();
  EXPECT_EQ(rig.views_total, 20u);
  for (const CameraCalibration& c : rig.cameras) {
    EXPECT_EQ(c.views_detected, 20u) << c.camera.id;
    EXPECT_EQ(c.views.size(), 20u);
    EXPECT_EQ(c.views_used + c.views_rejected, 20u);
  }
  std::vector<PinholeCamera> truth;
  for (const SequenceCamera& c : reader.description().cameras) truth.push_back(c.camera);
  expect_matches_truth(rig, truth, "chessboard");

  // The calibration file is a sequence.yaml: the loader `facestream run`
  // uses for pipeline.source.calibration reads it back exactly (17 digits).
  const auto file = dir.parent_path() / "calibration.yaml";
  std::ofstream(file) << calibration_to_yaml(rig, reader.description(), settings.board.describe(), "test");
  const SequenceDescription back = load_sequence_description(file);
  ASSERT_EQ(back.cameras.size(), rig.cameras.size());
  for (std::size_t c = 0; c < rig.cameras.size(); ++c) {
    const PinholeCamera& a = back.cameras[c].camera;
    const PinholeCamera& b = rig.cameras[c].camera;
    EXPECT_EQ(a.id, b.id);
    EXPECT_EQ(a.fx, b.fx);
    EXPECT_EQ(a.fy, b.fy);
    EXPECT_EQ(a.cx, b.cx);
    EXPECT_EQ(a.cy, b.cy);
    EXPECT_EQ(a.distortion, b.distortion);
    EXPECT_EQ(a.R, b.R);
    EXPECT_EQ(a.t, b.t);
    EXPECT_EQ(back.cameras[c].pixel_format, PixelFormat::kBgr24);
    EXPECT_EQ(back.cameras[c].fps, config.rig.fps);
  }
}

// A live-like recording: cam1's capture times trail cam0's by 4 ms and cam1
// lost view 5. Views pair frames by nearest capture time within
// sync_tolerance_ms, so cam1 is missing from view 5 only, and no frame of
// cam1 is paired with the wrong view (which would wreck the stereo solve).
TEST(SequenceCalibration, PairsFramesByCaptureTimeAndSkipsLostOnes) {
  const BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard, 12);
  const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
  const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, config.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, config.scene, config.rig.noise);
  SequenceDescription description;
  for (const PinholeCamera& cam : cameras) description.cameras.push_back({cam, PixelFormat::kBgr24, 2.0, {}, {}});
  const auto dir = test::temp_dir("calibration_sync") / "sequence";
  {
    SequenceWriter writer(dir, description);
    for (std::size_t v = 0; v < poses.size(); ++v) {
      const std::int64_t t = 1'000'000'000 + static_cast<std::int64_t>(v) * 500'000'000;
      writer.write_frame(0, renderer.render(0, poses[v], v), t, v);
      if (v != 5) writer.write_frame(1, renderer.render(1, poses[v], v), t + 4'000'000, v);
    }
    writer.close();
  }
  const SequenceReader reader(dir);
  ASSERT_EQ(reader.frame_count(1), 11u);
  RigCalibrator::Config solver = solver_config();
  RigCalibrator calibrator(config.scene.board, solver, ids_of(cameras));
  SequenceViewsConfig views;
  views.sync_tolerance_ms = 20;
  EXPECT_EQ(add_sequence_views(reader, views, calibrator), 12u);
  const RigCalibration rig = calibrator.calibrate();
  EXPECT_EQ(rig.cameras[0].views_detected, 12u);
  EXPECT_EQ(rig.cameras[1].views_detected, 11u);
  for (const CalibrationViewError& e : rig.cameras[1].views) EXPECT_NE(e.label, "frame 5");
  EXPECT_EQ(rig.cameras[1].stereo_views, 11u);
  EXPECT_LT(rig.cameras[1].stereo_rms_px, 0.2);  // a mispaired view would leave pixels of error

  // With a 3 ms tolerance the 4 ms offset pairs nothing: cam1 never sees the board.
  views.sync_tolerance_ms = 3;
  RigCalibrator strict(config.scene.board, solver, ids_of(cameras));
  add_sequence_views(reader, views, strict);
  EXPECT_FACESTREAM_ERROR(strict.calibrate(), ErrorCode::kDetection, "cam1: the board");
}

TEST(RigCalibrator, RecoversTheCharucoRig) {
  // 30 views: a 7x5 ChArUco board has 24 corners to the chessboard's 40, so
  // it takes more views for the same principal point (20 views: cx 1.4 px
  // off, rotation 0.16°; 30 views: 0.9 px, 0.10°).
  const BoardRigConfig config = board_config(CalibrationBoard::Type::kCharuco, 30);
  const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
  const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, config.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, config.scene, config.rig.noise);
  RigCalibrator calibrator(config.scene.board, solver_config(), ids_of(cameras));
  for (std::size_t v = 0; v < poses.size(); ++v) {
    std::vector<cv::Mat> images{renderer.render(0, poses[v], v), renderer.render(1, poses[v], v)};
    // Every third view, cam1 sees only the right 75 % of its image (an
    // occluder on the left): ChArUco views may be partial, and the stereo
    // solve uses the corners both cameras found.
    if (v % 3 == 0) images[1].colRange(0, 160).setTo(cv::Scalar::all(config.scene.background_level));
    calibrator.add_view(images, fmt::format("view {}", v));
  }
  const RigCalibration rig = calibrator.calibrate();
  std::size_t partial = 0;
  for (const CalibrationViewError& e : rig.cameras[1].views) partial += e.corners < 24;
  EXPECT_GE(partial, 3u);
  expect_matches_truth(rig, cameras, "charuco");
}

// A ring of three cameras in which cam0 and cam2 never see the board in the
// same view (the first half of the views reach cam0 and cam1, the second
// cam1 and cam2): cam2's pose is solved against cam1 and composed, and still
// lands on the truth relative to cam0.
TEST(RigCalibrator, ChainsCamerasThatNeverSeeTheBoardWithCameraZero) {
  BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard, 22);
  config.rig.cameras.layout = RigConfig::Cameras::Layout::kRing;
  config.rig.cameras.count = 3;
  config.rig.cameras.ring_span_deg = 50;
  const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
  const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, config.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, config.scene, config.rig.noise);
  RigCalibrator calibrator(config.scene.board, solver_config(), ids_of(cameras));
  std::vector<std::vector<cv::Mat>> images(poses.size(), std::vector<cv::Mat>(3));
  for (std::size_t v = 0; v < poses.size(); ++v) {
    for (std::size_t c = 0; c < 3; ++c)
      if (v < 11 ? c != 2 : c != 0) images[v][c] = renderer.render(c, poses[v], v);
    calibrator.add_view(images[v], fmt::format("view {}", v));
  }
  const RigCalibration rig = calibrator.calibrate();
  EXPECT_EQ(rig.cameras[1].stereo_reference, "cam0");
  EXPECT_EQ(rig.cameras[2].stereo_reference, "cam1");
  EXPECT_EQ(rig.cameras[2].stereo_views, 11u);
  // cam2's pose composes two pair solves of 11 views each, 465 mm from cam0:
  // measured 1.03 mm (0.22 % of the distance) and 0.09°; allowed 0.5 %.
  expect_matches_truth(rig, cameras, "ring", 0.005);

  // Without the middle camera the ends share nothing: the error says so.
  RigCalibrator ends(config.scene.board, solver_config(), {"cam0", "cam2"});
  for (std::size_t v = 0; v < poses.size(); ++v) ends.add_view(std::vector<cv::Mat>{images[v][0], images[v][2]}, "view");
  EXPECT_FACESTREAM_ERROR(ends.calibrate(), ErrorCode::kDetection,
                          "cam2 kept the board in at most 0 views together with an already calibrated camera (cam0)");
}

TEST(RigCalibrator, BoardNeverFoundNamesTheCamera) {
  const BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard, 1);
  RigCalibrator calibrator(config.scene.board, solver_config(), {"cam0", "cam1"});
  const cv::Mat blank(480, 640, CV_8UC3, cv::Scalar(110, 110, 110));
  for (int v = 0; v < 12; ++v) EXPECT_EQ(calibrator.add_view(std::vector<cv::Mat>{blank, blank}, "blank"), 0u);
  EXPECT_FACESTREAM_ERROR(calibrator.calibrate(), ErrorCode::kDetection,
                          "cam0: the board (chessboard 9x6 squares of 20 mm) was not found in any of the 12 views");
}

TEST(RigCalibrator, TooFewViewsIsAnError) {
  const BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard, 4);
  const std::vector<PinholeCamera> cameras = rig_cameras(config.rig);
  const std::vector<BoardPose> poses = board_trajectory(cameras, config.scene, config.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, config.scene, config.rig.noise);
  RigCalibrator calibrator(config.scene.board, solver_config(), ids_of(cameras));
  for (std::size_t v = 0; v < poses.size(); ++v)
    calibrator.add_view(std::vector<cv::Mat>{renderer.render(0, poses[v], v), cv::Mat()}, "view");
  // cam0 saw all four, below min_views = 10; cam1 delivered nothing, but cam0 fails first.
  EXPECT_FACESTREAM_ERROR(calibrator.calibrate(), ErrorCode::kDetection, "cam0: the board (chessboard 9x6 squares of 20 mm) was found in 4 of 4 views, calibrate.min_views is 10");
}

TEST(RigCalibrator, ImageSizeChangingWithinACameraIsAFormatError) {
  const BoardRigConfig config = board_config(CalibrationBoard::Type::kChessboard, 1);
  RigCalibrator calibrator(config.scene.board, solver_config(), {"cam0"});
  calibrator.add_view(std::vector<cv::Mat>{cv::Mat(480, 640, CV_8UC1, cv::Scalar(0))}, "frame 0");
  EXPECT_FACESTREAM_ERROR(calibrator.add_view(std::vector<cv::Mat>{cv::Mat(240, 320, CV_8UC1, cv::Scalar(0))}, "frame 1"),
                          ErrorCode::kFormat, "cam0: frame 1: image is 320x240, the camera's earlier views are 640x480");
  EXPECT_THROW(calibrator.add_view(std::vector<cv::Mat>{}, "frame 2"), std::invalid_argument);
}

TEST(CalibrationBoard, BadBoardConfigsNameTheKey) {
  const auto parse = [](const char* yaml) { return CalibrationBoard::from_config(ConfigNode::parse(yaml, "board.yaml")); };
  EXPECT_FACESTREAM_ERROR(parse("type: circles\n"), ErrorCode::kConfig, "type: unknown value 'circles' (accepted: chessboard, charuco)");
  EXPECT_FACESTREAM_ERROR(parse("type: charuco\ndictionary: DICT_9X9_1\n"), ErrorCode::kConfig, "unknown dictionary 'DICT_9X9_1'");
  EXPECT_FACESTREAM_ERROR(parse("type: charuco\nsquares_x: 20\nsquares_y: 20\ndictionary: DICT_4X4_50\n"), ErrorCode::kConfig,
                          "DICT_4X4_50 holds 50 markers, a 20x20 ChArUco board needs 200");
  EXPECT_FACESTREAM_ERROR(parse("type: charuco\nsquare_size_m: 0.02\nmarker_size_m: 0.03\n"), ErrorCode::kConfig, "marker_size_m: must be in (0, square_size_m");
  EXPECT_FACESTREAM_ERROR(parse("squares_x: 7\nsquares_y: 7\n"), ErrorCode::kConfig, "squares_x != squares_y");
  EXPECT_FACESTREAM_ERROR(parse("type: chessboard\nmarker_size_m: 0.01\n"), ErrorCode::kConfig, "only a charuco board has markers");
  EXPECT_EQ(parse("type: charuco\nsquares_x: 7\nsquares_y: 5\n").corner_count(), 24u);
}

}  // namespace
}  // namespace facestream
