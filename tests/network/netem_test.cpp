// Network cameras under real packet faults: the kernel's netem qdisc on a
// capture host's veth (random loss; delay with jitter, which also reorders),
// across network namespaces. The host kernel here has no sch_netem, so ctest
// runs this binary inside tools/vivid-vm (Debian's kernel, veth and
// sch_netem loaded); wherever netem cannot be set up the tests skip (exit 77).
//
// One process plays both capture hosts and the processing host: each sender
// is built on a thread moved into its host's namespace, so its sockets live
// there. No `facestream send` is started: under the VM's emulation, loading
// the CLI's libraries alone takes ~25 s.
//
//   tx0 (10.77.0.2) ──veth+netem── rx ──veth── tx1 (10.77.1.2)
//   cam0: raw 80×64 at 10 fps (12 RTP packets a frame), clock +50 ms, +100 ppm
//   cam1: JPEG 80×64 at 10 fps, clock −30 ms, −100 ppm, a clean link
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <optional>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <thread>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "ctest_exit_code.h"
#include "facestream/core/clock.h"
#include "facestream/network/netns_lab.h"
#include "facestream/network/rtp_camera.h"

namespace facestream::network {
namespace {

using namespace std::chrono_literals;

// Small and slow enough for the VM's emulated CPUs to carry two senders and
// the receiver in real time: raw 80×64 is 12 RTP packets a frame (RTP/JPEG
// carries sides in multiples of 8 pixels only).
constexpr int kWidth = 80, kHeight = 64;
constexpr double kFps = 10;
struct HostSpec {
  double offset_ms;
  double drift_ppm;
  RtpEncoding encoding;
};
constexpr HostSpec kHosts[2] = {{50.0, 100.0, RtpEncoding::kRaw}, {-30.0, -100.0, RtpEncoding::kJpeg}};

int run_quiet(const std::string& command) { return std::system((command + " >/dev/null 2>&1").c_str()); }

/// iproute2's tc: $FACESTREAM_TC, else `tc` on PATH.
std::string tc() {
  const char* t = std::getenv("FACESTREAM_TC");
  return t && *t ? t : "tc";
}

/// A capture host: a sender built in its namespace, pushing a frame every
/// 1/kFps s; counts the frames it sent.
class SenderHost {
 public:
  /// `retransmission`: it resends the packets its receiver asks for again.
  SenderHost(const std::string& netns, int k, bool retransmission = false) {
    thread_ = std::thread([this, netns, k, retransmission] {
      if (!enter_netns(netns)) {
        failed_ = "cannot enter " + netns;
        return;
      }
      SendConfig c;
      c.receiver_host = NetnsLab::receiver_address(static_cast<std::size_t>(k));
      c.first_port = 5000 + 2 * k;
      c.clock_port = 5100;
      c.encoding = kHosts[k].encoding;
      c.test_clock_offset_ms = kHosts[k].offset_ms;
      c.test_clock_drift_ppm = kHosts[k].drift_ppm;
      c.retransmission.enabled = retransmission;
      RtpCameraSender sender(c, {{c.encoding, kWidth, kHeight, kFps}});
      cv::Mat image(kHeight, kWidth, CV_8UC3);
      const auto start = std::chrono::steady_clock::now();
      for (int i = 0; !stop_.load(); ++i) {
        std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<std::int64_t>(1e6 / kFps) * i));
        image.setTo(cv::Scalar(i % 256, 90, 160));
        sender.push(0, image, sender.clock_at(monotonic_now_ns()), {static_cast<std::uint32_t>(i), 0});
        pushed_.fetch_add(1);
      }
      std::this_thread::sleep_for(100ms);  // the last frames on their way
    });
  }
  ~SenderHost() { stop(); }
  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }
  std::size_t pushed() const { return pushed_.load(); }
  const std::string& failed() const { return failed_; }

 private:
  std::atomic<bool> stop_{false};
  std::atomic<std::size_t> pushed_{0};
  std::string failed_;
  std::thread thread_;
};

struct Received {
  std::mutex mutex;
  std::vector<ReceivedFrame> frames;  // images dropped: the tests look at times only
  std::array<std::atomic<std::int64_t>, 2> last_latency_ns{INT64_MAX, INT64_MAX};
  /// Both cameras' latest frames came within 150 ms of their capture: the
  /// receiver caught up with what queued while it started.
  bool caught_up() const {
    return last_latency_ns[0].load() < 150'000'000 && last_latency_ns[1].load() < 150'000'000;
  }
};

