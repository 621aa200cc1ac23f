// Pipeline metrics: per-stage and end-to-end latency, throughput, drops by
// reason, camera states. Thread-safe: stages record from worker threads while
// the sink or a reporter reads summaries.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "facestream/core/clock.h"  // monotonic_now_ns, thread_cpu_now_ns: the clocks metrics are taken on

namespace facestream {

/// min / p50 / p99 / max of a set of latencies, in milliseconds.
struct LatencySummary {
  std::size_t count = 0;
  double min_ms = 0, p50_ms = 0, p99_ms = 0, max_ms = 0, mean_ms = 0;
};

/// Latencies in a fixed-size log-linear histogram (after HdrHistogram), so
/// that a stream running for hours keeps the same memory as one running for
/// seconds. Values below 128 ns are kept exactly; above, every power-of-two
/// octave is split into 64 equal buckets, so a bucket spans at most 1/64 of
/// its lower bound and a percentile is reported within 0.8 % of the sample
/// it stands for (values above ~73 minutes share the last bucket). count,
/// min, max and mean are exact. A plain value: not thread-safe (see
/// LatencyRecorder).
class LatencyHistogram {
 public:
  static constexpr std::size_t kBuckets = 2368;  ///< 128 exact + 35 octaves x 64

  LatencyHistogram();
  /// Adds one sample; a negative one counts as 0.
  void record_ns(std::int64_t nanoseconds);
  std::uint64_t count() const noexcept { return count_; }
  /// min / p50 / p99 / max / mean in milliseconds (percentiles by nearest
  /// rank over the buckets, clamped to [min, max]); all zero if empty.
  LatencySummary summary() const;
  /// The samples recorded into this histogram since `earlier`, a copy of it
  /// taken before: one window of a stream. The window's min and max are
  /// bucket-accurate (0.8 %); its count and mean are exact.
  LatencyHistogram since(const LatencyHistogram& earlier) const;
  /// Calls `f(value_ms, count)` for every non-empty bucket in increasing
  /// order, `value_ms` being the bucket's midpoint (or its exact value).
  template <class F>
  void for_each_bucket(F&& f) const {
    for (std::size_t i = 0; i < kBuckets; ++i)
      if (counts_[i]) f(bucket_midpoint_ns(i) * 1e-6, counts_[i]);
  }

 private:
  static std::size_t bucket_of(std::uint64_t nanoseconds) noexcept;
  static double bucket_midpoint_ns(std::size_t bucket) noexcept;

  std::vector<std::uint64_t> counts_;  // kBuckets, allocated once
  std::uint64_t count_ = 0;
  std::int64_t min_ns_ = 0, max_ns_ = 0;
  double sum_ns_ = 0;
};

/// A LatencyHistogram for one named quantity, shared between threads. The
/// first `warmup` samples are counted but left out of the summary (caches,
/// JIT'd shaders and first-frame allocations are not steady state).
class LatencyRecorder {
 public:
  explicit LatencyRecorder(std::size_t warmup = 0) : warmup_(warmup) {}
  void record_ns(std::int64_t nanoseconds);
  /// Summary over the samples after the warm-up (all zero if none).
  LatencySummary summary() const;
  /// A copy of the samples after the warm-up.
  LatencyHistogram histogram() const;
  std::size_t total_count() const;

 private:
  std::size_t warmup_;
  mutable std::mutex mutex_;
  std::size_t seen_ = 0;
  LatencyHistogram histogram_;
};

/// Everything a run reports. Stage names and drop reasons are free-form
/// strings so new stages need no change here. Memory does not grow with the
/// number of frames (histograms, counters, one counter per second of run
/// time for fps over time), so a live display can run for hours.
class PipelineMetrics {
 public:
  explicit PipelineMetrics(std::size_t warmup_frames = 0);

  /// Latency of `stage` for one frame.
  void record_stage_ns(std::string_view stage, std::int64_t nanoseconds);
  /// CPU time (this thread's) `stage` spent on one set: where the cores go,
  /// which wall-clock latency hides when stages share them.
  void record_stage_cpu_ns(std::string_view stage, std::int64_t nanoseconds);
  /// One observation of a count-valued quantity (e.g. "sample_age_frames").
  void record_count(std::string_view quantity, std::uint64_t value);
  /// Capture timestamp → render complete, for one output frame, and its
  /// completion time (monotonic ns) for the fps-over-time series.
  void record_frame_done(std::int64_t end_to_end_ns, std::int64_t completed_at_ns);
  /// One frame dropped for `reason` (e.g. "sync_unmatched", "in_flight_limit").
  void count_drop(std::string_view reason, std::uint64_t n = 1);
  /// A camera's current state ("running", "retrying", "stopped").
  void set_camera_state(std::string_view camera, std::string_view state);
  /// A stage threw on a frame: counted as a drop "stage_error:<stage>" and the message kept (last 16).
  void record_stage_error(std::string_view stage, std::string_view message);

  std::uint64_t frames_done() const;
  std::map<std::string, std::uint64_t> drops() const;
  std::uint64_t total_drops() const;
  LatencySummary end_to_end() const;
  std::map<std::string, LatencySummary> stages() const;
  /// Per-stage CPU time summaries (ms), from record_stage_cpu_ns.
  std::map<std::string, LatencySummary> stage_cpu() const;
  /// Summaries of the counts (the "_ms" fields hold the counts themselves).
  std::map<std::string, LatencySummary> counts() const;
  /// The end-to-end latencies after warm-up (e.g. to plot, or to diff two
  /// copies for one window of a soak).
  LatencyHistogram end_to_end_histogram() const;
  /// Frames completed per one-second bucket since the first completion.
  std::vector<double> fps_over_time() const;
  /// Frames per second between the first and last completion after warm-up.
  double fps() const;
  /// Drops of every reason per one-second bucket since this object was
  /// made (the run's start, warm-up included): whether they come at start-up
  /// or spread over the run.
  std::vector<std::uint32_t> drops_over_time() const;

  /// {"fps", "frames", "drops": {...}, "latency_ms": {"end_to_end": {min,p50,p99,max,mean,count}, STAGE: {...}},
  ///  "cpu_ms": {STAGE: {...}}, "counts": {QUANTITY: {min,p50,p99,max,mean,count}},
  ///  "drops_per_second": [...], "camera_state": {...}, "stage_errors": [...]}
  nlohmann::json to_json() const;

 private:
  LatencyRecorder& recorder(std::map<std::string, LatencyRecorder, std::less<>>& table, std::string_view name);

  std::size_t warmup_;
  mutable std::mutex mutex_;
  std::map<std::string, LatencyRecorder, std::less<>> stages_;
  std::map<std::string, LatencyRecorder, std::less<>> stage_cpu_;
  std::map<std::string, LatencyRecorder, std::less<>> counts_;  // values stored as "nanoseconds" = the count
  LatencyRecorder end_to_end_{0};
  std::uint64_t frames_done_ = 0;
  std::uint64_t completions_ = 0;                  // after warm-up
  std::int64_t first_completion_ns_ = 0, last_completion_ns_ = 0;
  std::vector<std::uint32_t> completions_per_second_;  // since the first completion
  std::map<std::string, std::uint64_t, std::less<>> drops_;
  std::int64_t created_ns_ = 0;
  std::vector<std::uint32_t> drops_per_second_;  // since created_ns_
  std::map<std::string, std::string, std::less<>> camera_state_;
  std::vector<std::string> stage_errors_;
};


}  // namespace facestream
