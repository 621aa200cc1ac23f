// `facestream bench network CONFIG`: network cameras against local ones,
// on one machine (configs/bench-network.yaml says what is measured). Each
// camera frame's latency is capture → delivered on this host's clock: for
// the network, the mapped capture instant to the receiver's hand-over
// (sender queue, payloading, veth, jitter buffer, depayloading, decoding);
// locally, a realtime replay's due time to its delivery (decoding, late
// frames). "Added" latency is the difference. Needs root (namespaces).
//
// The accuracy case (bench_network.accuracy) runs the tracking pipeline
// (its pipeline_config, e.g. the avatar's) on the recording replayed
// locally (realtime, or at speed < 1 fast over the same frames), and from a
// capture host (a real `facestream send` in a sender namespace, every
// camera, JPEG, at `speed`) with each of loss_percent dropped at random on
// the receiver's side of the wire (an
// nftables rule: this kernel has no sch_netem). Each run's `accuracy` block
// is against the recording's ground truth (network frames carry the
// recording's frame numbers), with the remote/local ratios and the drops by
// reason: under loss only network_lost should grow.
#include <algorithm>
#include <fstream>
#include <mutex>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "commands.h"
#include "facestream/core/clock.h"
#include "facestream/core/config.h"
#include "facestream/core/data_root.h"
#include "facestream/core/error.h"
#include "facestream/network/netns_lab.h"
#include "facestream/network/rtp_camera.h"
#include "facestream/replay/replay_source.h"
#include "facestream/replay/sequence_reader.h"
#include "facestream/runtime/pipeline_config.h"
#include "facestream/runtime/streaming_pipeline.h"
#include "facestream/runtime/tracking_accuracy.h"

namespace facestream::cli {
namespace {

using namespace facestream::network;

struct BenchNetworkConfig {
  std::filesystem::path sequence = "out/demo/sequence";
  std::vector<std::string> encodings{"jpeg", "raw"};
  double duration_s = 8, warmup_s = 2, jitter_latency_ms = 20;
  int jpeg_quality = 90;
  /// The four-camera case's senders resend lost packets (RTCP NACK, RFC 4588 RTX).
  bool retransmission = true;
  std::filesystem::path out = "out/bench/network.json";
  /// bench_network.accuracy: tracking on remote cameras against local.
  struct Accuracy {
    std::filesystem::path pipeline_config;  ///< "" = no accuracy case
    double duration_s = 20;                 ///< tracked per run, seconds (the senders' clock warm-up included)
    std::vector<double> loss_percent{0, 1}; ///< a remote run per value, [0, 100]
    /// The sender's replay speed, (0, 1] (send.source.speed). Below 1 the
    /// remote cameras run at fps × speed, slow enough for a loaded machine
    /// to track every frame that arrives, and the local run tracks every
    /// frame too (fast mode, the same frames), so the two differ by what
    /// the network does to the frames (JPEG, loss), not by the machine's
    /// load; 1: both in realtime, every drop of a busy machine included.
    double speed = 1.0;
    /// A remote run per loss_percent for each value: without and with retransmission.
    std::vector<bool> retransmission{false, true};
  } accuracy;

