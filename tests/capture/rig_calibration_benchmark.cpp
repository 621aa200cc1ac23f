// Cost of rig calibration's parts on the virtual board (rig-2cam cameras,
// 640x480): rendering one view (4x4 supersampling), detecting a chessboard
// and a ChArUco board (with the corner refinement), and the whole solve
// (intrinsics of two cameras + stereo) over 20 views. Benchmarks report CPU
// time of the calling thread next to wall time: the renderer and add_view
// run in parallel (cv::parallel_for_), so on a loaded machine compare CPU.
#include <benchmark/benchmark.h>

#include <fmt/format.h>

#include "facestream/capture/rig_calibration.h"
#include "facestream/core/data_root.h"
#include "facestream/replay/calibration_board_renderer.h"
#include "facestream/replay/sequence_calibration.h"

namespace {

using namespace facestream;

BoardRigConfig config(CalibrationBoard::Type type, std::size_t views) {
  BoardRigConfig c = BoardRigConfig::load(project_config_dir() / "rig-calibration-board.yaml");
  c.scene.views = views;
  if (type == CalibrationBoard::Type::kCharuco) {
    c.scene.board.type = type;
    c.scene.board.squares_x = 7;
    c.scene.board.squares_y = 5;
    c.scene.board.square_size_m = 0.028;
    c.scene.board.marker_size_m = 0.0168;
  }
  return c;
}

void BM_RenderBoardView(benchmark::State& state) {
  BoardRigConfig c = config(CalibrationBoard::Type::kChessboard, 1);
  c.scene.supersampling = static_cast<int>(state.range(0));
  const auto cameras = rig_cameras(c.rig);
  const auto poses = board_trajectory(cameras, c.scene, c.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, c.scene, c.rig.noise);
  for (auto _ : state) benchmark::DoNotOptimize(renderer.render(0, poses[0], 1));
}
BENCHMARK(BM_RenderBoardView)->Arg(1)->Arg(4)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_DetectBoard(benchmark::State& state) {
  const auto type = state.range(0) == 0 ? CalibrationBoard::Type::kChessboard : CalibrationBoard::Type::kCharuco;
  const BoardRigConfig c = config(type, 4);
  const auto cameras = rig_cameras(c.rig);
  const auto poses = board_trajectory(cameras, c.scene, c.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, c.scene, c.rig.noise);
  std::vector<cv::Mat> images;
  for (std::size_t v = 0; v < poses.size(); ++v) images.push_back(renderer.render(0, poses[v], v));
  const BoardDetector detector(c.scene.board, CalibrateSettings::load(project_config_dir() / "calibrate.yaml").solver.detection);
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(detector.detect(images[i++ % images.size()]));
  state.SetLabel(c.scene.board.describe());
}
BENCHMARK(BM_DetectBoard)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_CalibrateStereo20Views(benchmark::State& state) {
  const BoardRigConfig c = config(CalibrationBoard::Type::kChessboard, 20);
  const auto cameras = rig_cameras(c.rig);
  const auto poses = board_trajectory(cameras, c.scene, c.rig.seed);
  const CalibrationBoardRenderer renderer(cameras, c.scene, c.rig.noise);
  RigCalibrator calibrator(c.scene.board, CalibrateSettings::load(project_config_dir() / "calibrate.yaml").solver,
                           {"cam0", "cam1"});
  for (std::size_t v = 0; v < poses.size(); ++v)
    calibrator.add_view(std::vector<cv::Mat>{renderer.render(0, poses[v], v), renderer.render(1, poses[v], v)},
                        fmt::format("view {}", v));
  for (auto _ : state) benchmark::DoNotOptimize(calibrator.calibrate());
}
BENCHMARK(BM_CalibrateStereo20Views)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
