// Live board views from V4L2 cameras (live_board_views.h).
#include "facestream/capture/live_board_views.h"

#include <algorithm>
#include <chrono>
#include <mutex>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "facestream/capture/frame_decoder.h"
#include "facestream/core/error.h"

namespace facestream::capture {

LiveViewsConfig LiveViewsConfig::from_config(const ConfigNode& node) {
  LiveViewsConfig c;
  node.read("grab_interval_s", c.grab_interval_s);
  std::uint64_t views = c.views;
  node.read("views", views);
  node.read("timeout_s", c.timeout_s);
  node.read("sync_tolerance_ms", c.sync_tolerance_ms);
  if (!(c.grab_interval_s >= 0 && c.grab_interval_s <= 3600))
    node.fail("grab_interval_s", fmt::format("must be in [0, 3600] seconds, got {}", c.grab_interval_s));
  if (views < 1 || views > 10000) node.fail("views", fmt::format("must be in [1, 10000], got {}", views));
  c.views = static_cast<std::size_t>(views);
  if (!(c.timeout_s > 0)) node.fail("timeout_s", fmt::format("must be > 0 seconds, got {}", c.timeout_s));
  if (!(c.sync_tolerance_ms > 0 && c.sync_tolerance_ms <= 10000))
    node.fail("sync_tolerance_ms", fmt::format("must be in (0, 10000] milliseconds, got {}", c.sync_tolerance_ms));
  return c;
}

namespace {

// A camera's latest frame, shared between its grab thread and the collector.
struct LatestFrame {
  std::mutex mutex;
  std::optional<CapturedFrame> frame;
};

constexpr auto kRetryAfter = std::chrono::milliseconds(100);  // next look when a set was not usable

}  // namespace

LiveViewsReport add_live_views(std::vector<V4l2Camera>& cameras, const LiveViewsConfig& config,
                               const BoardDetector& detector, RigCalibrator& calibrator, const std::atomic<bool>& stop,
                               const ProgressFn& progress) {
  if (cameras.empty()) precondition_failed("add_live_views: no cameras");
  std::vector<LatestFrame> latest(cameras.size());
  std::atomic<bool> done{false};
  std::vector<std::thread> threads;
  // Stops and joins the grab threads and the cameras however this returns
  // (add_view may throw), so no thread outlives the frames it writes to.
  struct Joiner {
    std::atomic<bool>& done;
    std::vector<std::thread>& threads;
    std::vector<V4l2Camera>& cameras;
    ~Joiner() {
      done.store(true);
      for (std::thread& t : threads)
        if (t.joinable()) t.join();
      for (V4l2Camera& cam : cameras) cam.stop();
    }
  } joiner{done, threads, cameras};
  for (V4l2Camera& cam : cameras) cam.start();  // throws Error(kDevice) naming the camera
  for (std::size_t c = 0; c < cameras.size(); ++c)
    threads.emplace_back([&, c] {
      while (!done.load() && !stop.load()) {
        std::optional<CapturedFrame> f = cameras[c].grab();  // waits at most poll_timeout_ms
        if (!f) continue;
        const std::lock_guard lock(latest[c].mutex);
        latest[c].frame = std::move(f);
      }
    });

  LiveViewsReport out;
  using Clock = std::chrono::steady_clock;
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(config.timeout_s));
  const auto interval = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(config.grab_interval_s));
  auto next = Clock::now();
  std::vector<std::uint64_t> last_seq(cameras.size(), ~0ull);
  while (out.views < config.views) {
    if (stop.load()) {
      out.interrupted = true;
      break;
    }
    if (Clock::now() >= deadline) {
      out.timed_out = true;
      break;
    }
    if (Clock::now() < next) {
      std::this_thread::sleep_for(std::min<Clock::duration>(next - Clock::now(), kRetryAfter));
      continue;
    }
    std::vector<CapturedFrame> set;
    for (LatestFrame& l : latest) {
      const std::lock_guard lock(l.mutex);
      if (l.frame) set.push_back(*l.frame);
    }
    // A set needs a frame from every camera, each newer than the last one looked at.
    bool fresh = set.size() == cameras.size();
    for (std::size_t c = 0; fresh && c < set.size(); ++c) fresh = set[c].seq != last_seq[c];
    if (!fresh) {
      next = Clock::now() + kRetryAfter;
      continue;
    }
    ++out.attempts;
    for (std::size_t c = 0; c < set.size(); ++c) last_seq[c] = set[c].seq;
    const auto [lo, hi] = std::minmax_element(set.begin(), set.end(), [](const CapturedFrame& a, const CapturedFrame& b) {
      return a.capture_time_ns < b.capture_time_ns;
    });
    if (static_cast<double>(hi->capture_time_ns - lo->capture_time_ns) > config.sync_tolerance_ms * 1e6) {
      ++out.not_synchronised;
      next = Clock::now() + kRetryAfter;
      continue;
    }
    std::vector<cv::Mat> images;
    bool all_seen = true;
    try {
      for (const CapturedFrame& f : set) {
        images.push_back(decode_to_bgr(f));
        all_seen = all_seen && detector.detect(images.back()).found();
      }
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kFormat) throw;
      ++out.decode_failures;  // a torn MJPEG frame: the next set will do
      next = Clock::now() + kRetryAfter;
      continue;
    }
    if (!all_seen) {
      ++out.board_missing;
      next = Clock::now() + kRetryAfter;
      continue;
    }
    calibrator.add_view(images, fmt::format("live view {} ({} frame {})", out.views, set[0].camera_id, set[0].seq));
    ++out.views;
    report(progress, static_cast<double>(out.views) / static_cast<double>(config.views), "collecting live board views");
    next = Clock::now() + interval;
  }
  return out;
}

}  // namespace facestream::capture