  static BenchNetworkConfig load(const std::filesystem::path& file) {
    const ConfigNode root = ConfigNode::load_file(file);
    const ConfigNode n = root.child("bench_network");
    BenchNetworkConfig c;
    n.read("sequence", c.sequence);
    n.read("encodings", c.encodings);
    for (const std::string& e : c.encodings)
      if (e != "jpeg" && e != "raw") n.fail("encodings", "unknown encoding '" + e + "' (accepted: jpeg, raw)");
    n.read_in_range("duration_s", c.duration_s, ValueRange::above(0));
    n.read_in_range("warmup_s", c.warmup_s, ValueRange::at_least(0));
    n.read_in_range("jitter_latency_ms", c.jitter_latency_ms, ValueRange::closed(0, 1000));
    n.read_in_range("jpeg_quality", c.jpeg_quality, ValueRange::closed(1, 100));
    n.read("retransmission", c.retransmission);
    n.read("out", c.out);
    if (n.has("accuracy")) {
      const ConfigNode a = n.child("accuracy");
      a.read("pipeline_config", c.accuracy.pipeline_config);
      a.read_in_range("duration_s", c.accuracy.duration_s, ValueRange::above(0));
      a.read("loss_percent", c.accuracy.loss_percent);
      a.read_in_range("speed", c.accuracy.speed, ValueRange::open_closed(0, 1));
      if (a.has("retransmission")) {
        std::vector<std::string> modes;
        a.read("retransmission", modes);
        c.accuracy.retransmission.clear();
        for (const std::string& m : modes) {
          if (m != "off" && m != "on") a.fail("retransmission", "unknown value '" + m + "' (accepted: off, on)");
          c.accuracy.retransmission.push_back(m == "on");
        }
      }
      for (double l : c.accuracy.loss_percent)
        if (!(l >= 0 && l <= 100)) a.fail("loss_percent", fmt::format("{} is outside [0, 100]", l));
    }
    root.reject_unknown_keys();
    c.sequence = resolve_project_path(c.sequence);
    c.out = resolve_project_path(c.out);
    if (!c.accuracy.pipeline_config.empty()) c.accuracy.pipeline_config = resolve_project_path(c.accuracy.pipeline_config);
    return c;
  }
};

/// Latencies (ms) and counts of one camera over the measured window.
struct CameraFigures {
  std::vector<double> latency_ms;
  std::uint64_t frames = 0;
};

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5))];
}

nlohmann::json summarise(const std::vector<CameraFigures>& cams, double seconds) {
  std::vector<double> all;
  double fps_min = 1e9, fps_sum = 0;
  for (const CameraFigures& c : cams) {
    all.insert(all.end(), c.latency_ms.begin(), c.latency_ms.end());
    const double fps = static_cast<double>(c.frames) / seconds;
    fps_min = std::min(fps_min, fps);
    fps_sum += fps;
  }
  return {{"fps_mean_per_camera", fps_sum / static_cast<double>(cams.size())},
          {"fps_min_camera", fps_min},
          {"latency_ms", {{"p50", percentile(all, 0.5)}, {"p99", percentile(all, 0.99)}, {"max", percentile(all, 1.0)}}}};
}

/// The sequence's cameras replayed locally, `copies` times over, realtime:
/// the local baseline.
nlohmann::json run_local(const BenchNetworkConfig& c, std::size_t copies) {
  std::vector<CameraFigures> cams;
  std::atomic<bool> stop{false};
  std::vector<std::thread> threads;
  std::vector<std::vector<CameraFigures>> per_copy(copies);
  const std::int64_t measure_from = monotonic_now_ns() + static_cast<std::int64_t>(c.warmup_s * 1e9);
  for (std::size_t k = 0; k < copies; ++k)
    threads.emplace_back([&, k] {
      SequenceReader reader(c.sequence);
      per_copy[k].resize(reader.camera_count());
      SteadyReplayClock clock;
      ReplaySource::Config rc;
      rc.loop = ReplayLoop::kLoop;
      rc.stop = &stop;
      rc.skip_late_ns = 66'000'000;  // as `send` and the pipeline's replay do
      ReplaySource replay(reader, clock, rc);
      // Due times as the replay paces them: from its first call.
      const std::int64_t start = clock.now_ns();
      std::optional<std::int64_t> first;
      while (auto f = replay.next()) {
        if (!first) first = f->capture_time_ns;
        const std::int64_t due = start + (f->capture_time_ns - *first);
        if (f->delivered_ns < measure_from) continue;
        per_copy[k][f->camera].latency_ms.push_back(static_cast<double>(f->delivered_ns - due) / 1e6);
        ++per_copy[k][f->camera].frames;
      }
    });
  std::this_thread::sleep_for(std::chrono::duration<double>(c.warmup_s + c.duration_s));
  stop = true;
  for (std::thread& t : threads) t.join();
  for (auto& v : per_copy) cams.insert(cams.end(), v.begin(), v.end());
  nlohmann::json j = summarise(cams, c.duration_s);
  j["cameras"] = cams.size();
  return j;
}

