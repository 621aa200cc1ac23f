// ReplaySource: a recorded sequence standing in for live cameras.
//
// It delivers the frames of every camera of a sequence one at a time, in
// the order they were captured (by capture time, ties broken by camera
// order), as a live multi-camera capture would deliver them. A plain class:
// next() is one step; the runtime adapts it into its graph's source node
// (style.md: no TBB here).
//
// Modes (ReplaySource::Config):
//  * kRealtime: frame k is returned no earlier than
//      start + (capture_time_ns[k] − capture_time_ns[first])
//    on the injected ReplayClock, so the recorded rhythm (including jitter
//    and dropped frames) is reproduced. A consumer slower than the recording
//    still gets every frame, late; late frames are counted.
//  * kFast: every frame as soon as the consumer asks, no waiting.
// `loop`: at the end, start again from frame 0; capture times keep
// increasing (each pass is shifted by the recording's duration plus one
// frame period), so downstream code sees one monotonic stream.
// `frame_limit`: stop after this many frames per camera (counted across
// loops); 0 = no limit.
//
// Cameras with different usable frame counts (a recovered recording) are
// each replayed to their own end; a loop starts when all have ended.
//
// Decoding: each camera's frames are decoded in order by a worker thread of
// its own, `prefetch_frames` ahead (Config); 0 keeps all work on the thread
// calling next(). Pacing (the clock) always stays on the calling thread.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "facestream/replay/sequence_reader.h"

namespace facestream {

/// The time base a ReplaySource paces against. Injected so tests can run a
/// realtime replay deterministically (SimulatedReplayClock).
class ReplayClock {
 public:
  virtual ~ReplayClock() = default;
  /// Current time, nanoseconds, monotonic.
  virtual std::int64_t now_ns() = 0;
  /// Returns once now_ns() ≥ `deadline_ns` (immediately if it already is).
  virtual void sleep_until_ns(std::int64_t deadline_ns) = 0;
};

/// CLOCK_MONOTONIC (std::chrono::steady_clock), the capture clock of live cameras.
class SteadyReplayClock final : public ReplayClock {
 public:
  std::int64_t now_ns() override;
  void sleep_until_ns(std::int64_t deadline_ns) override;
};

/// A clock that only moves when told to: sleep_until_ns jumps straight to
/// the deadline, advance_ns models time spent by a consumer. Not thread-safe.
class SimulatedReplayClock final : public ReplayClock {
 public:
  explicit SimulatedReplayClock(std::int64_t start_ns = 0) : now_(start_ns) {}
  std::int64_t now_ns() override { return now_; }
  void sleep_until_ns(std::int64_t deadline_ns) override;
  /// Moves time forward by `delta_ns` ≥ 0.
  void advance_ns(std::int64_t delta_ns);
  /// Number of sleep_until_ns calls that actually had to wait.
  std::size_t waits() const noexcept { return waits_; }

