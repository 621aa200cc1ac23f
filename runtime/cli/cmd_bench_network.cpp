// `facestream bench network CONFIG`: network cameras against local ones,
// on one machine (configs/bench-network.yaml says what is measured). Each
// camera frame's latency is capture → delivered on this host's clock: for
// the network, the mapped capture instant to the receiver's hand-over
// (sender queue, payloading, veth, jitter buffer, depayloading, decoding);
// locally, a realtime replay's due time to its delivery (decoding, late
// frames). "Added" latency is the difference. Needs root (namespaces).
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

namespace facestream::cli {
namespace {

using namespace facestream::network;

struct BenchNetworkConfig {
  std::filesystem::path sequence = "out/demo/sequence";
  std::vector<std::string> encodings{"jpeg", "raw"};
  double duration_s = 8, warmup_s = 2, jitter_latency_ms = 20;
  int jpeg_quality = 90;
  std::filesystem::path out = "out/bench/network.json";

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
    n.read("out", c.out);
    root.reject_unknown_keys();
    c.sequence = resolve_project_path(c.sequence);
    c.out = resolve_project_path(c.out);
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
  std::vector<std::filesystem::path> send_configs;
  for (std::size_t h = 0; h < 2; ++h) {
    const int first_port = 5000 + static_cast<int>(2 * per_host * h);
    for (std::size_t k = 0; k < per_host; ++k) {
      const SequenceCamera& sc = reader.description().cameras[k];
      rc.cameras.push_back({fmt::format("h{}.{}", h, sc.camera.id), first_port + 2 * static_cast<int>(k),
                            NetnsLab::sender_address(h), 5100,
                            {encoding == "raw" ? RtpEncoding::kRaw : RtpEncoding::kJpeg, sc.camera.width, sc.camera.height, sc.fps}});
    }
    send_configs.push_back(work / fmt::format("send{}-{}.yaml", h, encoding));
    std::ofstream(send_configs.back()) << fmt::format(
        "send:\n  source:\n    sequence: {}\n    loop: true\n  receiver_host: {}\n  first_port: {}\n  clock_port: 5100\n"
        "  encoding: {}\n  jpeg_quality: {}\n",
        c.sequence.string(), NetnsLab::receiver_address(h), first_port, encoding, c.jpeg_quality);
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
  std::uint64_t lost = 0, unsynced = 0, undecodable = 0, bytes = 0;
  for (std::size_t k = 0; k < cams.size(); ++k) {
    const ReceiverStats st = receiver.stats(k);
    lost += st.network_lost - before[k].network_lost;
    unsynced += st.unsynced - before[k].unsynced;
    undecodable += st.undecodable - before[k].undecodable;
    bytes += st.rtp_bytes - before[k].rtp_bytes;
  }
  senders.clear();
  std::lock_guard lock(mutex);
  nlohmann::json j = summarise(cams, c.duration_s);
  j["cameras"] = cams.size();
  j["drops"] = {{"network_lost", lost}, {"network_unsynced", unsynced}, {"undecodable", undecodable}};
  j["mbit_per_s_all_cameras"] = static_cast<double>(bytes) * 8 / 1e6 / c.duration_s;
  j["mbit_per_s_per_camera"] = static_cast<double>(bytes) * 8 / 1e6 / c.duration_s / static_cast<double>(cams.size());
  return j;
}

void run_bench_network(const std::filesystem::path& config_file) {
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
  std::filesystem::remove_all(work);
  std::filesystem::create_directories(c.out.parent_path());
  std::ofstream(c.out) << report.dump(2) << "\n";
  const auto line = [](const std::string& name, const nlohmann::json& r) {
    spdlog::info("bench network: {:<6} {} cameras: {:5.1f} fps/camera (min {:5.1f}), latency p50 {:6.2f} ms p99 {:6.2f} ms{}", name,
                 r["cameras"].get<std::size_t>(), r["fps_mean_per_camera"].get<double>(), r["fps_min_camera"].get<double>(),
                 r["latency_ms"]["p50"].get<double>(), r["latency_ms"]["p99"].get<double>(),
                 r.contains("drops") ? fmt::format(", lost {} unsynced {}, {:.1f} Mbit/s per camera",
                                                   r["drops"]["network_lost"].get<std::uint64_t>(),
                                                   r["drops"]["network_unsynced"].get<std::uint64_t>(),
                                                   r["mbit_per_s_per_camera"].get<double>())
                                     : std::string());
  };
  line("local", report["local"]);
  for (const std::string& e : c.encodings) line(e, report["network"][e]);
  spdlog::info("bench network: wrote {}", c.out.string());
}

}  // namespace

void add_bench_network_command(CLI::App& bench, const GlobalOptions& global) {
  auto config = std::make_shared<std::filesystem::path>("configs/bench-network.yaml");
  CLI::App* cmd = bench.add_subcommand("network", "Remote cameras over veth (network namespaces, root) against local replay");
  cmd->add_option("config", *config, "bench config (configs/bench-network.yaml)")->check(CLI::ExistingFile);
  cmd->callback([config] { run_bench_network(*config); });
}

}  // namespace facestream::cli