nlohmann::json run_remote(const BenchNetworkConfig& c, const std::string& encoding, NetnsLab& lab,
                          const std::filesystem::path& work) {
  const SequenceReader reader(c.sequence);
  const std::size_t per_host = reader.camera_count();
  ReceiveConfig rc;
  rc.jitter_latency_ms = c.jitter_latency_ms;
  rc.retransmission.enabled = c.retransmission;
  std::vector<std::filesystem::path> send_configs;
  for (std::size_t h = 0; h < 2; ++h) {
    const int first_port = 5000 + static_cast<int>(2 * per_host * h);
    for (std::size_t k = 0; k < per_host; ++k) {
      const SequenceCamera& sc = reader.description().cameras[k];
      rc.cameras.push_back({fmt::format("h{}.{}", h, sc.camera.id), first_port + 2 * static_cast<int>(k),
                            NetnsLab::sender_address(h), 5100,
                            {encoding == "raw" ? RtpEncoding::kRaw : RtpEncoding::kJpeg, sc.camera.width, sc.camera.height, sc.fps},
                            5200 + static_cast<int>(k)});
    }
    send_configs.push_back(work / fmt::format("send{}-{}.yaml", h, encoding));
    std::ofstream(send_configs.back()) << fmt::format(
        "send:\n  source:\n    sequence: {}\n    loop: true\n  receiver_host: {}\n  first_port: {}\n  clock_port: 5100\n"
        "  encoding: {}\n  jpeg_quality: {}\n  retransmission:\n    enabled: {}\n    first_feedback_port: 5200\n",
        c.sequence.string(), NetnsLab::receiver_address(h), first_port, encoding, c.jpeg_quality, c.retransmission);
  }
  std::vector<CameraFigures> cams(rc.cameras.size());
  std::mutex mutex;
  std::atomic<std::int64_t> measure_from{INT64_MAX};
  RtpCameraReceiver receiver(rc, [&](ReceivedFrame&& f) {
    if (f.arrival_ns < measure_from.load()) return;
    std::lock_guard lock(mutex);
    cams[f.camera].latency_ms.push_back(static_cast<double>(f.arrival_ns - f.capture_ns) / 1e6);
    ++cams[f.camera].frames;
  });
  const std::filesystem::path binary = std::filesystem::canonical("/proc/self/exe");
  std::vector<std::unique_ptr<SenderProcess>> senders;
  for (std::size_t h = 0; h < 2; ++h) senders.push_back(std::make_unique<SenderProcess>(lab.sender(h), binary, send_configs[h]));
  std::this_thread::sleep_for(std::chrono::duration<double>(c.warmup_s));
  std::vector<ReceiverStats> before;
  for (std::size_t k = 0; k < cams.size(); ++k) before.push_back(receiver.stats(k));
  measure_from = monotonic_now_ns();
  std::this_thread::sleep_for(std::chrono::duration<double>(c.duration_s));
  measure_from = INT64_MAX;
  std::uint64_t lost = 0, unsynced = 0, undecodable = 0, bytes = 0, rtx_bytes = 0, rtx_packets = 0, nacked = 0;
  for (std::size_t k = 0; k < cams.size(); ++k) {
    const ReceiverStats st = receiver.stats(k);
    lost += st.network_lost - before[k].network_lost;
    unsynced += st.unsynced - before[k].unsynced;
    undecodable += st.undecodable - before[k].undecodable;
    bytes += st.rtp_bytes - before[k].rtp_bytes;
    rtx_bytes += st.rtx_bytes - before[k].rtx_bytes;
    rtx_packets += st.rtx_packets - before[k].rtx_packets;
    nacked += st.rtx_requests - before[k].rtx_requests;
  }
  senders.clear();
  std::lock_guard lock(mutex);
  nlohmann::json j = summarise(cams, c.duration_s);
  j["cameras"] = cams.size();
  j["drops"] = {{"network_lost", lost}, {"network_unsynced", unsynced}, {"undecodable", undecodable}};
  j["mbit_per_s_all_cameras"] = static_cast<double>(bytes) * 8 / 1e6 / c.duration_s;
  j["mbit_per_s_per_camera"] = static_cast<double>(bytes) * 8 / 1e6 / c.duration_s / static_cast<double>(cams.size());
  j["retransmission"] = {{"enabled", c.retransmission}, {"packets_asked_for", nacked}, {"packets_resent", rtx_packets},
                         {"percent_of_bytes", bytes ? 100.0 * static_cast<double>(rtx_bytes) / static_cast<double>(bytes) : 0.0}};
  return j;
}