 private:
  std::int64_t now_;
  std::size_t waits_ = 0;
};

enum class ReplayMode { kRealtime, kFast };
enum class ReplayLoop { kOnce, kLoop };

/// One delivered frame: what a live camera source emits.
struct ReplayFrame {
  std::uint64_t seq = 0;             ///< delivery order over all cameras, 0, 1, ...
  std::size_t camera = 0;            ///< index into the sequence's cameras
  std::string camera_id;             ///< its id ("cam0")
  std::uint64_t frame_index = 0;     ///< index within the recording (resets each loop)
  std::uint64_t loop_pass = 0;       ///< 0 on the first pass
  std::int64_t capture_time_ns = 0;  ///< recorded capture time, shifted by loop_pass × loop period
  std::int64_t delivered_ns = 0;     ///< the ReplayClock's time when next() returned it
  std::uint64_t device_sequence = 0; ///< as recorded
  std::uint32_t flags = 0;           ///< as recorded (FrameFlags)
  cv::Mat image;                     ///< CV_8UC3 BGR or CV_8UC1; owned by this frame
  std::int64_t decode_cpu_ns = 0;    ///< CPU time its decoding took (on whichever thread decoded it); 0 if skipped
};

struct ReplayStats {
  std::uint64_t delivered = 0;    ///< frames returned by next()
  std::uint64_t late = 0;         ///< realtime: frames returned after their due time (consumer too slow)
  std::int64_t max_lateness_ns = 0;
  std::uint64_t loop_passes = 0;  ///< completed passes
  std::uint64_t skipped_late = 0; ///< realtime: frames dropped for being too late (skip_late_ns) or unwanted (consumer_busy), undecoded where the decode worker reached them late
};

class ReplaySource {
 public:
  struct Config {
    ReplayMode mode = ReplayMode::kRealtime;  ///< replay.mode: realtime | fast
    ReplayLoop loop = ReplayLoop::kOnce;      ///< replay.loop
    std::uint64_t frame_limit = 0;            ///< replay.frames: per camera, 0 = all
    /// A realtime frame counts as late when delivered more than this after
    /// its due time, nanoseconds (≥ 0).
    std::int64_t late_tolerance_ns = 1'000'000;
    /// Frames each camera decodes ahead on its own worker thread, [0, 64];
    /// 0 = decode on the thread calling next(). With a worker per camera the
    /// cameras decode in parallel (a 640×480 noisy FFV1 frame costs ~18 ms
    /// on one core, so two cameras at 30 fps need more than one core).
    std::size_t prefetch_frames = 2;
    /// Realtime only: a frame more than this past its due time when its
    /// decoder gets to it is dropped without decoding (counted in
    /// ReplayStats::skipped_late), so a decoder or consumer slower than the
    /// recording loses frames like a live camera does instead of drifting
    /// ever further behind. A frame that was decoded is always delivered, so
    /// a delivered frame is at most skip_late_ns + one decode late.
    /// Nanoseconds; 0 = never drop (every frame, late).
    /// Needs a thread-safe ReplayClock when prefetch_frames > 0.
    std::int64_t skip_late_ns = 0;
    /// Optional: when it becomes true, next() returns nullopt as soon as it
    /// notices (between skipped frames and after each wait), so a consumer
    /// can stop a replay that is catching up or waiting. Must outlive the source.
    const std::atomic<bool>* stop = nullptr;
    /// Realtime only, optional: a frame for which this returns true at its
    /// due time is skipped (counted in skipped_late), as a live camera's
    /// frame is lost when nobody takes it; undecoded when the decode worker
    /// reaches it after its due time, else dropped once decoded. Asked once
    /// per capture instant, at or after that instant, never for a frame
    /// still ahead: a worker prefetching up to prefetch_frames ahead would
    /// otherwise judge a frame by a backlog that clears before it is due
    /// (the avatar's first streaming second lost 2-4 frames so).
    /// Called from the decode workers and next(); must be thread-safe.
    std::function<bool()> consumer_busy = {};
    /// Optional: called once for every frame skipped without decoding (the
    /// frame's camera index), on the thread calling next() and as the skip
    /// happens, so a consumer counts drops when they occur rather than when
    /// the next frame arrives (a long run of skips would otherwise be
    /// reported late, in one burst).
    std::function<void(std::size_t camera)> on_skipped = {};
  };

  /// Replays `reader` (which must outlive the source) paced by `clock`
  /// (which must outlive it too; unused in kFast except for delivered_ns).
  /// Throws std::invalid_argument if the sequence has no frames at all,
  /// Error as SequenceReader::open_camera.
  ReplaySource(const SequenceReader& reader, ReplayClock& clock, const Config& config);
  ~ReplaySource();
  ReplaySource(const ReplaySource&) = delete;
  ReplaySource& operator=(const ReplaySource&) = delete;

  /// Returns the next frame (waiting on the clock in kRealtime), or nullopt
  /// at the end of the stream (end of the recording, or the frame limit).
  /// Throws Error(kFormat) naming the file and frame if a frame cannot be decoded.
  std::optional<ReplayFrame> next();

  const ReplayStats& stats() const noexcept;

 private:
  std::optional<ReplayFrame> next_or_skipped();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream
