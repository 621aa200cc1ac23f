// `facestream replay DIR`: opens a recorded sequence, validates it, replays
// it through ReplaySource (realtime by default, --fast, --loop, --frames N)
// and prints per camera what was recorded, recovered and delivered.
#include <chrono>
#include <map>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "commands.h"
#include "facestream/core/error.h"
#include "facestream/replay/replay_source.h"
#include "facestream/replay/sequence_reader.h"

namespace facestream::cli {

namespace {

struct ReplayOptions {
  std::filesystem::path directory;
  bool fast = false;
  bool loop = false;
  std::uint64_t frames = 0;
  bool json = false;
};

void run_replay(const ReplayOptions& options) {
  const SequenceReader reader(options.directory);
  const SequenceDescription& description = reader.description();
  nlohmann::json report;
  report["directory"] = options.directory.string();
  report["source"] = description.source;
  for (std::size_t c = 0; c < reader.camera_count(); ++c) {
    const SequenceCamera& cam = description.cameras[c];
    const CameraRecovery& rec = reader.recovery(c);
    const TimestampStats ts = summarize_timestamps(reader.timestamps(c));
    nlohmann::json j;
    j["id"] = cam.camera.id;
    j["size"] = fmt::format("{}x{}", cam.camera.width, cam.camera.height);
    j["pixel_format"] = std::string(to_string(cam.pixel_format));
    j["fps_nominal"] = cam.fps;
    j["frames"] = rec.usable_frames;
    j["timestamp_records"] = rec.timestamp_records;
    j["video_packets"] = rec.video_packets;
    j["closed_cleanly"] = rec.closed_cleanly;
    j["recovered"] = rec.torn_timestamp_line || rec.torn_video_tail || !rec.closed_cleanly;
    j["duration_s"] = ts.duration_s;
    j["fps_measured"] = ts.mean_fps;
    j["period_ms"] = {{"mean", ts.period_mean_ms}, {"min", ts.period_min_ms}, {"max", ts.period_max_ms},
                      {"stddev", ts.period_stddev_ms}};
    j["sequence_gaps"] = ts.sequence_gaps;
    j["frames_lost"] = ts.frames_lost;
    j["stream_restarts"] = ts.stream_restarts;
    j["device_errors"] = ts.device_errors;
    report["cameras"].push_back(j);
    if (!rec.closed_cleanly || rec.torn_video_tail || rec.torn_timestamp_line)
      spdlog::warn("{}: recovered a cut recording: {} timestamp lines, {} video frames, serving {}{}{}",
                   cam.camera.id, rec.timestamp_records, rec.video_packets, rec.usable_frames,
                   rec.torn_timestamp_line ? "; torn last timestamp line dropped" : "",
                   rec.torn_video_tail ? "; video ends early" : "");
  }
  report["ground_truth_frames"] = reader.ground_truth().size();

  SteadyReplayClock clock;
  ReplaySource::Config config;
  config.mode = options.fast ? ReplayMode::kFast : ReplayMode::kRealtime;
  config.loop = options.loop ? ReplayLoop::kLoop : ReplayLoop::kOnce;
  config.frame_limit = options.frames;
  ReplaySource source(reader, clock, config);
  std::map<std::size_t, std::uint64_t> delivered;
  const auto start = std::chrono::steady_clock::now();
  while (const auto frame = source.next()) ++delivered[frame->camera];
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (std::size_t c = 0; c < reader.camera_count(); ++c) report["cameras"][c]["delivered"] = delivered[c];
  const ReplayStats& stats = source.stats();
  report["replay"] = {{"mode", options.fast ? "fast" : "realtime"},
                      {"loop", options.loop},
                      {"frames_limit", options.frames},
                      {"delivered", stats.delivered},
                      {"late", stats.late},
                      {"max_lateness_ms", static_cast<double>(stats.max_lateness_ns) * 1e-6},
                      {"loop_passes", stats.loop_passes},
                      {"wall_s", wall_s},
                      {"delivered_fps", wall_s > 0 ? static_cast<double>(stats.delivered) / wall_s : 0.0}};

  if (options.json) {
    fmt::print("{}\n", report.dump(2));
    return;
  }
  fmt::print("{} ({}), {} camera(s), {} ground-truth frames\n", options.directory.string(), description.source,
             reader.camera_count(), reader.ground_truth().size());
  for (const auto& j : report["cameras"]) {
    fmt::print("  {:<8} {} {:<5} {:>6} frames{}  {:.3f} s  {:.2f} fps  period {:.2f} ms (min {:.2f}, max {:.2f}, "
               "sd {:.3f})  gaps {} (lost {}, restarts {})  delivered {}\n",
               j["id"].get<std::string>(), j["size"].get<std::string>(), j["pixel_format"].get<std::string>(),
               j["frames"].get<std::uint64_t>(), j["recovered"].get<bool>() ? " (recovered)" : "",
               j["duration_s"].get<double>(), j["fps_measured"].get<double>(), j["period_ms"]["mean"].get<double>(),
               j["period_ms"]["min"].get<double>(), j["period_ms"]["max"].get<double>(),
               j["period_ms"]["stddev"].get<double>(), j["sequence_gaps"].get<std::uint64_t>(),
               j["frames_lost"].get<std::uint64_t>(), j["stream_restarts"].get<std::uint64_t>(),
               j["delivered"].get<std::uint64_t>());
  }
  fmt::print("  replay {}: {} frames in {:.3f} s ({:.1f} frames/s), {} late (max {:.2f} ms), {} loop passes\n",
             options.fast ? "fast" : "realtime", stats.delivered, wall_s,
             wall_s > 0 ? static_cast<double>(stats.delivered) / wall_s : 0.0, stats.late,
             static_cast<double>(stats.max_lateness_ns) * 1e-6, stats.loop_passes);
}

}  // namespace

void add_replay_command(CLI::App& app, const GlobalOptions& /*global*/) {
  CLI::App* cmd = app.add_subcommand(
      "replay", "Validate a recorded sequence, replay it as the cameras would deliver it, and print its statistics");
  auto options = std::make_shared<ReplayOptions>();
  cmd->add_option("DIR", options->directory, "Sequence directory (with sequence.yaml)")->required();
  cmd->add_flag("--fast", options->fast, "Deliver every frame as fast as possible instead of at the recorded pace");
  cmd->add_flag("--loop", options->loop, "Start again at the end (use with --frames)");
  cmd->add_option("--frames", options->frames, "Stop after N frames per camera (0 = all)");
  cmd->add_flag("--json", options->json, "Print one JSON object");
  cmd->callback([options] {
    if (options->loop && options->frames == 0)
      fail(ErrorCode::kInput, "--loop without --frames N would replay forever; give --frames");
    run_replay(*options);
  });
}

}  // namespace facestream::cli
