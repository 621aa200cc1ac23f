// PipelineMetrics: fixed-memory latency histograms (nearest-rank percentiles
// within the bucket precision), warm-up excluded, fps over time, JSON shape.
#include "facestream/runtime/metrics.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <nlohmann/json.hpp>
#include <gtest/gtest.h>

namespace facestream {
namespace {

// Exact nearest-rank percentile of `v` (the reference the histogram approximates).
double nearest_rank(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  return v[std::clamp<std::size_t>(k, 1, v.size()) - 1];
}

TEST(LatencyHistogram, NearestRankPercentilesWithinTheBucketPrecision) {
  LatencyHistogram h;
  for (int i = 100; i >= 1; --i) h.record_ns(i * 1'000'000LL);  // 1..100 ms, any order
  const LatencySummary s = h.summary();
  EXPECT_EQ(s.count, 100u);
  EXPECT_DOUBLE_EQ(s.min_ms, 1);  // count, min, max and mean are exact
  EXPECT_DOUBLE_EQ(s.max_ms, 100);
  EXPECT_DOUBLE_EQ(s.mean_ms, 50.5);
  EXPECT_NEAR(s.p50_ms, 50, 50 * 0.008);
  EXPECT_NEAR(s.p99_ms, 99, 99 * 0.008);
}

TEST(LatencyHistogram, ValuesBelow128NanosecondsAreExact) {
  LatencyHistogram h;
  for (int i = 0; i < 128; ++i) h.record_ns(i);
  h.record_ns(-5);  // a clock step backwards counts as 0
  const LatencySummary s = h.summary();
  EXPECT_EQ(s.count, 129u);
  EXPECT_DOUBLE_EQ(s.min_ms, 0);
  EXPECT_DOUBLE_EQ(s.p50_ms, 63e-6);
}

TEST(LatencyHistogram, AMillionSamplesFromMicrosecondsToAnHourKeepTheirPercentiles) {
  // Log-uniform over 1 us .. 1 h, plus one beyond the last bucket (~73 min).
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> log_ns(std::log(1e3), std::log(3.6e12));
  LatencyHistogram h;
  std::vector<double> exact_ms;
  for (int i = 0; i < 1'000'000; ++i) {
    const auto ns = static_cast<std::int64_t>(std::exp(log_ns(rng)));
    h.record_ns(ns);
    exact_ms.push_back(static_cast<double>(ns) * 1e-6);
  }
  h.record_ns(10'000'000'000'000LL);  // 2.8 h
  exact_ms.push_back(1e7);
  const LatencySummary s = h.summary();
  EXPECT_EQ(s.count, exact_ms.size());
  EXPECT_DOUBLE_EQ(s.max_ms, 1e7);
  for (const double p : {50.0, 99.0}) {
    const double want = nearest_rank(exact_ms, p);
    EXPECT_NEAR(p == 50.0 ? s.p50_ms : s.p99_ms, want, want * 0.008) << "p" << p;
  }
}

TEST(LatencyHistogram, SinceAnEarlierCopyIsOneWindow) {
  LatencyHistogram h;
  for (int i = 0; i < 100; ++i) h.record_ns(10'000'000);  // 10 ms
  const LatencyHistogram before = h;
  for (int i = 0; i < 50; ++i) h.record_ns(20'000'000);  // 20 ms
  const LatencySummary w = h.since(before).summary();
  EXPECT_EQ(w.count, 50u);
  EXPECT_NEAR(w.mean_ms, 20, 1e-9);
  EXPECT_NEAR(w.p50_ms, 20, 20 * 0.008);
  EXPECT_NEAR(w.min_ms, 20, 20 * 0.008);
  EXPECT_DOUBLE_EQ(w.max_ms, 20);  // clamped to the run's exact max
  EXPECT_EQ(h.since(h).count(), 0u);
}

TEST(PipelineMetrics, FpsOverTimeCountsFramesPerSecondOfRunTime) {
  PipelineMetrics m;
  for (const std::int64_t t : {0LL, 500'000'000LL, 1'200'000'000LL, 2'900'000'000LL, 2'950'000'000LL})
    m.record_frame_done(1'000'000, 10'000'000'000LL + t);
  EXPECT_EQ(m.fps_over_time(), (std::vector<double>{2, 1, 2}));
  EXPECT_NEAR(m.fps(), 4 / 2.95, 1e-9);
}

TEST(PipelineMetrics, WarmupFramesAreLeftOutOfLatencies) {
  PipelineMetrics m(2);
  m.record_frame_done(1'000'000'000, 0);  // warm-up: 1 s
  m.record_frame_done(1'000'000'000, 1);
  for (int i = 0; i < 10; ++i) m.record_frame_done(10'000'000, 1'000'000'000 + i * 100'000'000LL);
  EXPECT_EQ(m.frames_done(), 12u);
  EXPECT_DOUBLE_EQ(m.end_to_end().max_ms, 10.0);
  EXPECT_NEAR(m.fps(), 10.0, 1e-9);
}

TEST(PipelineMetrics, JsonHasTheDocumentedShape) {
  PipelineMetrics m;
  m.record_stage_ns("detect", 2'000'000);
  m.record_frame_done(5'000'000, 0);
  m.record_frame_done(6'000'000, 33'000'000);
  m.count_drop("sync_unmatched");
  m.count_drop("sync_unmatched", 2);
  m.record_stage_error("aam", "boom");
  m.set_camera_state("cam0", "running");
  const nlohmann::json j = m.to_json();
  EXPECT_EQ(j["frames"], 2);
  EXPECT_EQ(j["drops"]["sync_unmatched"], 3);
  EXPECT_EQ(j["drops"]["stage_error:aam"], 1);
  EXPECT_NEAR(j["latency_ms"]["end_to_end"]["p50"].get<double>(), 5.0, 5.0 * 0.008);
  EXPECT_DOUBLE_EQ(j["latency_ms"]["detect"]["max"].get<double>(), 2.0);
  EXPECT_TRUE(j.contains("fps"));
  EXPECT_EQ(j["camera_state"]["cam0"], "running");
  EXPECT_EQ(j["stage_errors"][0], "aam: boom");
  // All four drops came within the first second of the object's life.
  ASSERT_EQ(j["drops_per_second"].size(), 1u);
  EXPECT_EQ(j["drops_per_second"][0], 4);
}

}  // namespace
}  // namespace facestream