/// One tracking run of `config` for `seconds` (stopped then): its metrics
/// report with the `accuracy` block against `truth`.
nlohmann::json track_for(const PipelineConfig& config, const SequenceReader& truth, double seconds, const DataRoot& data,
                         const PipelineRunOptions& run, const std::function<void()>& started = {}) {
  std::unique_ptr<TrackingAccuracy> accuracy;
  PipelineHooks hooks;
  hooks.on_frame = [&accuracy](const PipelineFrame& f) { if (accuracy) accuracy->add(f); };
  StreamingPipeline pipeline(config, run, data, hooks);
  accuracy = std::make_unique<TrackingAccuracy>(truth, pipeline.expression_names());
  if (started) started();
  std::atomic<bool> stop{false};
  std::thread timer([&] {
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!stop.load() && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(std::chrono::milliseconds(50));
    stop = true;
  });
  pipeline.run(&stop);
  stop = true;
  timer.join();
  nlohmann::json r = pipeline.report();
  r["accuracy"] = accuracy->to_json();
  return r;
}

/// The figures of an accuracy block compared remote against local: lower is better for each.
constexpr const char* kAccuracyFigures[] = {"landmark_error_px_median", "landmark_error_px_p95", "head_rotation_error_deg_median",
                                           "head_position_error_m_median", "most_active_mean_abs_error"};

nlohmann::json accuracy_ratio(const nlohmann::json& remote, const nlohmann::json& local) {
  nlohmann::json j;
  for (const char* k : kAccuracyFigures) {
    if (!remote.contains(k) || !local.contains(k)) continue;
    const double l = local[k].get<double>(), r = remote[k].get<double>();
    j[k] = l > 0 ? nlohmann::json(r / l) : nlohmann::json(nullptr);
  }
  return j;
}