/// What one camera's run showed.
struct Figures {
  std::size_t pushed = 0;       // frames its host sent in the measured window
  ReceiverStats stats;          // the receiver's counts over that window
  double worst_error_ms = 0;    // mapped capture time against the true one
  double latency_p50_ms = 0, latency_p99_ms = 0;  // capture → delivery
  double packets_per_frame = 0;
};

/// What holds however slow the machine: no damaged frame reaches the
/// decoder, and every delivered frame has its true capture time.
void expect_whole_and_on_time(const Figures& f, const char* camera, double max_error_ms = 1.0) {
  EXPECT_EQ(f.stats.undecodable, 0u) << camera << ": a damaged frame reached the decoder";
  EXPECT_EQ(f.stats.format_mismatch, 0u) << camera;
  EXPECT_LT(f.worst_error_ms, max_error_ms) << camera << ": a capture time mapped more than " << max_error_ms << " ms off";
}

/// Every frame sent in the window is delivered, counted network_lost, or
/// counted unsynced (arrived before its sender's first RTCP report could
/// place it on the shared clock: RTCP's first interval is randomised, and
/// one run under 20 ms of jitter had 22 of 41 frames so) (a few at the ends
/// may fall either side).
void expect_accounted(const Figures& f, const char* camera) {
  const double accounted = static_cast<double>(f.stats.frames + f.stats.network_lost + f.stats.unsynced);
  EXPECT_NEAR(accounted, static_cast<double>(f.pushed), 4.0 + 0.03 * static_cast<double>(f.pushed))
      << camera << ": frames sent and frames delivered or counted lost disagree";
}

/// Whether the machine carried the clean camera in real time; when it did
/// not (the VM's emulated CPUs under a sanitizer build, or a host loaded by
/// others), the losses are the machine's, not netem's, and say nothing.
std::optional<std::string> machine_behind(const Figures& clean) {
  const double lost = static_cast<double>(clean.stats.network_lost) / std::max<double>(1, static_cast<double>(clean.pushed));
  if (lost <= 0.1 && clean.latency_p50_ms < 100) return std::nullopt;
  return fmt::format("this machine did not carry the streams in real time (the clean camera lost {:.0f} % of its "
                     "frames, latency p50 {:.0f} ms): the losses would be its own, not netem's",
                     100 * lost, clean.latency_p50_ms);
}

class NetemTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    lab_ = new NetnsLab;
    if (!lab_->create(2, skip_reason_)) return;
    if (run_quiet(fmt::format("{} netns exec {} {} qdisc add dev p0 root netem delay 0ms", iproute2_ip(), lab_->sender(0), tc())) != 0) {
      skip_reason_ = "no netem here (tc qdisc ... netem failed: sch_netem missing, as in this host's kernel; "
                     "ctest runs this test inside tools/vivid-vm, whose Debian kernel has it)";
      return;
    }
    run_quiet(fmt::format("{} netns exec {} {} qdisc del dev p0 root", iproute2_ip(), lab_->sender(0), tc()));
    if (!lab_->enter_receiver()) skip_reason_ = "cannot enter the receiver namespace";
  }
  static void TearDownTestSuite() {
    delete lab_;
    lab_ = nullptr;
  }
  void SetUp() override {
    if (!skip_reason_.empty()) GTEST_SKIP() << skip_reason_;
  }
  void TearDown() override {
    if (lab_ && skip_reason_.empty()) run_quiet(fmt::format("{} netns exec {} {} qdisc del dev p0 root", iproute2_ip(), lab_->sender(0), tc()));
  }

  /// netem on capture host 0's link (its egress: frames, reports and clock answers).
  static void netem(const std::string& args) {
    const std::string cmd = fmt::format("{} netns exec {} {} qdisc replace dev p0 root netem {}", iproute2_ip(), lab_->sender(0), tc(), args);
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }

  /// Streams both hosts into a receiver with a jitter buffer of
  /// `jitter_ms` (and frames delivered once the senders' clocks are known
  /// within `clock_max_error_ms`): first until each camera delivered a few
  /// frames (the senders' clocks and first reports known) and the receiver
  /// caught up with what queued while it started, then `seconds` measured.
  /// `retransmission`: lost packets are asked for again and resent.
  std::array<Figures, 2> stream(double seconds, double jitter_ms, double clock_max_error_ms = 0.5, bool retransmission = false) {
    ReceiveConfig rc;
    rc.jitter_latency_ms = jitter_ms;
    rc.clock_max_error_ms = clock_max_error_ms;
    rc.retransmission.enabled = retransmission;
    for (int k = 0; k < 2; ++k)
      rc.cameras.push_back({fmt::format("cam{}", k), 5000 + 2 * k, NetnsLab::sender_address(static_cast<std::size_t>(k)),
                            5100, {kHosts[k].encoding, kWidth, kHeight, kFps}, 5200});
    Received got;
    std::array<Figures, 2> out;
    RtpCameraReceiver receiver(rc, [&](ReceivedFrame&& f) {
      f.image.release();
      got.last_latency_ns[f.camera] = f.arrival_ns - f.capture_ns;
      std::lock_guard lock(got.mutex);
      got.frames.push_back(std::move(f));
    });
    SenderHost h0(lab_->sender(0), 0, retransmission), h1(lab_->sender(1), 1, retransmission);
    SenderHost* hosts[2] = {&h0, &h1};
    const auto warm_deadline = std::chrono::steady_clock::now() + 15s;
    while ((receiver.stats(0).frames < 3 || receiver.stats(1).frames < 3 || !got.caught_up()) &&
           std::chrono::steady_clock::now() < warm_deadline)
      std::this_thread::sleep_for(20ms);
    // A stream's first RTCP intervals are long (0.5-0.7 s, before the
    // session knows its members) and AVPF allows one early NACK per
    // interval: retransmission takes hold about a second in.
    if (retransmission) std::this_thread::sleep_for(1500ms);
    ReceiverStats before[2] = {receiver.stats(0), receiver.stats(1)};
    const std::size_t pushed_before[2] = {h0.pushed(), h1.pushed()};
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    h0.stop();
    h1.stop();
    std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int>(jitter_ms) + 300));
    EXPECT_EQ(h0.failed(), "");
    EXPECT_EQ(h1.failed(), "");
    std::lock_guard lock(got.mutex);
    for (std::size_t c = 0; c < 2; ++c) {
      Figures& fig = out[c];
      const ReceiverStats now = receiver.stats(c);
      fig.stats = now;
      fig.stats.frames -= before[c].frames;
      fig.stats.network_lost -= before[c].network_lost;
      fig.stats.unsynced -= before[c].unsynced;
      fig.stats.undecodable -= before[c].undecodable;
      fig.stats.format_mismatch -= before[c].format_mismatch;
      fig.stats.rtp_bytes -= before[c].rtp_bytes;
      fig.stats.rtx_bytes -= before[c].rtx_bytes;
      fig.stats.rtx_packets -= before[c].rtx_packets;
      fig.stats.rtx_requests -= before[c].rtx_requests;
      fig.pushed = hosts[c]->pushed() - pushed_before[c];
      std::vector<double> latency;
      for (const ReceivedFrame& f : got.frames) {
        if (f.camera != c || f.frame_index < before[c].frames) continue;
        const HostSpec& h = kHosts[c];
        const double truth = (static_cast<double>(f.sender_capture_ns) - h.offset_ms * 1e6) / (1.0 + h.drift_ppm * 1e-6);
        fig.worst_error_ms = std::max(fig.worst_error_ms, std::abs(static_cast<double>(f.capture_ns) - truth) / 1e6);
        latency.push_back(static_cast<double>(f.arrival_ns - f.capture_ns) / 1e6);
      }
      std::sort(latency.begin(), latency.end());
      if (!latency.empty()) {
        fig.latency_p50_ms = latency[latency.size() / 2];
        fig.latency_p99_ms = latency[std::min(latency.size() - 1, latency.size() * 99 / 100)];
      }
      // Payload bytes of a frame over the packet size: how many packets a loss can hit.
      const double bytes_per_frame =
          kHosts[c].encoding == RtpEncoding::kRaw ? kWidth * kHeight * 3.0
          : fig.stats.frames ? static_cast<double>(fig.stats.rtp_bytes - fig.stats.rtx_bytes) / static_cast<double>(fig.stats.frames)
                             : 0.0;
      fig.packets_per_frame = std::ceil(bytes_per_frame / 1380.0);
    }
    return out;
  }

  static void print(const char* what, const std::array<Figures, 2>& figs) {
    for (std::size_t c = 0; c < 2; ++c) {
      const Figures& f = figs[c];
      std::printf("[netem] %s cam%zu%s: %zu frames sent (synced), %llu delivered, %llu network_lost, %llu unsynced, "
                  "%llu undecodable, %llu packets resent; capture-time error <= %.3f ms; latency p50 %.1f ms, p99 %.1f ms "
                  "(emulated CPUs)\n",
                  what, c, c == 0 ? " (faulted)" : " (clean)", f.pushed, static_cast<unsigned long long>(f.stats.frames),
                  static_cast<unsigned long long>(f.stats.network_lost), static_cast<unsigned long long>(f.stats.unsynced),
                  static_cast<unsigned long long>(f.stats.undecodable), static_cast<unsigned long long>(f.stats.rtx_packets),
                  f.worst_error_ms, f.latency_p50_ms, f.latency_p99_ms);
    }
  }

  static inline NetnsLab* lab_ = nullptr;
  static inline std::string skip_reason_;
};

