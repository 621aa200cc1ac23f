// `facestream run CONFIG [--realtime|--fast] [--loop] [--frames N] [--window]
// [--out FILE.mkv|DIR] [--metrics FILE.json] [--plot DIR] [--truth DIR]`: the streaming pipeline (runtime/graph,
// StreamingPipeline) from a recorded sequence or live V4L2 cameras to the
// splat renderer, with the rendered video, a window and the metrics as
// outputs. Ctrl-C stops it cleanly: the frames in flight finish, the video
// is closed and the metrics are written.
#include <atomic>
#include <cstdlib>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "cli_io.h"
#include "pipeline_plots.h"
#include "commands.h"
#include "facestream/core/data_root.h"
#include "facestream/core/error.h"
#include "stop_signals.h"
#include "facestream/core/progress.h"
#include "facestream/replay/sequence_reader.h"
#include "facestream/runtime/streaming_pipeline.h"
#include "facestream/runtime/tracking_accuracy.h"

namespace facestream::cli {
namespace {

struct RunOptions {
  std::filesystem::path config;
  bool realtime = false;
  bool fast = false;
  bool loop = false;
  std::uint64_t frames = 0;
  bool window = false;
  std::filesystem::path out;
  std::filesystem::path metrics;
  std::filesystem::path plot;
  std::filesystem::path truth;
};

void print_summary(const PipelineSummary& s, const PipelineMetrics& m) {
  const LatencySummary e2e = m.end_to_end();
  std::string per_cam;
  for (std::size_t c = 0; c < s.frames_per_camera.size(); ++c)
    per_cam += fmt::format("{}cam{} {} frames, {} tracked", c ? "; " : "", c, s.frames_per_camera[c], s.tracked_per_camera[c]);
  spdlog::info("run: {} sets in, {} rendered in {:.2f} s ({:.1f} fps); {}", s.sets_in, s.sets_done, s.seconds, m.fps(), per_cam);
  spdlog::info("run: end-to-end latency ms min {:.1f} p50 {:.1f} p99 {:.1f} max {:.1f}; {} re-samplings; peak RSS {:.0f} MiB",
               e2e.min_ms, e2e.p50_ms, e2e.p99_ms, e2e.max_ms, s.resample_updates, s.peak_rss_mib);
  for (const auto& [stage, l] : m.stages())
    spdlog::info("run:   {:<9} p50 {:7.2f} ms  p99 {:7.2f} ms  ({} samples)", stage, l.p50_ms, l.p99_ms, l.count);
  for (const auto& [reason, n] : m.drops()) spdlog::info("run:   dropped {} ({})", n, reason);
}

void run_pipeline(RunOptions o, const GlobalOptions& global, bool avatar) {
  if (o.realtime && o.fast) fail(ErrorCode::kInput, "--realtime and --fast exclude each other");
  PipelineConfig config = PipelineConfig::load(o.config);
  if (avatar) {
    if (!config.avatar.enabled)
      fail(ErrorCode::kConfig, "{}: pipeline.avatar.enabled is not true (use `facestream run` for the neutral model)", o.config.string());
    // Without a display the avatar goes to a video instead of a window.
    const bool display = std::getenv("DISPLAY") != nullptr && std::getenv("DISPLAY")[0] != '\0';
    if (!display) o.window = false;
    if (!display && o.out.empty()) {
      o.out = project_work_dir() / "out" / "avatar" / "avatar.mkv";
      spdlog::info("avatar: no display: writing the side-by-side video to {}", o.out.string());
    }
  }
  PipelineRunOptions run;
  if (o.realtime) run.realtime = true;
  if (o.fast) run.realtime = false;
  if (o.loop) run.loop = true;
  if (o.frames) run.frames = o.frames;
  if (o.loop && o.frames == 0 && config.source.frames == 0)
    spdlog::info("run: --loop without --frames: runs until Ctrl-C");
  run.window = o.window;
  run.video_out = o.out;
  // Accuracy against the recording's ground truth, when it has one.
  std::unique_ptr<SequenceReader> truth_reader;
  std::unique_ptr<TrackingAccuracy> accuracy;
  PipelineHooks hooks;
  if (!o.truth.empty()) {
    // Network cameras streaming a recording (`facestream send` replaying
    // it): their frames carry the recording's frame numbers.
    truth_reader = std::make_unique<SequenceReader>(o.truth);
    if (truth_reader->ground_truth().empty())
      fail(ErrorCode::kInput, "--truth {}: the recording has no ground truth", o.truth.string());
    if (config.source.kind == PipelineConfig::Source::Kind::kNetwork) {
      std::vector<std::string> ids;
      for (const auto& c : config.source.network.cameras) ids.push_back(c.id);
      require_same_cameras(*truth_reader, ids, "--truth " + o.truth.string());
    }
  } else if (config.source.kind == PipelineConfig::Source::Kind::kReplay) {
    truth_reader = std::make_unique<SequenceReader>(config.source.sequence);
    if (truth_reader->ground_truth().empty()) truth_reader.reset();
  }
  if (truth_reader) hooks.on_frame = [&accuracy](const PipelineFrame& f) { if (accuracy) accuracy->add(f); };
  std::unique_ptr<StreamingPipeline> pipeline;
  {
    ConsoleProgress bar;
    pipeline = std::make_unique<StreamingPipeline>(config, run, global.data_root(), hooks, bar.callback());
  }
  if (truth_reader) accuracy = std::make_unique<TrackingAccuracy>(*truth_reader, pipeline->expression_names());
  PipelineSummary summary;
  {
    const ScopedStopSignals signals;
    spdlog::info("run: {} camera(s) from {}; Ctrl-C stops", pipeline->camera_count(), o.config.string());
    summary = pipeline->run(&signals.flag());
    if (signals.stop_requested()) spdlog::info("run: interrupted, stopped cleanly");
  }
  print_summary(summary, pipeline->metrics());
  if (!o.out.empty()) spdlog::info("run: wrote {}", o.out.string());
  nlohmann::json report = pipeline->report();
  if (accuracy) {
    const AccuracySummary a = accuracy->summary();
    report["accuracy"] = accuracy->to_json();
    spdlog::info("run: against the ground truth: {} of {} views tracked, landmarks median {:.1f} px p95 {:.1f} px, "
                 "head rotation median {:.1f} deg max {:.1f} deg, head position median {:.1f} mm",
                 a.tracked_views, a.views, a.landmark_error_px_median, a.landmark_error_px_p95,
                 a.head_rotation_error_deg_median, a.head_rotation_error_deg_max, a.head_position_error_m_median * 1000.0);
    if (a.expression_frames > 0) {
      spdlog::info("run: expression weights, {} most active shapes: mean absolute error {:.3f}", a.most_active.size(),
                   a.most_active_mean_abs_error);
      for (const ShapeError& e : a.most_active)
        spdlog::info("run:   {:<18} error {:.3f}  (true mean {:.2f}, max {:.2f}), r {}", e.name, e.mean_abs_error, e.mean_true,
                     e.max_true, e.pearson_r ? fmt::format("{:.2f}", *e.pearson_r) : std::string("-"));
      if (a.neutral_max_off_weight)
        spdlog::info("run: {} neutral frames: largest weight on a shape that is off {:.3f}", a.neutral_frames,
                     *a.neutral_max_off_weight);
    }
  }
  if (!o.metrics.empty()) {
    write_json_report(o.metrics, report);
    spdlog::info("run: wrote {}", o.metrics.string());
  }
  if (!o.plot.empty()) {
    write_pipeline_plots({plot_run_from(o.config.stem().string(), pipeline->metrics())}, o.plot);
    if (accuracy) write_accuracy_plots(accuracy->traces(), accuracy->summary().most_active, o.plot);
    spdlog::info("run: plots in {}", o.plot.string());
  }
}

void add_pipeline_options(CLI::App* cmd, const std::shared_ptr<RunOptions>& o) {
  cmd->add_option("CONFIG", o->config, "Pipeline config (e.g. configs/demo.yaml)")->required()->check(CLI::ExistingFile);
  cmd->add_flag("--realtime", o->realtime, "Replay at the recorded pace (default of the shipped configs)");
  cmd->add_flag("--fast", o->fast, "Replay as fast as the graph takes frames (throughput)");
  cmd->add_flag("--loop", o->loop, "Replay: start again at the end");
  cmd->add_option("--frames", o->frames, "Stop after N frames per camera");
  cmd->add_flag("--window", o->window, "Show the render in a window (needs an X display)");
  cmd->add_option("--out", o->out, "Rendered video: FILE.mkv (Matroska) or a directory for PNG frames");
  cmd->add_option("--metrics", o->metrics, "Write the metrics JSON here");
  cmd->add_option("--truth", o->truth, "A recording whose ground truth the run is measured against (the accuracy block): "
                  "for network cameras streaming it (`facestream send` replaying it; same camera ids in the same order); "
                  "a replay source's own recording by default")->check(CLI::ExistingDirectory);
  cmd->add_option("--plot", o->plot, "Directory for PNG plots (latency histogram, stage breakdown, fps over time; on a recording with ground "
                  "truth also head-rotation error and expression weights per frame)");
}

}  // namespace

void add_run_command(CLI::App& app, const GlobalOptions& global) {
  CLI::App* cmd = app.add_subcommand("run", "Stream cameras or a recorded sequence through detection, AAM tracking, "
                                            "feature weights and spectral re-sampling to the splat renderer");
  auto o = std::make_shared<RunOptions>();
  add_pipeline_options(cmd, o);
  cmd->callback([o, &global] { run_pipeline(*o, global, false); });
}

void add_avatar_command(CLI::App& app, const GlobalOptions& global) {
  CLI::App* cmd = app.add_subcommand("avatar", "Live expression-driven avatar: the streaming pipeline with ICT expression "
                                               "weights fitted to the tracked landmarks (window, or video without a display)");
  auto o = std::make_shared<RunOptions>();
  add_pipeline_options(cmd, o);
  o->window = true;
  cmd->add_flag("!--no-window", o->window, "Do not open a window even with a display");
  cmd->callback([o, &global] { run_pipeline(*o, global, true); });
}

}  // namespace facestream::cli
