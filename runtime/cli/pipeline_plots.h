// PNG plots of streaming-pipeline runs, shared by `facestream run --plot`
// and `facestream bench pipeline --plot`: end-to-end latency histogram,
// per-stage p50 breakdown, fps over time, and resident memory over time.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "facestream/core/plot.h"
#include "facestream/runtime/metrics.h"
#include "facestream/runtime/tracking_accuracy.h"

namespace facestream::cli {

/// What one run contributes to the plots.
struct PipelinePlotRun {
  std::string label;                                 ///< legend entry: "2 cam fast"
  std::string variant;                               ///< palette key (variant_rgb): "2 cam"; empty: the label
  PlotShade shade = PlotShade::kBase;                ///< kLight for the fast (unpaced) replay of a variant
  LatencyHistogram end_to_end;                       ///< after warm-up
  std::vector<double> fps_over_time;                 ///< one value per second
  std::map<std::string, LatencySummary> stages;
  std::vector<std::pair<double, double>> rss_mib;    ///< (seconds, MiB); empty: not plotted
};

/// The run as the plots need it, coloured as `variant` in `shade`.
PipelinePlotRun plot_run_from(std::string label, const PipelineMetrics& metrics, std::string variant = {},
                              PlotShade shade = PlotShade::kBase);

/// Writes latency_histogram.png, stage_breakdown.png (grouped bars: one group
/// per stage, one bar per run), fps_over_time.png and (if any run has
/// samples) rss_over_time.png into `dir` (created).
/// Throws Error(kIo) as write_plot_png.
void write_pipeline_plots(const std::vector<PipelinePlotRun>& runs, const std::filesystem::path& dir);

/// Per-frame tracking traces against a recording's ground truth, written to
/// `dir` (created) so that a person sees where tracking slips:
/// - head_rotation_error.png: head-rotation error (degrees) per recording
///   frame, with the goals (median 2°, max 8°) as flat lines;
/// - expression_weights.png (when `traces` has fitted frames): small
///   multiples, one panel per shape of `shapes` (in that order, e.g.
///   AccuracySummary::most_active), true weight dashed, fitted solid, on one
///   weight scale [0, 1]; panel titles carry the shape's mean absolute
///   error and Pearson r;
/// - expression_weights.csv (when `traces` has fitted frames): one row per
///   fitted frame in frame order, `frame` then `<shape>_fitted,<shape>_true`
///   for every shape of `traces`.
/// Throws Error(kIo) as write_plot_png.
void write_accuracy_plots(const AccuracyTraces& traces, const std::vector<ShapeError>& shapes,
                          const std::filesystem::path& dir);

}  // namespace facestream::cli