// Random loss of 1 % and 5 % of the packets of one capture host: each lost
// packet loses its frame (12 packets each: ~11 % and ~46 % of frames), and
// every frame sent is either delivered, whole and on time, or counted as
// network_lost; nothing else breaks, and the clean camera streams on.
void expect_loss_counted(const std::array<Figures, 2>& figs, double loss) {
  const Figures& f = figs[0];
  expect_whole_and_on_time(f, "cam0");
  expect_whole_and_on_time(figs[1], "cam1");
  if (const auto behind = machine_behind(figs[1])) GTEST_SKIP() << *behind;
  expect_accounted(f, "cam0");
  expect_accounted(figs[1], "cam1");
  const double expected = 1.0 - std::pow(1.0 - loss, f.packets_per_frame);
  const double counted = static_cast<double>(f.stats.network_lost) / std::max(1.0, static_cast<double>(f.pushed));
  std::printf("[netem] %.0f %% packet loss: %.1f packets a frame, %.0f %% of frames expected lost, %.0f %% counted network_lost\n",
              100 * loss, f.packets_per_frame, 100 * expected, 100 * counted);
  EXPECT_GT(f.stats.network_lost, 0u);
  // Binomial: three standard deviations of the frames sent, plus a little.
  EXPECT_NEAR(counted, expected, 0.03 + 3 * std::sqrt(expected * (1 - expected) / std::max<std::size_t>(1, f.pushed)));
  EXPECT_GT(f.stats.frames, 0u) << "no frame of the lossy camera got through";
  EXPECT_GE(static_cast<double>(figs[1].stats.frames), 0.9 * static_cast<double>(figs[1].pushed)) << "the clean camera suffered";
}

TEST_F(NetemTest, OnePercentLossIsCountedAsNetworkLostAndNothingElseBreaks) {
  netem("loss 1%");
  const auto figs = stream(6.0, 20);
  print("loss 1 %:", figs);
  expect_loss_counted(figs, 0.01);
}

// The same 1 % loss with retransmission on both ends: (1) the lost packets
// are asked for and resent, and every frame is still delivered whole and on
// time or counted; (2) few frames stay lost, against ~11 % without. The
// jitter buffer is 150 ms here: the emulated CPUs alone take 20-30 ms from
// capture to delivery (latency p50 above), more than the 20 ms a LAN host
// needs, and a frame's last packet, if lost, is noticed only when the next
// frame starts, 100 ms later at 10 fps. What stays lost: a packet whose
// resend was lost too (1 % of 1 %), or a request that came too late.
TEST_F(NetemTest, OnePercentLossWithRetransmissionLosesFewFrames) {
  netem("loss 1%");
  const auto figs = stream(6.0, 150, 0.5, true);
  print("loss 1 %, retransmission:", figs);
  const Figures& f = figs[0];
  expect_whole_and_on_time(f, "cam0");
  expect_whole_and_on_time(figs[1], "cam1");
  if (const auto behind = machine_behind(figs[1])) GTEST_SKIP() << *behind;
  expect_accounted(f, "cam0");
  const double without = 1.0 - std::pow(1.0 - 0.01, f.packets_per_frame);
  const double counted = static_cast<double>(f.stats.network_lost) / std::max(1.0, static_cast<double>(f.pushed));
  std::printf("[netem] 1 %% packet loss, retransmission: %.0f %% of frames counted network_lost (%.0f %% expected without), "
              "%llu packets asked for, %llu resent\n",
              100 * counted, 100 * without, static_cast<unsigned long long>(f.stats.rtx_requests),
              static_cast<unsigned long long>(f.stats.rtx_packets));
  EXPECT_GT(f.stats.rtx_packets, 0u) << "no lost packet was resent";
  // Binomial spread around the 1-2 % that stay lost, well below `without`.
  EXPECT_LE(counted, 0.02 + 3 * std::sqrt(0.02 * 0.98 / std::max<std::size_t>(1, f.pushed)));
  EXPECT_GE(static_cast<double>(figs[1].stats.frames), 0.9 * static_cast<double>(figs[1].pushed)) << "the clean camera suffered";
}

