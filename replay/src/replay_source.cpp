#include "facestream/replay/replay_source.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <atomic>
#include <exception>
#include <functional>
#include <limits>
#include <map>
#include <mutex>
#include <thread>

#include "facestream/core/clock.h"
#include "facestream/core/error.h"

namespace facestream {

std::int64_t SteadyReplayClock::now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void SteadyReplayClock::sleep_until_ns(std::int64_t deadline_ns) {
  std::this_thread::sleep_until(std::chrono::steady_clock::time_point(std::chrono::nanoseconds(deadline_ns)));
}

void SimulatedReplayClock::sleep_until_ns(std::int64_t deadline_ns) {
  if (deadline_ns > now_) {
    now_ = deadline_ns;
    ++waits_;
  }
}

void SimulatedReplayClock::advance_ns(std::int64_t delta_ns) {
  if (delta_ns < 0) precondition_failed("SimulatedReplayClock::advance_ns: delta {} < 0", delta_ns);
  now_ += delta_ns;
}

namespace {

// One camera's decoded frames, in recording order, pass after pass. With
// depth 0 frames are decoded on the caller's thread; otherwise a worker
// decodes up to `depth` frames ahead, so cameras decode in parallel and the
// consumer finds frames ready. The worker produces exactly the stream the
// synchronous path would: frames 0..frames−1, repeated if looping, stopping
// after `limit` frames (0 = none).
class CameraFeed {
 public:
  /// `too_late(pass, index)`: frame `index` of pass `pass` is already past
  /// its skip deadline; such frames are read without decoding and delivered
  /// as empty images. Empty function: never.
  using LatePredicate = std::function<bool(std::uint64_t pass, std::uint64_t index)>;

  CameraFeed(CameraFrameReader reader, std::uint64_t frames, ReplayLoop loop, std::uint64_t limit, std::size_t depth,
             LatePredicate too_late)
      : reader_(std::move(reader)), frames_(frames), limit_(limit), loop_(loop), depth_(depth), too_late_(std::move(too_late)) {
    if (depth_ > 0 && frames_ > 0) thread_ = std::thread([this] { run(); });
  }
  ~CameraFeed() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    changed_.notify_all();
    if (thread_.joinable()) thread_.join();
  }
  CameraFeed(const CameraFeed&) = delete;
  CameraFeed& operator=(const CameraFeed&) = delete;

  // The next frame of the stream; false at its end. Rethrows a decode error.
  bool next(cv::Mat& image, std::uint64_t pass, std::int64_t& decode_cpu_ns) {
    decode_cpu_ns = 0;
    if (depth_ == 0 || frames_ == 0) {
      if (too_late_ && too_late_(pass, reader_.next_frame_index())) {
        image.release();
        return reader_.read_stored(skipped_);
      }
      const std::int64_t cpu0 = thread_cpu_now_ns();
      const bool read = reader_.read(image);
      decode_cpu_ns = thread_cpu_now_ns() - cpu0;
      return read;
    }
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [this] { return !queue_.empty() || done_; });
    if (!queue_.empty()) {
      image = std::move(queue_.front().image);
      decode_cpu_ns = queue_.front().decode_cpu_ns;
      queue_.pop_front();
      changed_.notify_all();
      return true;
    }
    if (error_) std::rethrow_exception(error_);
    return false;
  }

  // Start of a new pass (the synchronous path rewinds; the worker already did).
  void rewind() {
    if (depth_ == 0) reader_.rewind();
  }

