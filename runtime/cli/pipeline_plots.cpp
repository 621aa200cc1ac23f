#include "pipeline_plots.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <numeric>

#include <fmt/format.h>

#include "facestream/core/error.h"

namespace facestream::cli {

namespace {

// A series of `run` in `style`, coloured by the run's variant.
PlotSeries run_series(const PipelinePlotRun& run, PlotStyle style) {
  return {run.label, {}, {}, style, run.variant.empty() ? run.label : run.variant, run.shade};
}

// The stages some run reported: in graph order, then any others by name.
std::vector<std::string> stage_order(const std::vector<PipelinePlotRun>& runs) {
  const std::vector<std::string> graph_order{"sync", "track", "head", "weights", "render", "sink", "resample"};
  const auto reported = [&](const std::string& name) {
    return std::any_of(runs.begin(), runs.end(), [&](const PipelinePlotRun& r) { return r.stages.count(name) > 0; });
  };
  std::vector<std::string> order;
  for (const std::string& name : graph_order)
    if (reported(name)) order.push_back(name);
  for (const PipelinePlotRun& r : runs)
    for (const auto& [name, summary] : r.stages)
      if (std::find(order.begin(), order.end(), name) == order.end()) order.push_back(name);
  return order;
}

// The indices of `frames` in ascending frame order (traces arrive in
// completion order, which the graph's in-flight sets may permute).
std::vector<std::size_t> frame_order(const std::vector<double>& frames) {
  std::vector<std::size_t> order(frames.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return frames[a] < frames[b]; });
  return order;
}

// One row per fitted frame, in frame order: the frame, then each shape's
// fitted and true weight. The PNG shows the traces to a person; this file
// gives them to a script (a per-shape gain, a lag, a threshold).
void write_expression_traces_csv(const AccuracyTraces& traces, const std::vector<std::size_t>& order,
                                 const std::filesystem::path& path) {
  std::ofstream out(path);
  if (!out) fail(ErrorCode::kIo, "{}: cannot write the expression traces", path.string());
  out << "frame";
  for (const std::string& name : traces.names) out << ',' << name << "_fitted," << name << "_true";
  out << '\n';
  for (std::size_t i : order) {
    out << fmt::format("{}", traces.expression_frame[i]);
    for (std::size_t k = 0; k < traces.names.size(); ++k)
      out << fmt::format(",{:.5f},{:.5f}", traces.fitted[k][i], traces.truth[k][i]);
    out << '\n';
  }
  if (!out) fail(ErrorCode::kIo, "{}: writing the expression traces failed", path.string());
}

}  // namespace

PipelinePlotRun plot_run_from(std::string label, const PipelineMetrics& metrics, std::string variant, PlotShade shade) {
  PipelinePlotRun r;
  r.label = std::move(label);
  r.variant = std::move(variant);
  r.shade = shade;
  r.end_to_end = metrics.end_to_end_histogram();
  r.fps_over_time = metrics.fps_over_time();
  r.stages = metrics.stages();
  return r;
}

void write_pipeline_plots(const std::vector<PipelinePlotRun>& runs, const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  // The runs differ in length and range, so every legend sits beside the data.
  constexpr double kBinMs = 5.0;
  PlotSpec hist;
  hist.title = "End-to-end latency, arrival to render complete (5 ms bins, after warm-up)";
  hist.x_label = "end-to-end latency, ms";
  hist.y_label = "frames per 5 ms bin";
  hist.legend = LegendPlace::kBeside;
  for (const PipelinePlotRun& r : runs) {
    if (r.end_to_end.count() == 0) continue;
    const double top = r.end_to_end.summary().max_ms;
    const int bins = std::max(1, static_cast<int>(std::ceil(top / kBinMs)));
    PlotSeries s = run_series(r, PlotStyle::kSteps);
    std::vector<double> counts(static_cast<std::size_t>(bins) + 1, 0.0);
    r.end_to_end.for_each_bucket([&](double v, std::uint64_t n) {
      counts[static_cast<std::size_t>(std::clamp(static_cast<int>(v / kBinMs), 0, bins))] += static_cast<double>(n);
    });
    for (int b = 0; b <= bins; ++b) {
      s.x.push_back(kBinMs * b);
      s.y.push_back(counts[static_cast<std::size_t>(b)]);
    }
    hist.series.push_back(std::move(s));
  }
  if (!hist.series.empty()) write_plot_png(hist, dir / "latency_histogram.png");

  // Per-stage p50 as grouped bars: the stages are categories, not a scale.
  PlotSpec stages;
  stages.title = "Per-stage latency p50, one bar per run";
  stages.x_label = "pipeline stage, in graph order";
  stages.y_label = "p50 latency, ms (log scale)";
  // Log scale: stages span 0.01 ms (sync) to seconds (a background
  // re-sampling); on a linear axis the slowest one flattened every other bar.
  stages.log_y = true;
  stages.legend = LegendPlace::kBeside;
  stages.categories = stage_order(runs);
  for (const PipelinePlotRun& r : runs) {
    PlotSeries s = run_series(r, PlotStyle::kBars);
    for (const std::string& name : stages.categories) {
      const auto it = r.stages.find(name);
      s.y.push_back(it == r.stages.end() ? 0.0 : it->second.p50_ms);
    }
    stages.series.push_back(std::move(s));
  }
  if (!stages.series.empty() && !stages.categories.empty()) write_plot_png(stages, dir / "stage_breakdown.png");

  PlotSpec fps;
  fps.title = "Rendered frames per second over time";
  fps.x_label = "time since the run started, s";
  fps.y_label = "rendered frames per second, fps";
  fps.legend = LegendPlace::kBeside;
  for (const PipelinePlotRun& r : runs) {
    PlotSeries s = run_series(r, PlotStyle::kLinesPoints);
    for (std::size_t i = 0; i < r.fps_over_time.size(); ++i) {
      s.x.push_back(static_cast<double>(i));
      s.y.push_back(r.fps_over_time[i]);
    }
    if (!s.x.empty()) fps.series.push_back(std::move(s));
  }
  // From 0 fps and 0 s: a drop reads as a drop, and a run with one window
  // (a loaded machine) is one dot at 0 s rather than at the centre of a
  // made-up -1 … 1 s axis.
  double top_fps = 1.0, last_s = 1.0;
  for (const PlotSeries& s : fps.series) {
    for (const double y : s.y) top_fps = std::max(top_fps, y);
    last_s = std::max(last_s, s.x.back());
  }
  fps.x_range = std::pair{0.0, last_s};
  fps.y_range = std::pair{0.0, std::ceil(top_fps * 1.1)};
  if (!fps.series.empty()) write_plot_png(fps, dir / "fps_over_time.png");

  PlotSpec rss;
  rss.title = "Resident memory over time";
  rss.x_label = "time since the run started, s";
  rss.y_label = "resident set size, MiB";
  rss.legend = LegendPlace::kBeside;
  for (const PipelinePlotRun& r : runs) {
    if (r.rss_mib.empty()) continue;
    PlotSeries s = run_series(r, PlotStyle::kLines);
    for (const auto& [t, m] : r.rss_mib) {
      s.x.push_back(t);
      s.y.push_back(m);
    }
    rss.series.push_back(std::move(s));
  }
  if (!rss.series.empty()) write_plot_png(rss, dir / "rss_over_time.png");
}

