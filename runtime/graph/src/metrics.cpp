#include "facestream/runtime/metrics.h"

#include <algorithm>
#include <cmath>
#include <ctime>

#include <nlohmann/json.hpp>

#include "facestream/core/clock.h"

namespace facestream {

// Bucket layout: 0..127 exact; from 128 on, octave [2^m, 2^(m+1)) (m >= 7)
// is split by its top 7 bits: shift = m - 6, sub = v >> shift in [64, 128).
namespace {
constexpr int kSubBits = 6;
constexpr std::uint64_t kExact = std::uint64_t{2} << kSubBits;  // 128
constexpr std::uint64_t kSub = std::uint64_t{1} << kSubBits;    // 64
}  // namespace

LatencyHistogram::LatencyHistogram() : counts_(kBuckets, 0) {}

std::size_t LatencyHistogram::bucket_of(std::uint64_t v) noexcept {
  if (v < kExact) return static_cast<std::size_t>(v);
  const int msb = 63 - __builtin_clzll(v);
  const int shift = msb - kSubBits;
  const std::uint64_t sub = v >> shift;
  const std::size_t i = kExact + static_cast<std::size_t>(shift - 1) * kSub + static_cast<std::size_t>(sub - kSub);
  return std::min(i, kBuckets - 1);
}

double LatencyHistogram::bucket_midpoint_ns(std::size_t i) noexcept {
  if (i < kExact) return static_cast<double>(i);
  const std::size_t shift = (i - kExact) / kSub + 1;
  const double sub = static_cast<double>(kSub + (i - kExact) % kSub);
  return (sub + 0.5) * std::ldexp(1.0, static_cast<int>(shift));
}

void LatencyHistogram::record_ns(std::int64_t nanoseconds) {
  const std::int64_t v = std::max<std::int64_t>(nanoseconds, 0);
  ++counts_[bucket_of(static_cast<std::uint64_t>(v))];
  min_ns_ = count_ == 0 ? v : std::min(min_ns_, v);
  max_ns_ = count_ == 0 ? v : std::max(max_ns_, v);
  sum_ns_ += static_cast<double>(v);
  ++count_;
}

LatencySummary LatencyHistogram::summary() const {
  LatencySummary s;
  s.count = count_;
  if (count_ == 0) return s;
  const double lo = static_cast<double>(min_ns_), hi = static_cast<double>(max_ns_);
  // Nearest rank: the bucket holding the k-th smallest sample, k = ceil(p n).
  const auto rank = [&](double p) {
    const auto k = std::clamp<std::uint64_t>(
        static_cast<std::uint64_t>(std::ceil(p / 100.0 * static_cast<double>(count_))), 1, count_);
    std::uint64_t seen = 0;
    for (std::size_t i = 0; i < kBuckets; ++i) {
      seen += counts_[i];
      if (seen >= k) return std::clamp(bucket_midpoint_ns(i), lo, hi);
    }
    return hi;
  };
  s.min_ms = lo * 1e-6;
  s.max_ms = hi * 1e-6;
  s.p50_ms = rank(50) * 1e-6;
  s.p99_ms = rank(99) * 1e-6;
  s.mean_ms = sum_ns_ / static_cast<double>(count_) * 1e-6;
  return s;
}

LatencyHistogram LatencyHistogram::since(const LatencyHistogram& earlier) const {
  LatencyHistogram w;
  w.count_ = count_ >= earlier.count_ ? count_ - earlier.count_ : 0;
  w.sum_ns_ = std::max(0.0, sum_ns_ - earlier.sum_ns_);
  std::size_t first = kBuckets, last = 0;
  for (std::size_t i = 0; i < kBuckets; ++i) {
    w.counts_[i] = counts_[i] >= earlier.counts_[i] ? counts_[i] - earlier.counts_[i] : 0;
    if (w.counts_[i]) {
      first = std::min(first, i);
      last = i;
    }
  }
  if (first < kBuckets) {
    // The window's extremes are known to their buckets; clamp to the whole
    // run's, which are exact.
    w.min_ns_ = std::max(min_ns_, static_cast<std::int64_t>(bucket_midpoint_ns(first)));
    w.max_ns_ = std::min(max_ns_, static_cast<std::int64_t>(bucket_midpoint_ns(last)));
    w.min_ns_ = std::min(w.min_ns_, w.max_ns_);
  }
  return w;
}

void LatencyRecorder::record_ns(std::int64_t nanoseconds) {
  std::lock_guard lock(mutex_);
  if (seen_++ < warmup_) return;
  histogram_.record_ns(nanoseconds);
}

LatencyHistogram LatencyRecorder::histogram() const {
  std::lock_guard lock(mutex_);
  return histogram_;
}

LatencySummary LatencyRecorder::summary() const {
  std::lock_guard lock(mutex_);
  return histogram_.summary();
}

std::size_t LatencyRecorder::total_count() const {
  std::lock_guard lock(mutex_);
  return seen_;
}

LatencyRecorder& PipelineMetrics::recorder(std::map<std::string, LatencyRecorder, std::less<>>& table, std::string_view name) {
  std::lock_guard lock(mutex_);
  auto it = table.find(name);
  if (it == table.end()) it = table.try_emplace(std::string(name), warmup_).first;
  return it->second;  // std::map nodes are stable
}

void PipelineMetrics::record_stage_ns(std::string_view stage, std::int64_t nanoseconds) {
  recorder(stages_, stage).record_ns(nanoseconds);
}

void PipelineMetrics::record_stage_cpu_ns(std::string_view stage, std::int64_t nanoseconds) {
  recorder(stage_cpu_, stage).record_ns(nanoseconds);
}

void PipelineMetrics::record_count(std::string_view quantity, std::uint64_t value) {
  recorder(counts_, quantity).record_ns(static_cast<std::int64_t>(std::min<std::uint64_t>(value, INT64_MAX)));
}

void PipelineMetrics::record_frame_done(std::int64_t end_to_end_ns, std::int64_t completed_at_ns) {
  std::lock_guard lock(mutex_);
  ++frames_done_;
  if (frames_done_ <= warmup_) return;
  end_to_end_.record_ns(end_to_end_ns);
  if (completions_ == 0) first_completion_ns_ = last_completion_ns_ = completed_at_ns;
  last_completion_ns_ = std::max(last_completion_ns_, completed_at_ns);
  ++completions_;
  // One counter per second of run time (not per frame): bounded by how long
  // the stream runs, ~14 KB an hour.
  const auto second =
      static_cast<std::size_t>(std::max<std::int64_t>(0, completed_at_ns - first_completion_ns_) / 1'000'000'000);
  if (second >= completions_per_second_.size()) completions_per_second_.resize(second + 1, 0);
  ++completions_per_second_[second];
}

PipelineMetrics::PipelineMetrics(std::size_t warmup_frames) : warmup_(warmup_frames), created_ns_(monotonic_now_ns()) {}

void PipelineMetrics::count_drop(std::string_view reason, std::uint64_t n) {
  const auto second = static_cast<std::size_t>(std::max<std::int64_t>(0, monotonic_now_ns() - created_ns_) / 1'000'000'000);
  std::lock_guard lock(mutex_);
  auto it = drops_.find(reason);
  if (it == drops_.end()) it = drops_.emplace(std::string(reason), 0).first;
  it->second += n;
  // Bounded by the run's length, like completions_per_second_.
  if (second >= drops_per_second_.size()) drops_per_second_.resize(second + 1, 0);
  drops_per_second_[second] += static_cast<std::uint32_t>(std::min<std::uint64_t>(n, UINT32_MAX));
}

std::vector<std::uint32_t> PipelineMetrics::drops_over_time() const {
  std::lock_guard lock(mutex_);
  return drops_per_second_;
}

void PipelineMetrics::set_camera_state(std::string_view camera, std::string_view state) {
  std::lock_guard lock(mutex_);
  camera_state_[std::string(camera)] = std::string(state);
}

void PipelineMetrics::record_stage_error(std::string_view stage, std::string_view message) {
  count_drop(std::string("stage_error:") + std::string(stage));
  std::lock_guard lock(mutex_);
  if (stage_errors_.size() >= 16) stage_errors_.erase(stage_errors_.begin());
  stage_errors_.push_back(std::string(stage) + ": " + std::string(message));
}

std::uint64_t PipelineMetrics::frames_done() const {
  std::lock_guard lock(mutex_);
  return frames_done_;
}

std::map<std::string, std::uint64_t> PipelineMetrics::drops() const {
  std::lock_guard lock(mutex_);
  return {drops_.begin(), drops_.end()};
}

std::uint64_t PipelineMetrics::total_drops() const {
  std::uint64_t total = 0;
  for (const auto& [reason, n] : drops()) total += n;
  return total;
}

LatencySummary PipelineMetrics::end_to_end() const { return end_to_end_.summary(); }

LatencyHistogram PipelineMetrics::end_to_end_histogram() const { return end_to_end_.histogram(); }

std::map<std::string, LatencySummary> PipelineMetrics::stages() const {
  std::lock_guard lock(mutex_);
  std::map<std::string, LatencySummary> out;
  for (const auto& [name, recorder] : stages_) out[name] = recorder.summary();
  return out;
}

std::map<std::string, LatencySummary> PipelineMetrics::stage_cpu() const {
  std::lock_guard lock(mutex_);
  std::map<std::string, LatencySummary> out;
  for (const auto& [name, recorder] : stage_cpu_) out[name] = recorder.summary();
  return out;
}

std::map<std::string, LatencySummary> PipelineMetrics::counts() const {
  std::lock_guard lock(mutex_);
  std::map<std::string, LatencySummary> out;
  for (const auto& [name, recorder] : counts_) {
    LatencySummary s = recorder.summary();  // in "ms" of the stored "ns": scale back to the count
    for (double* v : {&s.min_ms, &s.p50_ms, &s.p99_ms, &s.max_ms, &s.mean_ms}) *v *= 1e6;
    out[name] = s;
  }
  return out;
}

std::vector<double> PipelineMetrics::fps_over_time() const {
  std::lock_guard lock(mutex_);
  return {completions_per_second_.begin(), completions_per_second_.end()};
}

double PipelineMetrics::fps() const {
  std::lock_guard lock(mutex_);
  if (completions_ < 2) return 0.0;
  const double seconds = static_cast<double>(last_completion_ns_ - first_completion_ns_) * 1e-9;
  return seconds > 0 ? static_cast<double>(completions_ - 1) / seconds : 0.0;
}

namespace {

nlohmann::json summary_json(const LatencySummary& s) {
  return {{"min", s.min_ms}, {"p50", s.p50_ms}, {"p99", s.p99_ms}, {"max", s.max_ms}, {"mean", s.mean_ms},
          {"count", s.count}};
}

}  // namespace

nlohmann::json PipelineMetrics::to_json() const {
  nlohmann::json j;
  j["fps"] = fps();
  j["frames"] = frames_done();
  j["drops"] = nlohmann::json::object();
  for (const auto& [reason, n] : drops()) j["drops"][reason] = n;
  j["drops_per_second"] = drops_over_time();
  j["latency_ms"]["end_to_end"] = summary_json(end_to_end());
  for (const auto& [stage, s] : stages()) j["latency_ms"][stage] = summary_json(s);
  j["cpu_ms"] = nlohmann::json::object();
  for (const auto& [stage, s] : stage_cpu()) j["cpu_ms"][stage] = summary_json(s);
  j["counts"] = nlohmann::json::object();
  for (const auto& [quantity, s] : counts()) j["counts"][quantity] = summary_json(s);
  std::lock_guard lock(mutex_);
  j["camera_state"] = nlohmann::json::object();
  for (const auto& [camera, state] : camera_state_) j["camera_state"][camera] = state;
  j["stage_errors"] = stage_errors_;
  j["warmup_frames"] = warmup_;
  return j;
}

}  // namespace facestream
