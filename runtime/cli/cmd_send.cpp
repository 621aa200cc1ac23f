// `facestream send CONFIG`: the capture-host side of network cameras. Reads
// `send:` (configs/send.yaml shows every key) and publishes each camera as
// an RTP stream to the processing host, stamped on this host's clock, which
// it serves on clock_port (facestream/network/rtp_camera.h). The cameras are
// V4L2 devices (source.capture_config, the capture.yaml schema) or a
// recorded sequence replayed in its recorded rhythm (source.sequence), so a
// rig can be tested without cameras. Ctrl-C or SIGTERM stops it.
#include <algorithm>
#include <optional>
#include <thread>

#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "commands.h"
#include "facestream/capture/capture_config.h"
#include "facestream/capture/frame_decoder.h"
#include "facestream/capture/v4l2_camera.h"
#include "facestream/core/clock.h"
#include "facestream/core/config.h"
#include "facestream/core/error.h"
#include "facestream/network/rtp_camera.h"
#include "facestream/replay/replay_source.h"
#include "facestream/replay/sequence_reader.h"
#include "stop_signals.h"

namespace facestream::cli {
namespace {

using network::RtpCameraSender;
using network::SendConfig;
using network::StreamFormat;

/// CLOCK_MONOTONIC slowed down by `speed` ∈ (0, 1] from the moment it is
/// made: a replay paced on it runs at `speed` times the recorded rhythm.
/// Thread-safe (the replay's decoders read it).
class SlowedReplayClock final : public ReplayClock {
 public:
  explicit SlowedReplayClock(double speed) : speed_(speed), start_ns_(monotonic_now_ns()) {}
  std::int64_t now_ns() override {
    return start_ns_ + static_cast<std::int64_t>(static_cast<double>(monotonic_now_ns() - start_ns_) * speed_);
  }
  void sleep_until_ns(std::int64_t deadline_ns) override {
    const auto real = start_ns_ + static_cast<std::int64_t>(static_cast<double>(deadline_ns - start_ns_) / speed_);
    const std::int64_t wait = real - monotonic_now_ns();
    if (wait > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
  }

 private:
  double speed_;
  std::int64_t start_ns_;
};

/// A recording replayed as live cameras, in its recorded rhythm: a frame is
/// "captured" when the replay delivers it (stamped with that instant on this
/// host's clock), and one later than max_lateness_ms is skipped undecoded,
/// as a live camera overruns, so a slow host never sends old frames.
void send_sequence(const SendConfig& config, const std::atomic<bool>& stop) {
  SequenceReader reader(config.sequence);
  const std::vector<SequenceCamera>& cams = reader.description().cameras;
  // Sequence camera → this host's camera (RTP port), or none when not sent.
  std::vector<std::optional<std::size_t>> stream_of(cams.size());
  std::vector<StreamFormat> formats;
  const auto add = [&](std::size_t c) {
    stream_of[c] = formats.size();
    formats.push_back({config.encoding, cams[c].camera.width, cams[c].camera.height, cams[c].fps * config.speed});
  };
  if (config.cameras.empty()) {
    for (std::size_t c = 0; c < cams.size(); ++c) add(c);
  } else {
    for (const std::string& id : config.cameras) {
      const auto it = std::find_if(cams.begin(), cams.end(), [&](const SequenceCamera& c) { return c.camera.id == id; });
      if (it == cams.end())
        fail(ErrorCode::kConfig, "send.source.cameras: {} has no camera '{}'", config.sequence.string(), id);
      add(static_cast<std::size_t>(it - cams.begin()));
    }
  }
  RtpCameraSender sender(config, formats);
  SteadyReplayClock steady;
  SlowedReplayClock slowed(config.speed);
  const bool slow = config.speed != 1.0;
  ReplayClock& clock = slow ? static_cast<ReplayClock&>(slowed) : steady;
  ReplaySource::Config rc;
  rc.mode = ReplayMode::kRealtime;
  rc.loop = config.loop ? ReplayLoop::kLoop : ReplayLoop::kOnce;
  rc.frame_limit = config.frames;
  rc.stop = &stop;
  rc.skip_late_ns = static_cast<std::int64_t>(config.max_lateness_ms * 1e6);
  ReplaySource replay(reader, clock, rc);
  std::uint64_t sent = 0;
  while (!stop.load(std::memory_order_relaxed)) {
    std::optional<ReplayFrame> f = replay.next();
    if (!f) break;
    if (!stream_of[f->camera]) continue;
    cv::Mat bgr = f->image;
    if (bgr.channels() == 1) cv::cvtColor(f->image, bgr, cv::COLOR_GRAY2BGR);
    // Slowed, the replay's times run slow: the capture instant is the real one.
    sender.push(*stream_of[f->camera], bgr, sender.clock_at(slow ? monotonic_now_ns() : f->delivered_ns),
                {static_cast<std::uint32_t>(f->frame_index), static_cast<std::uint32_t>(f->loop_pass)});
    ++sent;
  }
  spdlog::info("send: {} frames sent from {} ({} skipped late)", sent, config.sequence.string(), replay.stats().skipped_late);
}

/// V4L2 cameras, one capture thread each, stamped with their driver
/// timestamps (CLOCK_MONOTONIC) on this host's clock.
void send_v4l2(const SendConfig& config, const std::atomic<bool>& stop) {
  const ConfigNode root = ConfigNode::load_file(config.capture_config);
  std::vector<capture::V4l2Camera::Config> cams = capture::read_capture_config(root.child("capture"));
  std::vector<StreamFormat> formats;
  for (const auto& c : cams)
    formats.push_back({config.encoding, static_cast<int>(c.width_px), static_cast<int>(c.height_px), c.fps});
  RtpCameraSender sender(config, formats);
  std::vector<std::thread> threads;
  for (std::size_t k = 0; k < cams.size(); ++k)
    threads.emplace_back([&, k] {
      capture::V4l2Camera camera(cams[k]);
      std::uint64_t n = 0;
      try {
        camera.start();
        while (!stop.load(std::memory_order_relaxed) && (config.frames == 0 || n < config.frames)) {
          std::optional<capture::CapturedFrame> f = camera.grab();
          if (!f) continue;
          try {
            sender.push(k, capture::decode_to_bgr(*f), sender.clock_at(f->capture_time_ns), {f->device_sequence, 0});
            ++n;
          } catch (const std::exception& e) {
            spdlog::warn("send: camera {}: frame {} not sent: {}", cams[k].id, f->seq, e.what());
          }
        }
      } catch (const std::exception& e) {
        spdlog::error("send: camera {}: {}", cams[k].id, e.what());
      }
      camera.stop();
      spdlog::info("send: camera {}: {} frames sent", cams[k].id, n);
    });
  for (std::thread& t : threads) t.join();
}

}  // namespace

void add_send_command(CLI::App& app, const GlobalOptions& global) {
  auto config = std::make_shared<std::filesystem::path>();
  CLI::App* cmd = app.add_subcommand("send", "Publish this host's cameras (or a replayed recording) as RTP streams");
  cmd->add_option("config", *config, "send config (configs/send.yaml)")->required()->check(CLI::ExistingFile);
  cmd->callback([config] {
    const SendConfig c = SendConfig::from_config(ConfigNode::load_file(*config));
    ScopedStopSignals signals;
    if (!c.sequence.empty())
      send_sequence(c, signals.flag());
    else
      send_v4l2(c, signals.flag());
  });
}

}  // namespace facestream::cli