/// The accuracy case (see the file comment).
nlohmann::json run_accuracy(const BenchNetworkConfig& c, NetnsLab& lab, const std::filesystem::path& work, const DataRoot& data) {
  const SequenceReader truth(c.sequence);
  if (truth.ground_truth().empty()) fail(ErrorCode::kInput, "bench_network.sequence {}: no ground truth", c.sequence.string());
  PipelineConfig base = PipelineConfig::load(c.accuracy.pipeline_config);
  nlohmann::json j;
  j["pipeline_config"] = c.accuracy.pipeline_config.string();
  j["duration_s"] = c.accuracy.duration_s;
  PipelineConfig local = base;
  local.source.kind = PipelineConfig::Source::Kind::kReplay;
  local.source.sequence = c.sequence;
  j["speed"] = c.accuracy.speed;
  PipelineRunOptions local_run;
  const bool realtime = c.accuracy.speed == 1.0;
  local_run.realtime = realtime;
  local_run.loop = realtime;
  // Fast: the frames the remote cameras send in duration_s, every one.
  if (!realtime) local_run.frames = static_cast<std::uint64_t>(c.accuracy.duration_s * truth.description().cameras[0].fps * c.accuracy.speed);
  spdlog::info("bench network: accuracy, local replay ({}) ...",
               realtime ? fmt::format("realtime, {:.0f} s", c.accuracy.duration_s) : fmt::format("fast, {} frames", *local_run.frames));
  j["local"] = track_for(local, truth, realtime ? c.accuracy.duration_s : 1e9, data, local_run);
  // One capture host sends every camera of the recording (JPEG): one
  // replay paces them all, so frame k of each camera is captured at the same
  // instant, as on the rig. Two hosts replaying one camera each start their
  // replays apart (process start-up, tens to hundreds of milliseconds on a
  // loaded machine), so their frames k are not simultaneous and the sync
  // pairs different recorded instants: a fault of that test set-up, not of
  // the network, which tracking would show as error.
  PipelineConfig remote = base;
  remote.source.kind = PipelineConfig::Source::Kind::kNetwork;
  remote.source.calibration = c.sequence;
  remote.source.network.jitter_latency_ms = c.jitter_latency_ms;
  remote.source.network.cameras.clear();
  const auto& cams = truth.description().cameras;
  for (std::size_t k = 0; k < cams.size(); ++k)
    remote.source.network.cameras.push_back({cams[k].camera.id, 5000 + 2 * static_cast<int>(k), NetnsLab::sender_address(0), 5100,
                                             {RtpEncoding::kJpeg, cams[k].camera.width, cams[k].camera.height, cams[k].fps * c.accuracy.speed},
                                             5200 + static_cast<int>(k)});
  PipelineRunOptions remote_run;
  remote_run.loop = true;
  const std::filesystem::path binary = std::filesystem::canonical("/proc/self/exe");
  for (const bool retransmission : c.accuracy.retransmission) {
    remote.source.network.retransmission.enabled = retransmission;
    const std::filesystem::path send_config = work / fmt::format("send-accuracy-rtx{}.yaml", retransmission ? "on" : "off");
    std::ofstream(send_config) << fmt::format(
        "send:\n  source:\n    sequence: {}\n    loop: true\n    speed: {}\n  receiver_host: {}\n  first_port: 5000\n"
        "  clock_port: 5100\n  encoding: jpeg\n  jpeg_quality: {}\n  retransmission:\n    enabled: {}\n    first_feedback_port: 5200\n",
        c.sequence.string(), c.accuracy.speed, NetnsLab::receiver_address(0), c.jpeg_quality, retransmission);
    for (double loss : c.accuracy.loss_percent) {
      std::string why;
      if (!lab.set_receiver_loss(loss, why)) fail(ErrorCode::kDevice, "bench network: cannot inject {} % loss: {}", loss, why);
      spdlog::info("bench network: accuracy, the remote cameras, {} % loss, retransmission {} ({:.0f} s) ...", loss,
                   retransmission ? "on" : "off", c.accuracy.duration_s);
      std::unique_ptr<SenderProcess> sender;
      nlohmann::json r = track_for(remote, truth, c.accuracy.duration_s, data, remote_run,
                                   [&] { sender = std::make_unique<SenderProcess>(lab.sender(0), binary, send_config); });
      const std::uint64_t seen = lab.receiver_seen_datagrams(), dropped = lab.receiver_dropped_datagrams();
      sender.reset();
      r["loss_percent"] = loss;
      r["retransmission"] = retransmission;
      r["datagrams"] = {{"seen", seen}, {"dropped", dropped},
                        {"dropped_percent", seen ? 100.0 * static_cast<double>(dropped) / static_cast<double>(seen) : 0.0}};
      r["accuracy_ratio_to_local"] = accuracy_ratio(r["accuracy"], j["local"]["accuracy"]);
      j["remote"].push_back(r);
    }
  }
  std::string why;
  lab.set_receiver_loss(0, why);
  return j;
}

/// One line per accuracy run.
void log_accuracy(const std::string& name, const nlohmann::json& r) {
  const nlohmann::json& a = r["accuracy"];
  std::string drops;
  for (const auto& [reason, n] : r["drops"].items()) drops += fmt::format(" {} {}", reason, n.get<std::uint64_t>());
  spdlog::info("bench network: {:<14} {:5.1f} fps, views {}/{}, landmarks {:.2f} px (p95 {:.2f}), rotation {:.2f} deg, "
               "position {:.1f} mm, weights {:.3f}; drops:{}",
               name, r["fps"].get<double>(), a["tracked_views"].get<std::size_t>(), a["views"].get<std::size_t>(),
               a["landmark_error_px_median"].get<double>(), a["landmark_error_px_p95"].get<double>(),
               a["head_rotation_error_deg_median"].get<double>(), a["head_position_error_m_median"].get<double>() * 1000,
               a.value("most_active_mean_abs_error", 0.0), drops.empty() ? " none" : drops);
}