 private:
  void run() {
    try {
      std::uint64_t pass = 0;
      for (std::uint64_t produced = 0; limit_ == 0 || produced < limit_; ++produced) {
        if (reader_.next_frame_index() >= frames_) {
          if (loop_ == ReplayLoop::kOnce) break;
          reader_.rewind();
          ++pass;
        }
        Decoded decoded;
        // A frame already past its deadline is skipped without decoding, so
        // a decoder slower than the recording drops frames (as a camera
        // would) instead of falling further and further behind.
        if (too_late_ && too_late_(pass, reader_.next_frame_index())) {
          if (!reader_.read_stored(skipped_)) break;
        } else {
          const std::int64_t cpu0 = thread_cpu_now_ns();
          if (!reader_.read(decoded.image)) break;
          decoded.decode_cpu_ns = thread_cpu_now_ns() - cpu0;
        }
        std::unique_lock lock(mutex_);
        changed_.wait(lock, [this] { return queue_.size() < depth_ || stop_; });
        if (stop_) return;
        queue_.push_back(std::move(decoded));
        changed_.notify_all();
      }
    } catch (...) {
      std::lock_guard lock(mutex_);
      error_ = std::current_exception();
    }
    std::lock_guard lock(mutex_);
    done_ = true;
    changed_.notify_all();
  }

  CameraFrameReader reader_;
  const std::uint64_t frames_, limit_;
  const ReplayLoop loop_;
  const std::size_t depth_;
  const LatePredicate too_late_;
  std::vector<std::uint8_t> skipped_;
  std::thread thread_;
  std::mutex mutex_;
  std::condition_variable changed_;
  struct Decoded {
    cv::Mat image;
    std::int64_t decode_cpu_ns = 0;
  };
  std::deque<Decoded> queue_;
  bool done_ = false, stop_ = false;
  std::exception_ptr error_;
};

}  // namespace

struct ReplaySource::Impl {
  const SequenceReader* reader = nullptr;
  ReplayClock* clock = nullptr;
  Config config;
  // The first due time, for the decode workers.
  std::atomic<std::int64_t> start_ns_shared{std::numeric_limits<std::int64_t>::min()};
  std::vector<std::uint64_t> next_index;  // per camera, within the current pass
  std::vector<std::uint64_t> delivered;   // per camera, over all passes (for frame_limit)
  std::int64_t first_capture_ns = 0;      // earliest capture over all cameras
  std::int64_t loop_period_ns = 0;        // shift of capture times per pass
  std::uint64_t pass = 0;
  std::uint64_t seq = 0;
  std::optional<std::int64_t> start_ns;   // clock time of the first frame's due time
  ReplayStats stats;

  // One consumer_busy answer per capture instant (due time since the start
  // rounded to the shortest frame period, so the frames of one instant, a
  // few ms apart across cameras, share it wherever the start falls), shared
  // by every camera's decoder: the frames of one instant are skipped or kept
  // together, so the consumer's sets stay whole instead of losing members to
  // per-camera decisions.
  std::mutex busy_mutex;
  std::map<std::int64_t, bool> busy_by_instant;
  std::int64_t instant_ns = 1;
  bool consumer_busy_at(std::int64_t due_ns) {
    const std::int64_t since_start = due_ns - start_ns_shared.load(std::memory_order_acquire);
    const std::int64_t instant = (since_start + instant_ns / 2) / instant_ns;
    std::lock_guard lock(busy_mutex);
    const auto it = busy_by_instant.find(instant);
    if (it != busy_by_instant.end()) return it->second;
    const bool busy = config.consumer_busy();
    busy_by_instant.emplace(instant, busy);
    while (busy_by_instant.size() > 256) busy_by_instant.erase(busy_by_instant.begin());
    return busy;
  }

  // Declared last, so destroyed first: each CameraFeed joins its decode
  // worker, and the workers use the members above (start_ns_shared, config,
  // clock, busy_by_instant). Found by ThreadSanitizer (tools/tsan): the map
  // of busy answers was destroyed while a worker could still be writing it.
  std::vector<std::unique_ptr<CameraFeed>> cameras;

  bool camera_active(std::size_t c) const {
    if (next_index[c] >= reader->frame_count(c)) return false;
    return config.frame_limit == 0 || delivered[c] < config.frame_limit;
  }