void write_accuracy_plots(const AccuracyTraces& traces, const std::vector<ShapeError>& shapes,
                          const std::filesystem::path& dir) {
  std::filesystem::create_directories(dir);
  if (!traces.rotation_frame.empty()) {
    PlotSpec rot;
    rot.title = "Head-rotation error per frame, against the recording's true head pose";
    rot.x_label = "recording frame";
    rot.y_label = "head-rotation error, degrees";
    rot.legend = LegendPlace::kBeside;
    rot.width_px = 1200;
    rot.height_px = 450;
    PlotSeries err("rotation error", {}, {}, PlotStyle::kLinesPoints, "estimate");
    err.dash_type = 1;
    err.point_size = 0.5;
    for (std::size_t i : frame_order(traces.rotation_frame)) {
      err.x.push_back(traces.rotation_frame[i]);
      err.y.push_back(traces.rotation_error_deg[i]);
    }
    const double first = err.x.front(), last = err.x.back();
    rot.series.push_back(std::move(err));
    // The goals (issue 21: median ≤ 2°, max ≤ 8°) as flat lines, so a slip
    // reads as the trace crossing them.
    PlotSeries median_goal("goal: median 2 deg", {first, last}, {2.0, 2.0}, PlotStyle::kLines, "truth");
    median_goal.dash_type = 2;
    PlotSeries max_goal("goal: max 8 deg", {first, last}, {8.0, 8.0}, PlotStyle::kLines, "truth", PlotShade::kLight);
    max_goal.dash_type = 3;
    rot.series.push_back(std::move(median_goal));
    rot.series.push_back(std::move(max_goal));
    rot.y_range = std::pair{0.0, std::max(10.0, *std::max_element(traces.rotation_error_deg.begin(),
                                                                   traces.rotation_error_deg.end()) * 1.05)};
    write_plot_png(rot, dir / "head_rotation_error.png");
  }
  if (traces.expression_frame.empty()) return;
  const std::vector<std::size_t> order = frame_order(traces.expression_frame);
  write_expression_traces_csv(traces, order, dir / "expression_weights.csv");
  if (shapes.empty()) return;
  std::vector<PlotSpec> panels;
  for (const ShapeError& e : shapes) {
    const auto it = std::find(traces.names.begin(), traces.names.end(), e.name);
    if (it == traces.names.end()) continue;
    const auto k = static_cast<std::size_t>(it - traces.names.begin());
    PlotSpec panel;
    panel.title = e.pearson_r ? fmt::format("{}: error {:.2f}, r {:.2f}", e.name, e.mean_abs_error, *e.pearson_r)
                              : fmt::format("{}: error {:.2f}, r -", e.name, e.mean_abs_error);
    panel.x_label = "recording frame";
    panel.y_label = "weight";
    panel.y_range = std::pair{0.0, 1.0};  // one scale for every panel: a small weight looks small
    panel.legend = LegendPlace::kAbove;    // a weight may be anywhere in 0..1: no corner is free
    // The same two colours in every panel: true first, fitted second.
    PlotSeries truth("true", {}, {}, PlotStyle::kLines, "truth");
    truth.dash_type = 2;
    PlotSeries fitted("fitted", {}, {}, PlotStyle::kLines, "estimate");
    fitted.dash_type = 1;
    for (std::size_t i : order) {
      truth.x.push_back(traces.expression_frame[i]);
      truth.y.push_back(traces.truth[k][i]);
      fitted.x.push_back(traces.expression_frame[i]);
      fitted.y.push_back(traces.fitted[k][i]);
    }
    panel.series.push_back(std::move(truth));
    panel.series.push_back(std::move(fitted));
    panels.push_back(std::move(panel));
  }
  if (panels.empty()) return;
  const int columns = panels.size() > 4 ? 5 : static_cast<int>(panels.size());
  const int rows = (static_cast<int>(panels.size()) + columns - 1) / columns;
  write_plot_grid_png(panels, columns, 380 * columns, 300 * rows, dir / "expression_weights.png");
}

}  // namespace facestream::cli