void run_bench_network(const std::filesystem::path& config_file, const DataRoot& data) {
  const BenchNetworkConfig c = BenchNetworkConfig::load(config_file);
  if (!std::filesystem::exists(c.sequence / "sequence.yaml"))
    fail(ErrorCode::kIo, "no recorded sequence at {} (tools/demo records one)", c.sequence.string());
  NetnsLab lab;
  std::string why;
  if (!lab.create(2, why)) fail(ErrorCode::kDevice, "bench network needs network namespaces: {}", why);
  const std::filesystem::path work = std::filesystem::temp_directory_path() / fmt::format("facestream-bench-network-{}", getpid());
  std::filesystem::create_directories(work);
  if (!lab.enter_receiver()) fail(ErrorCode::kDevice, "cannot enter the receiver namespace {}", lab.receiver());
  nlohmann::json report;
  report["sequence"] = c.sequence.string();
  report["duration_s"] = c.duration_s;
  report["jitter_latency_ms"] = c.jitter_latency_ms;
  spdlog::info("bench network: local baseline, the sequence's cameras replayed twice over ...");
  report["local"] = run_local(c, 2);
  const double local_p99 = report["local"]["latency_ms"]["p99"];
  for (const std::string& e : c.encodings) {
    spdlog::info("bench network: {} from two sender namespaces ...", e);
    nlohmann::json r = run_remote(c, e, lab, work);
    r["added_latency_p99_ms"] = r["latency_ms"]["p99"].get<double>() - local_p99;
    report["network"][e] = r;
  }
  if (!c.accuracy.pipeline_config.empty()) report["accuracy"] = run_accuracy(c, lab, work, data);
  std::filesystem::remove_all(work);
  std::filesystem::create_directories(c.out.parent_path());
  std::ofstream(c.out) << report.dump(2) << "\n";
  const auto line = [](const std::string& name, const nlohmann::json& r) {
    spdlog::info("bench network: {:<6} {} cameras: {:5.1f} fps/camera (min {:5.1f}), latency p50 {:6.2f} ms p99 {:6.2f} ms{}", name,
                 r["cameras"].get<std::size_t>(), r["fps_mean_per_camera"].get<double>(), r["fps_min_camera"].get<double>(),
                 r["latency_ms"]["p50"].get<double>(), r["latency_ms"]["p99"].get<double>(),
                 r.contains("drops") ? fmt::format(", lost {} unsynced {}, {:.1f} Mbit/s per camera, {} packets resent ({:.2f} % of the bytes)",
                                                   r["drops"]["network_lost"].get<std::uint64_t>(),
                                                   r["drops"]["network_unsynced"].get<std::uint64_t>(),
                                                   r["mbit_per_s_per_camera"].get<double>(),
                                                   r["retransmission"]["packets_resent"].get<std::uint64_t>(),
                                                   r["retransmission"]["percent_of_bytes"].get<double>())
                                     : std::string());
  };
  line("local", report["local"]);
  for (const std::string& e : c.encodings) line(e, report["network"][e]);
  if (report.contains("accuracy")) {
    log_accuracy("local", report["accuracy"]["local"]);
    for (const nlohmann::json& r : report["accuracy"]["remote"]) {
      log_accuracy(fmt::format("remote {:g} %{}", r["loss_percent"].get<double>(), r["retransmission"].get<bool>() ? " rtx" : ""), r);
      std::string ratios;
      for (const auto& [k, v] : r["accuracy_ratio_to_local"].items())
        ratios += v.is_null() ? fmt::format(" {} -", k) : fmt::format(" {} {:.2f}", k, v.get<double>());
      spdlog::info("bench network:   remote/local:{}; {:.2f} % of datagrams dropped", ratios,
                   r["datagrams"]["dropped_percent"].get<double>());
    }
  }
  spdlog::info("bench network: wrote {}", c.out.string());
}

}  // namespace

void add_bench_network_command(CLI::App& bench, const GlobalOptions& global) {
  auto config = std::make_shared<std::filesystem::path>("configs/bench-network.yaml");
  CLI::App* cmd = bench.add_subcommand("network", "Remote cameras over veth (network namespaces, root) against local replay");
  cmd->add_option("config", *config, "bench config (configs/bench-network.yaml)")->check(CLI::ExistingFile);
  cmd->callback([config, &global] { run_bench_network(*config, global.data_root()); });
}

}  // namespace facestream::cli