  // The camera whose next frame was captured first (ties: lower camera index).
  std::optional<std::size_t> pick_camera() const {
    std::optional<std::size_t> best;
    std::int64_t best_time = std::numeric_limits<std::int64_t>::max();
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      if (!camera_active(c)) continue;
      const std::int64_t t = reader->timestamps(c)[next_index[c]].capture_time_ns;
      if (t < best_time) {
        best_time = t;
        best = c;
      }
    }
    return best;
  }

  bool limit_reached() const {
    if (config.frame_limit == 0) return false;
    for (std::size_t c = 0; c < cameras.size(); ++c)
      if (reader->frame_count(c) > 0 && delivered[c] < config.frame_limit) return false;
    return true;
  }
};

ReplaySource::ReplaySource(const SequenceReader& reader, ReplayClock& clock, const Config& config)
    : impl_(std::make_unique<Impl>()) {
  if (config.prefetch_frames > 64)
    precondition_failed("ReplaySource: prefetch_frames must be in [0, 64], got {}", config.prefetch_frames);
  if (config.late_tolerance_ns < 0)
    precondition_failed("ReplaySource: late_tolerance_ns must be >= 0, got {}", config.late_tolerance_ns);
  Impl& s = *impl_;
  s.reader = &reader;
  s.clock = &clock;
  s.config = config;
  std::int64_t first = std::numeric_limits<std::int64_t>::max();
  std::int64_t last_end = std::numeric_limits<std::int64_t>::min();
  for (std::size_t c = 0; c < reader.camera_count(); ++c) {
    CameraFeed::LatePredicate too_late;
    if (config.mode == ReplayMode::kRealtime && (config.skip_late_ns > 0 || config.consumer_busy))
      too_late = [&s, &reader, c](std::uint64_t pass, std::uint64_t index) {
        const std::int64_t start = s.start_ns_shared.load(std::memory_order_acquire);
        if (start == std::numeric_limits<std::int64_t>::min() || index >= reader.frame_count(c)) return false;
        const std::int64_t due = start + reader.timestamps(c)[index].capture_time_ns +
                                 static_cast<std::int64_t>(pass) * s.loop_period_ns - s.first_capture_ns;
        const std::int64_t now = s.clock->now_ns();
        // Whether the consumer takes a frame is known at its due time, not
        // before: a prefetched frame is decoded and judged on delivery.
        if (s.config.consumer_busy && now >= due && s.consumer_busy_at(due)) return true;
        if (s.config.skip_late_ns <= 0) return false;
        return now > due + s.config.skip_late_ns;
      };
    s.cameras.push_back(std::make_unique<CameraFeed>(reader.open_camera(c), reader.frame_count(c), config.loop,
                                                     config.frame_limit, config.prefetch_frames, std::move(too_late)));
    const auto& ts = reader.timestamps(c);
    if (ts.empty()) continue;
    first = std::min(first, ts.front().capture_time_ns);
    // One nominal frame period after a camera's last frame is where the next
    // pass can start without two frames of that camera coinciding.
    const auto period_ns = static_cast<std::int64_t>(1e9 / reader.description().cameras[c].fps + 0.5);
    last_end = std::max(last_end, ts.back().capture_time_ns + period_ns);
  }
  if (first == std::numeric_limits<std::int64_t>::max())
    precondition_failed("ReplaySource: the sequence '{}' has no usable frames", reader.directory().string());
  s.first_capture_ns = first;
  s.loop_period_ns = last_end - first;
  double max_fps = 0;
  for (const SequenceCamera& cam : reader.description().cameras) max_fps = std::max(max_fps, cam.fps);
  s.instant_ns = std::max<std::int64_t>(1, static_cast<std::int64_t>(1e9 / std::max(1.0, max_fps)));
  s.next_index.assign(reader.camera_count(), 0);
  s.delivered.assign(reader.camera_count(), 0);
}

ReplaySource::~ReplaySource() = default;

std::optional<ReplayFrame> ReplaySource::next() {
  const std::atomic<bool>* stop = impl_->config.stop;
  for (;;) {
    if (stop && stop->load(std::memory_order_relaxed)) return std::nullopt;
    std::optional<ReplayFrame> frame = next_or_skipped();
    if (!frame || !frame->image.empty()) return frame;
    ++impl_->stats.skipped_late;  // decoded too late to matter: dropped like a camera's overrun frame
    if (impl_->config.on_skipped) impl_->config.on_skipped(frame->camera);
  }
}