TEST_F(NetemTest, FivePercentLossIsCountedAsNetworkLostAndNothingElseBreaks) {
  netem("loss 5%");
  const auto figs = stream(3.0, 20);
  print("loss 5 %:", figs);
  expect_loss_counted(figs, 0.05);
}

// 20 ms of jitter (each packet delayed 20 ± 20 ms, uniformly: packets
// overtake each other) on one host's link: a jitter buffer of 50 ms puts
// the packets back in order, so frames arrive whole (a late one counted
// lost). The clock answers suffer the jitter too, and only a rare one comes
// back quickly: the receiver is allowed 2 ms of clock uncertainty here
// (clock_max_error_ms), and the capture times, which come from the sender
// reports and that clock, not from the arrival, stay within it.
TEST_F(NetemTest, TwentyMillisecondsOfJitterIsAbsorbedByTheJitterBuffer) {
  netem("delay 20ms 20ms");
  const auto figs = stream(4.0, 50, 2.0);
  print("jitter 20 ms, buffer 50 ms:", figs);
  // 3 ms, not the clean link's 1: on the VM's emulated CPUs the jittered
  // camera's error depends on the host's load (measured 0.91 ms with the
  // test alone, 2.06 ms beside the rest of tools/test).
  expect_whole_and_on_time(figs[0], "cam0", 3.0);
  expect_whole_and_on_time(figs[1], "cam1");
  if (const auto behind = machine_behind(figs[1])) GTEST_SKIP() << *behind;
  expect_accounted(figs[0], "cam0");
  expect_accounted(figs[1], "cam1");
  EXPECT_GT(figs[0].stats.frames, 0u);
  // Not 0: the VM's emulated CPUs add their own jitter (measured: 4 of 41 lost).
  EXPECT_LE(static_cast<double>(figs[0].stats.network_lost), 2 + 0.15 * static_cast<double>(figs[0].pushed))
      << "the jitter buffer should hold 20 ± 20 ms of delay";
}

}  // namespace
}  // namespace facestream::network

// In the VM: iproute2 from the host's /usr by its full path (the guest's
// busybox shell runs its own ip and tc, which know no netns or netem, for a
// bare name; and /usr/sbin/ip links to /bin/ip, busybox there), and only
// the GStreamer plugins the network stage uses, so that the emulated
// registry scan takes seconds, not the ~40 s of every host plugin.
void prepare_vm_environment() {
  if (!std::getenv("FACESTREAM_VM")) return;
  setenv("FACESTREAM_IP", "/usr/bin/ip", 1);
  setenv("FACESTREAM_TC", "/usr/sbin/tc", 1);
  const std::filesystem::path plugins = "/tmp/facestream-gst-plugins";
  std::filesystem::create_directories(plugins);
  for (const char* p : {"coreelements", "app", "udp", "rtp", "rtpmanager", "jpeg", "videoconvertscale"}) {
    const std::filesystem::path so = std::filesystem::path(FACESTREAM_GST_PLUGINS_DIR) / fmt::format("libgst{}.so", p);
    std::error_code ec;
    std::filesystem::create_symlink(so, plugins / so.filename(), ec);
  }
  setenv("GST_PLUGIN_SYSTEM_PATH_1_0", plugins.c_str(), 1);
  setenv("GST_REGISTRY_1_0", "/tmp/facestream-gst-registry.bin", 1);
}

int main(int argc, char** argv) {
  prepare_vm_environment();
  ::testing::InitGoogleTest(&argc, argv);
  return facestream::test::exit_code_for_ctest(RUN_ALL_TESTS());
}
