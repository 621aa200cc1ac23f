// PNG plots of streaming-pipeline runs, shared by `facestream run --plot`
// and `facestream bench pipeline --plot`: end-to-end latency histogram,
// per-stage p50 breakdown, fps over time, and resident memory over time.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "facestream/runtime/metrics.h"

namespace facestream::cli {

/// What one run contributes to the plots.
struct PipelinePlotRun {
  std::string label;
  LatencyHistogram end_to_end;                       ///< after warm-up
  std::vector<double> fps_over_time;                 ///< one value per second
  std::map<std::string, LatencySummary> stages;
  std::vector<std::pair<double, double>> rss_mib;    ///< (seconds, MiB); empty: not plotted
};

/// The run as the plots need it.
PipelinePlotRun plot_run_from(std::string label, const PipelineMetrics& metrics);

/// Writes latency_histogram.png, stage_breakdown.png, fps_over_time.png and
/// (if any run has samples) rss_over_time.png into `dir` (created).
/// Throws Error(kIo) as write_plot_png.
void write_pipeline_plots(const std::vector<PipelinePlotRun>& runs, const std::filesystem::path& dir);

}  // namespace facestream::cli