std::optional<ReplayFrame> ReplaySource::next_or_skipped() {
  Impl& s = *impl_;
  if (s.limit_reached()) return std::nullopt;
  std::optional<std::size_t> camera = s.pick_camera();
  if (!camera) {
    if (s.config.loop == ReplayLoop::kOnce) return std::nullopt;
    // Every camera reached its end: start the next pass. Shifted capture
    // times stay below 2^62 + 2^61 (capture times are at most 2^62), so
    // they and the due times derived from them cannot overflow; a loop
    // ends there, after 2^61 ns (73 years) of sequence time.
    if (s.loop_period_ns > 0 && static_cast<std::int64_t>(s.pass + 1) > (kMaxCaptureTimeNs / 2) / s.loop_period_ns)
      return std::nullopt;
    ++s.pass;
    ++s.stats.loop_passes;
    for (std::size_t c = 0; c < s.cameras.size(); ++c) {
      s.cameras[c]->rewind();
      s.next_index[c] = 0;
    }
    camera = s.pick_camera();
    if (!camera) return std::nullopt;
  }
  const std::size_t c = *camera;
  const FrameTimestamp& ts = s.reader->timestamps(c)[s.next_index[c]];
  const std::int64_t shifted_capture_ns = ts.capture_time_ns + static_cast<std::int64_t>(s.pass) * s.loop_period_ns;

  std::int64_t due_ns = 0;
  if (s.config.mode == ReplayMode::kRealtime) {
    if (!s.start_ns) {
      s.start_ns = s.clock->now_ns();
      s.start_ns_shared.store(*s.start_ns, std::memory_order_release);
    }
    due_ns = *s.start_ns + (shifted_capture_ns - s.first_capture_ns);
    s.clock->sleep_until_ns(due_ns);
  }
  // Decoding happens after the wait so a frame is as fresh as a live one;
  // decoding slower than the frame rate shows up as lateness.
  ReplayFrame frame;
  if (!s.cameras[c]->next(frame.image, s.pass, frame.decode_cpu_ns))
    fail(ErrorCode::kFormat, "'{}': camera '{}' frame {}: video ended before its timestamps",
         s.reader->directory().string(), s.reader->description().cameras[c].camera.id, s.next_index[c]);
  frame.delivered_ns = s.clock->now_ns();
  // A frame decoded ahead meets the consumer's answer for its instant here,
  // at its due time, as the worker's skip would have (consumer_busy).
  if (s.config.mode == ReplayMode::kRealtime && s.config.consumer_busy && !frame.image.empty() &&
      s.consumer_busy_at(due_ns))
    frame.image.release();
  if (s.config.mode == ReplayMode::kRealtime) {
    // Skipping is decided once, before decoding (CameraFeed). A frame that
    // was decoded is delivered even if decoding made it later than
    // skip_late_ns: discarding it here would, whenever one decode takes
    // longer than skip_late_ns (a loaded machine), throw away every frame
    // the decoder ever finishes — measured in a soak under load 14: minutes
    // without a single delivered frame.
    const std::int64_t lateness = frame.delivered_ns - due_ns;
    if (lateness > s.config.late_tolerance_ns) ++s.stats.late;
    s.stats.max_lateness_ns = std::max(s.stats.max_lateness_ns, lateness);
  }
  const bool skipped = frame.image.empty();
  if (!skipped) {
    frame.seq = s.seq++;
    ++s.stats.delivered;
  }
  frame.camera = c;
  frame.camera_id = s.reader->description().cameras[c].camera.id;
  frame.frame_index = ts.frame_index;
  frame.loop_pass = s.pass;
  frame.capture_time_ns = shifted_capture_ns;
  frame.device_sequence = ts.device_sequence;
  frame.flags = ts.flags;
  ++s.next_index[c];
  ++s.delivered[c];
  return frame;
}

const ReplayStats& ReplaySource::stats() const noexcept { return impl_->stats; }

}  // namespace facestream
