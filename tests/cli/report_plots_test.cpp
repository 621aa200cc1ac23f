// Every kind of plot the project writes, drawn from small made-up results
// through the same functions the commands call: the CED of `aam eval`, fps
// against splat count of `bench render`, and the four plots of
// `bench pipeline` / `run --plot` (latency histogram, stage-breakdown bars,
// fps and RSS over time), and the accuracy traces of `run --plot` (head
// rotation error, expression weights as small multiples, and as CSV). The PNGs stay in build/tests/cli/plots/ so that a
// person can open them after a test run.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "bench_render_plot.h"
#include "facestream/aam/aam_eval.h"
#include "pipeline_plots.h"

namespace facestream {
namespace {

// build/tests/cli/plots/<name>, its folder created.
std::filesystem::path plot_path(const std::string& name) {
  const std::filesystem::path dir = FACESTREAM_TEST_PLOT_DIR;
  std::filesystem::create_directories(dir);
  return dir / name;
}

struct PngSize {
  int width = 0, height = 0;
};

// Width and height from the PNG's IHDR chunk; {0, 0} if `file` is no PNG.
PngSize png_size(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  unsigned char h[24] = {};
  in.read(reinterpret_cast<char*>(h), 24);
  if (!in || h[1] != 'P' || h[2] != 'N' || h[3] != 'G') return {};
  const auto be32 = [&](int o) { return (h[o] << 24) | (h[o + 1] << 16) | (h[o + 2] << 8) | h[o + 3]; };
  return {be32(16), be32(20)};
}

// `n` sorted NMEs spread around `median` (a deterministic stand-in for a fold's fits).
std::vector<double> ced_steps(double median, std::size_t n) {
  std::vector<double> v;
  for (std::size_t i = 0; i < n; ++i) v.push_back(median * std::exp(1.2 * ((i + 0.5) / n - 0.5)));
  return v;
}

TEST(ReportPlots, AamEvalCedHasEveryMethodInEverySubset) {
  AamEvalReport report;
  report.config.ced_max_nme = 0.1f;
  const std::map<std::string, double> medians{
      {"intensity", 0.045}, {"dog", 0.032}, {"canny", 0.036}, {"igo", 0.034}, {"opencv_facemark_aam", 0.05}};
  for (const auto& [name, median] : medians) {
    AamMethodResult m;
    m.name = name;
    m.welllit_metrics.ced_nme = ced_steps(median, 40);
    m.spotlight_metrics.ced_nme = ced_steps(1.4 * median, 20);
    m.rotated_metrics.ced_nme = ced_steps(1.6 * median, 20);
    report.methods.push_back(m);
  }
  const auto png = plot_path("aam_eval_ced.png");
  write_eval_ced_plot(report, png);
  // One panel per subset, the five methods in each, and the legend: 2 x 2.
  EXPECT_EQ(png_size(png).width, 2 * 640);
  EXPECT_EQ(png_size(png).height, 2 * 480);
}

TEST(ReportPlots, BenchRenderFpsAgainstSplatCount) {
  const std::vector<double> counts{125e3, 250e3, 500e3, 1004e3};
  std::map<std::string, std::vector<double>> fps;
  for (double c : counts) {
    fps["splat"].push_back(1000.0 / (2.0 + c * 40e-6));
    fps["points"].push_back(1000.0 / (0.5 + c * 4e-6));
    fps["compute"].push_back(1000.0 / (0.8 + c * 2e-6));
  }
  const auto png = plot_path("bench_render_fps.png");
  cli::write_render_fps_plot("facestream bench render: 1280x720 px, llvmpipe (test data)", counts, fps,
                             {52.0, 30.0, 16.0, 8.0}, png);
  EXPECT_GT(png_size(png).width, 960);
}

// Six bench runs (1, 2, 4 cameras, realtime and fast) and a soak.
std::vector<cli::PipelinePlotRun> pipeline_runs() {
  std::vector<cli::PipelinePlotRun> runs;
  for (int cams : {1, 2, 4})
    for (bool realtime : {true, false}) {
      cli::PipelinePlotRun r;
      r.label = std::to_string(cams) + " cam " + (realtime ? "realtime" : "fast");
      r.variant = std::to_string(cams) + " cam";
      r.shade = realtime ? PlotShade::kBase : PlotShade::kLight;
      const double load = cams * (realtime ? 1.0 : 1.6);
      for (int i = 0; i < 300; ++i)
        r.end_to_end.record_ns(static_cast<std::int64_t>((18.0 + 6.0 * load + 9.0 * std::sin(i * 0.7)) * 1e6));
      for (int s = 0; s < 10; ++s) r.fps_over_time.push_back((realtime ? 30.0 : 55.0 / cams) + std::sin(s + cams));
      const std::map<std::string, double> p50{{"sync", 0.2},   {"track", 6.0 * cams}, {"head", 0.8 * cams},
                                              {"weights", 1.5}, {"render", 4.0},       {"sink", 0.5},
                                              {"resample", 12.0}};
      for (const auto& [stage, ms] : p50) r.stages[stage] = {300, ms / 2, ms * load / cams, ms * 3, ms * 4, ms};
      runs.push_back(r);
    }
  cli::PipelinePlotRun soak = runs.front();
  soak.label = "soak 1 cam";
  soak.variant = "soak";
  soak.shade = PlotShade::kBase;
  soak.end_to_end = LatencyHistogram();
  for (int i = 0; i < 600; ++i) soak.end_to_end.record_ns(static_cast<std::int64_t>((22.0 + 4.0 * std::cos(i)) * 1e6));
  for (int t = 0; t < 60; ++t) soak.rss_mib.emplace_back(t * 10.0, 410.0 + 4.0 * std::log1p(t));
  runs.push_back(soak);
  return runs;
}

TEST(ReportPlots, BenchPipelineWritesFourPlotsWithLegendsBesideTheData) {
  const auto dir = plot_path("bench_pipeline");
  cli::write_pipeline_plots(pipeline_runs(), dir);
  for (const char* name : {"latency_histogram.png", "stage_breakdown.png", "fps_over_time.png", "rss_over_time.png"}) {
    const PngSize size = png_size(dir / name);
    // The legend beside the data widens the canvas rather than narrowing the data.
    EXPECT_GT(size.width, 960) << name;
    EXPECT_EQ(size.height, 600) << name;
  }
}

// A made-up 200-frame run: the rotation error spikes while the head turns
// (frames 80-120), and the fit follows jawOpen late and misses mouthSmile_L.
AccuracyTraces made_up_traces() {
  AccuracyTraces t;
  t.names = {"jawOpen", "mouthSmile_L", "eyeBlink_L"};
  t.fitted.assign(3, {});
  t.truth.assign(3, {});
  for (int f = 199; f >= 0; --f) {  // completion order need not be frame order
    t.rotation_frame.push_back(f);
    t.rotation_error_deg.push_back(1.5 + (f > 80 && f < 120 ? 20.0 * std::sin((f - 80) * 3.14159 / 40) : 0.0));
    t.expression_frame.push_back(f);
    const double jaw = 0.5 + 0.5 * std::sin(f / 15.0), smile = f > 100 ? 0.6 : 0.0, blink = (f % 50) < 4 ? 1.0 : 0.0;
    t.truth[0].push_back(jaw);
    t.fitted[0].push_back(0.8 * (0.5 + 0.5 * std::sin((f - 5) / 15.0)));
    t.truth[1].push_back(smile);
    t.fitted[1].push_back(0.05);
    t.truth[2].push_back(blink);
    t.fitted[2].push_back(0.7 * blink);
  }
  return t;
}

TEST(ReportPlots, AccuracyTracesWriteRotationAndOnePanelPerShape) {
  const auto dir = plot_path("accuracy");
  const AccuracyTraces t = made_up_traces();
  std::vector<ShapeError> shapes;
  for (std::size_t k = 0; k < t.names.size(); ++k)
    shapes.push_back({t.names[k], 0.1, 0.3, 1.0, pearson_r(t.fitted[k], t.truth[k])});
  shapes[1].pearson_r.reset();  // a constant estimate has no r: the title says so
  cli::write_accuracy_plots(t, shapes, dir);
  const PngSize rot = png_size(dir / "head_rotation_error.png");
  EXPECT_GT(rot.width, 1200);  // legend beside the data
  EXPECT_EQ(rot.height, 450);
  const PngSize weights = png_size(dir / "expression_weights.png");
  EXPECT_EQ(weights.width, 3 * 380);  // three shapes: one row of three panels
  EXPECT_EQ(weights.height, 300);
}

TEST(ReportPlots, AccuracyTracesWriteEveryShapesWeightsAsCsvInFrameOrder) {
  const auto dir = plot_path("accuracy_csv");
  const AccuracyTraces t = made_up_traces();  // frames arrive 199 ... 0
  cli::write_accuracy_plots(t, {}, dir);      // no panels asked for: the CSV still comes
  EXPECT_FALSE(std::filesystem::exists(dir / "expression_weights.png"));
  std::ifstream in(dir / "expression_weights.csv");
  ASSERT_TRUE(in) << "no expression_weights.csv";
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "frame,jawOpen_fitted,jawOpen_true,mouthSmile_L_fitted,mouthSmile_L_true,eyeBlink_L_fitted,eyeBlink_L_true");
  int rows = 0;
  while (std::getline(in, line)) {
    double frame = 0, jaw_fitted = 0, jaw_true = 0, smile_fitted = 0, smile_true = 0, blink_fitted = 0, blink_true = 0;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf,%lf", &frame, &jaw_fitted, &jaw_true, &smile_fitted,
                          &smile_true, &blink_fitted, &blink_true),
              7)
        << line;
    EXPECT_EQ(frame, rows) << "rows in frame order";
    EXPECT_NEAR(jaw_true, 0.5 + 0.5 * std::sin(rows / 15.0), 1e-5);
    EXPECT_NEAR(smile_fitted, 0.05, 1e-9);
    EXPECT_NEAR(blink_fitted, 0.7 * blink_true, 1e-5);
    ++rows;
  }
  EXPECT_EQ(rows, 200);
}

}  // namespace
}  // namespace facestream
