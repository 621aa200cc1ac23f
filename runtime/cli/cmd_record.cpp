// `facestream record CONFIG --out DIR [--duration S] [--frames N] [--force]`:
// records live V4L2 cameras into the sequence format (replay/FORMAT.md) with
// LiveRecorder (facestream/capture/live_recorder.h). CONFIG is a capture config:
// its `capture:` block lists the cameras (configs/capture.yaml), an optional
// `record:` block holds the recorder's settings (configs/record.yaml shows
// every key). The granted modes are logged before recording starts, state
// changes while recording, per-camera figures at the end. Ctrl-C (SIGINT) or
// SIGTERM stops cleanly: the files are closed properly, nothing is lost.
// `facestream replay DIR` inspects the result. A `network:` block in place
// of `capture:` (the keys of pipeline.source.network) records network
// cameras instead, each frame with its capture time on this host's clock.
#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "commands.h"
#include "facestream/capture/capture_config.h"
#include "facestream/capture/device_report.h"
#include "facestream/capture/live_recorder.h"
#include "facestream/core/config.h"
#include "facestream/core/clock.h"
#include "facestream/core/error.h"
#include "facestream/network/rtp_camera.h"
#include "facestream/replay/sequence_recorder.h"
#include "stop_signals.h"

namespace facestream::cli {
namespace {

using namespace facestream::capture;

struct RecordOptions {
  std::filesystem::path config;
  std::filesystem::path out;
  double duration_s = 0;
  std::uint64_t frames = 0;
  bool force = false;
};

// Refuses to mix a new recording into an existing one: a non-empty DIR is an
// error unless --force, which removes it first.
void prepare_output(const std::filesystem::path& out, bool force) {
  std::error_code ec;
  if (!std::filesystem::exists(out, ec)) return;
  if (!std::filesystem::is_directory(out, ec)) fail(ErrorCode::kInput, "--out {}: exists and is not a directory", out.string());
  if (std::filesystem::is_empty(out, ec)) return;
  if (!force)
    fail(ErrorCode::kInput, "--out {}: the directory is not empty (a recording is never mixed into another; "
                            "use --force to replace it)", out.string());
  // --force replaces a recording, never an arbitrary directory.
  if (!std::filesystem::exists(out / "sequence.yaml", ec))
    fail(ErrorCode::kInput, "--out {}: --force replaces only a recorded sequence, and this directory has no "
                            "sequence.yaml", out.string());
}

void log_summary(const RecordingSummary& s) {
  spdlog::info("record: {:.2f} s into {}{}", s.seconds, s.directory.string(), s.stopped_by_flag ? " (interrupted)" : "");
  for (const CameraRecording& c : s.cameras) {
    if (!c.sequence_camera) {
      spdlog::warn("record:   {} ({}) not recorded: {}", c.id, c.device, c.open_error);
      continue;
    }
    const CaptureDrops& d = c.capture.drops;
    const CaptureFaults& f = c.capture.faults;
    spdlog::info("record:   {}: {} frames written of {} delivered; camera drops: {} error-flag, {} sequence-gap, "
                 "{} short; recorder drops: {} queue-full, {} time-not-increasing, {} format-changed, {} corrupt, {} write-error "
                 "(queue high water {} frames)",
                 c.id, c.recorder.frames_written, c.frames_delivered, d.error_flag, d.sequence_gap, d.short_buffer,
                 c.recorder.dropped_queue_full, c.recorder.dropped_not_increasing, c.dropped_format_changed,
                 c.recorder.dropped_rejected, c.recorder.dropped_after_write_error, c.recorder.queue_high_water);
    spdlog::info("record:   {}: {} frames flagged gap, {} flagged device error; faults {} (ENODEV {}, EIO {}, poll {}, "
                 "ioctl {}, stall {}); {} reconnects, {} failed reopens, {} state changes; outages {} (longest {:.0f} ms, "
                 "total {:.0f} ms); ended {}",
                 c.id, c.recorder.gaps_flagged, c.recorder.device_errors_flagged, f.total(), f.no_device, f.io_error,
                 f.poll_error, f.ioctl_error, f.stall, c.capture.reconnects, c.capture.reopen_failures,
                 c.state_changes.size(), c.outages, c.longest_outage_ms, c.total_outage_ms, to_string(c.capture.state));
  }
}

/// Network cameras (a `network:` block in place of `capture:`, the keys of
/// pipeline.source.network): each frame written losslessly (bgr24) with its
/// capture time on this host's clock, so the recording replays with the
/// times it was captured at.
void record_network(const RecordOptions& o, const ConfigNode& root) {
  const network::ReceiveConfig net = network::ReceiveConfig::from_config(root.child("network"));
  RecordConfig config;
  if (const auto record = root.optional_child("record")) config = read_record_config(*record);
  root.reject_unknown_keys();
  std::optional<SequenceDescription> calibration;
  if (!config.calibration.empty()) calibration = load_sequence_description(config.calibration);
  SequenceDescription d;
  d.source = fmt::format("facestream record {} (network cameras)", o.config.string());
  for (const network::RemoteCamera& c : net.cameras) {
    SequenceCamera cam;
    cam.fps = c.format.fps;
    cam.video_file = c.id + ".mkv";
    cam.timestamps_file = c.id + ".timestamps.csv";
    if (calibration) {
      const auto k = calibration->find_camera(c.id);
      if (!k) fail(ErrorCode::kConfig, "{}: no camera '{}' (network.cameras lists it)", config.calibration.string(), c.id);
      cam.camera = calibration->cameras[*k].camera;
    } else {
      cam.camera.id = c.id;
      cam.camera.width = c.format.width_px;
      cam.camera.height = c.format.height_px;
      cam.camera.fx = cam.camera.fy =
          0.5 * cam.camera.height / std::tan(0.5 * config.nominal_fov_y_deg * 3.14159265358979323846 / 180.0);
      cam.camera.cx = 0.5 * (cam.camera.width - 1);
      cam.camera.cy = 0.5 * (cam.camera.height - 1);
    }
    d.cameras.push_back(std::move(cam));
  }
  if (o.force) std::filesystem::remove_all(o.out);
  SequenceWriter::Config writer;
  writer.flush_interval_ms = config.flush_interval_ms;
  writer.encoder_threads = config.encoder_threads;
  SequenceRecorder::Config rc;
  rc.queue_frames = config.queue_frames;
  SequenceRecorder recorder(o.out, d, writer, rc);
  std::vector<std::atomic<std::uint64_t>> submitted(net.cameras.size());
  network::RtpCameraReceiver receiver(net, [&](network::ReceivedFrame&& f) {
    if (o.frames > 0 && submitted[f.camera] >= o.frames) return;
    ++submitted[f.camera];
    RecorderFrame frame;
    frame.camera = f.camera;
    frame.capture_time_ns = f.capture_ns;
    frame.device_sequence = f.frame_index;
    frame.image = std::move(f.image);
    recorder.submit(std::move(frame));
  });
  const ScopedStopSignals signals;
  spdlog::info("record: {} network camera(s) into {}; Ctrl-C stops", net.cameras.size(), o.out.string());
  const std::int64_t start = monotonic_now_ns();
  const auto done = [&] {
    if (o.duration_s > 0 && static_cast<double>(monotonic_now_ns() - start) > o.duration_s * 1e9) return true;
    if (o.frames == 0) return false;
    for (const auto& n : submitted)
      if (n < o.frames) return false;
    return true;
  };
  while (!signals.stop_requested() && !done()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  for (std::size_t c = 0; c < net.cameras.size(); ++c) {
    const network::ReceiverStats st = receiver.stats(c);
    spdlog::info("record:   {}: {} frames received, {} network_lost, {} unsynced, {} undecodable", net.cameras[c].id,
                 st.frames, st.network_lost, st.unsynced, st.undecodable);
  }
  recorder.close();
  for (std::size_t c = 0; c < net.cameras.size(); ++c)
    spdlog::info("record:   {}: {} frames written, {} dropped (writer behind: record.queue_frames)", net.cameras[c].id,
                 recorder.stats(c).frames_written, recorder.stats(c).dropped_queue_full);
}

void run_record(const RecordOptions& o) {
  if (o.duration_s < 0) fail(ErrorCode::kInput, "--duration must be >= 0 seconds, got {}", o.duration_s);
  prepare_output(o.out, o.force);
  const ConfigNode root = ConfigNode::load_file(o.config);
  if (root.has("network")) return record_network(o, root);
  std::vector<V4l2Camera::Config> cameras = read_capture_config(root.child("capture"));
  RecordConfig config;
  if (const auto record = root.optional_child("record")) config = read_record_config(*record);
  root.reject_unknown_keys();

  LiveRecorder recorder(std::move(cameras), config);
  for (const CameraRecording& c : recorder.open()) {
    if (c.granted)
      spdlog::info("record: {} granted {}", c.id, granted_report(*c.granted));
    else
      spdlog::warn("record: {} left out (record.camera_open_failure: skip): {}", c.id, c.open_error);
  }
  if (o.force) {
    std::error_code ec;
    std::filesystem::remove_all(o.out, ec);
    if (ec) fail(ErrorCode::kIo, "--force: cannot remove {}: {}", o.out.string(), ec.message());
  }

  LiveRecorder::Options options;
  options.duration_s = o.duration_s;
  options.frames = o.frames;
  options.source = fmt::format("facestream record {}", o.config.string());
  options.on_state_change = [](const std::string& id, const CameraStateChange& change) {
    if (change.to == CaptureState::kRunning)
      spdlog::info("record: {}: {} -> running (reconnected)", id, to_string(change.from));
    else
      spdlog::warn("record: {}: {} -> {}{}{}", id, to_string(change.from), to_string(change.to),
                   change.reason.empty() ? "" : ": ", change.reason);
  };
  const ScopedStopSignals signals;
  options.stop = &signals.flag();
  spdlog::info("record: recording into {}{}{}; Ctrl-C stops", o.out.string(),
               o.duration_s > 0 ? fmt::format(" for {} s", o.duration_s) : "",
               o.frames > 0 ? fmt::format(" ({} frames per camera at most)", o.frames) : "");
  const RecordingSummary summary = recorder.record(o.out, options);
  log_summary(summary);
}

}  // namespace

void add_record_command(CLI::App& app, const GlobalOptions& /*global*/) {
  auto o = std::make_shared<RecordOptions>();
  CLI::App* cmd = app.add_subcommand("record", "Record live V4L2 cameras into a sequence (replay/FORMAT.md)");
  cmd->add_option("CONFIG", o->config, "Capture config: capture: cameras, optional record: block (configs/record.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", o->out, "Sequence directory to create (must not exist or be empty)")->required();
  cmd->add_option("--duration", o->duration_s, "Stop after this many seconds (default: until Ctrl-C)");
  cmd->add_option("--frames", o->frames, "Stop each camera after N delivered frames");
  cmd->add_flag("--force", o->force, "Replace an earlier recording (a directory with sequence.yaml) at --out");
  cmd->callback([o] { run_record(*o); });
}

}  // namespace facestream::cli
