// Tests of weighted sample elimination in the kernel space (issue 26;
// Yuksel, EG 2015): more even than the single pass, the exact count, the
// feature density kept, the same for any thread count, and incremental
// re-sampling with it keeps the outside of the changed region bit for bit.
// Small synthetic surfaces, so they are quick under ASan.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "facestream/resample/simplification_metrics.h"
#include "facestream/resample/spectral_sampler.h"
#include "synthetic_clouds.h"

namespace facestream {
namespace {

SpectralSamplerConfig with_selection(SpectralSelection selection, float sigma_n, float sigma_c) {
  SpectralSamplerConfig c;
  c.positions = SpectralPositions::kInput;  // the selection at the input points (positions: surface has its own tests)
  c.sigma_n = sigma_n;
  c.sigma_c_rgb = sigma_c;
  c.selection = selection;
  return c;
}

double evenness(const Surfels& cloud, const std::vector<std::uint32_t>& samples, double area_m2) {
  return measure_simplification(cloud, cloud.select(samples), {.surface_area_m2 = area_m2}).mean_spacing_rel;
}

TEST(SpectralElimination, SpreadsThePositionOnlySamplesMoreEvenlyThanThePass) {
  // i.i.d. input at 10x the sample density.
  const Surfels cloud = test::plane_patch(40000, 0.1f, 21);
  const SampleTarget target{.count = 4000};
  const SpectralSampling pass =
      SpectralSampler(with_selection(SpectralSelection::kThreshold, 0.0f, 0.0f))(cloud, target);
  const SpectralSampling eliminated =
      SpectralSampler(with_selection(SpectralSelection::kElimination, 0.0f, 0.0f))(cloud, target);
  ASSERT_EQ(eliminated.indices.size(), 4000u) << "elimination stops at the exact count";
  EXPECT_EQ(eliminated.topped_up + eliminated.trimmed, 0u);
  const double before = evenness(cloud, pass.indices, 0.01), after = evenness(cloud, eliminated.indices, 0.01);
  RecordProperty("evenness_single_pass", std::to_string(before));
  RecordProperty("evenness_elimination", std::to_string(after));
  EXPECT_GT(after, before + 0.04) << before << " -> " << after;
}

TEST(SpectralElimination, WeightLimitingMakesItMoreEven) {
  // Yuksel's weight limiting (pairs closer than d_min weigh alike) is what
  // lifts elimination above the plain weights.
  const Surfels cloud = test::plane_patch(30000, 0.1f, 27);
  SpectralSamplerConfig limited = with_selection(SpectralSelection::kElimination, 0.0f, 0.0f), plain = limited;
  plain.elimination_limit_rel = 0.0f;
  const double with = evenness(cloud, SpectralSampler(limited)(cloud, {.count = 3000}).indices, 0.01);
  const double without = evenness(cloud, SpectralSampler(plain)(cloud, {.count = 3000}).indices, 0.01);
  EXPECT_GT(with, without + 0.02) << without << " -> " << with;
}

TEST(SpectralElimination, SpreadsTheFullKernelSamplesMoreEvenlyOnASphere) {
  const float radius = 0.05f;
  const Surfels cloud = test::sphere(30000, radius, 22);
  const double area = 4.0 * M_PI * radius * radius;
  const SampleTarget target{.count = 3000};
  const SpectralSampling pass = SpectralSampler(with_selection(SpectralSelection::kThreshold, 0.5f, 0.15f))(cloud, target);
  const SpectralSampling eliminated =
      SpectralSampler(with_selection(SpectralSelection::kElimination, 0.5f, 0.15f))(cloud, target);
  ASSERT_EQ(eliminated.indices.size(), 3000u);
  const double before = evenness(cloud, pass.indices, area), after = evenness(cloud, eliminated.indices, area);
  RecordProperty("evenness_single_pass", std::to_string(before));
  RecordProperty("evenness_elimination", std::to_string(after));
  EXPECT_GT(after, before + 0.04) << before << " -> " << after;
}

TEST(SpectralElimination, SameSamplesForASeedWithOneOrTwoThreads) {
  const Surfels cloud = test::sphere(20000, 0.05f, 23);
  SpectralSamplerConfig config = with_selection(SpectralSelection::kElimination, 0.5f, 0.15f);
  config.relaxation = SpectralRelaxation::kDelta;
  config.relaxation_sweeps = 1;
  const SpectralSampler sampler(config);
  const SpectralSampling parallel = sampler(cloud, {.count = 2000});
  const std::vector<std::uint32_t> at_scale = sampler.at_scale(cloud, 1.0f).indices;
  for (const std::size_t threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    EXPECT_EQ(sampler(cloud, {.count = 2000}).indices, parallel.indices) << threads << " threads";
    EXPECT_EQ(sampler.at_scale(cloud, 1.0f).indices, at_scale) << threads << " threads";
  }
  SpectralSamplerConfig other = sampler.config();
  other.seed = 2;
  EXPECT_NE(SpectralSampler(other).at_scale(cloud, 1.0f).indices, at_scale) << "the seed settles ties";
}

TEST(SpectralElimination, AtAFixedScaleKeepsAboutTheCountTheSearchedScaleWasFoundFor) {
  // The streaming stage finds sigma_p with a target, then re-samples at that
  // fixed scale: the stop spacing must give about the same count.
  const Surfels cloud = test::plane_patch(40000, 0.1f, 28);
  const SpectralSampler sampler(with_selection(SpectralSelection::kElimination, 0.0f, 0.0f));
  const SpectralSampling targeted = sampler(cloud, {.count = 4000});
  const SpectralSampling fixed = sampler.at_scale(cloud, targeted.sigma_p_mm);
  RecordProperty("fixed_scale_count", std::to_string(fixed.indices.size()));
  EXPECT_NEAR(double(fixed.indices.size()), 4000.0, 0.1 * 4000.0);
}

TEST(SpectralElimination, APoolFractionKeepsOnlyPoolPointsAndTheCount) {
  const Surfels cloud = test::plane_patch(30000, 0.1f, 29);
  SpectralSamplerConfig config = with_selection(SpectralSelection::kElimination, 0.0f, 0.0f);
  config.elimination_pool_fraction = 0.5f;
  const SpectralSampling half = SpectralSampler(config)(cloud, {.count = 3000});
  ASSERT_EQ(half.indices.size(), 3000u);
  config.elimination_pool_fraction = 1.0f;
  const SpectralSampling full = SpectralSampler(config)(cloud, {.count = 3000});
  EXPECT_NE(half.indices, full.indices);
  // The pool must leave room: 20 % of the points cannot come from a pool of
  // a tenth; the rest is eliminated from the other points.
  config.elimination_pool_fraction = 0.1f;
  EXPECT_EQ(SpectralSampler(config)(cloud, {.count = 6000}).indices.size(), 6000u);
}

TEST(SpectralElimination, IncrementalKeepsTheOutsideBitForBit) {
  Surfels cloud = test::plane_patch(50000, 0.14f, 24);
  const SpectralSamplerConfig config = with_selection(SpectralSelection::kElimination, 0.0f, 0.0f);
  const float sigma_mm = 2.0f;
  IncrementalSpectralSampler inc(cloud, config, sigma_mm, 1);
  const std::vector<std::uint32_t> before = inc.samples();
  ASSERT_EQ(before, SpectralSampler(config).at_scale(cloud, sigma_mm).indices) << "same state as a full run";
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.05f, 0.08f)) < 0.018f) changed.push_back(i);
  const IncrementalUpdate stats = inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
  EXPECT_GT(stats.added, stats.removed);
  const std::vector<std::uint8_t> region = inc.last_region_mask();
  std::vector<std::uint8_t> was(cloud.size(), 0), is(cloud.size(), 0);
  for (const auto i : before) was[i] = 1;
  for (const auto i : inc.samples()) is[i] = 1;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (!region[i]) {
      ASSERT_EQ(was[i], is[i]) << "point " << i << " outside the region changed";
    }
  // Inside, about as many samples as a full run with the new weights.
  cloud.weights.assign(cloud.size(), 1.0f);
  for (const auto i : changed) cloud.weights[i] = 0.5f;
  const std::vector<std::uint32_t> full = SpectralSampler(config).at_scale(cloud, sigma_mm).indices;
  std::vector<std::uint8_t> in_full(cloud.size(), 0);
  for (const auto i : full) in_full[i] = 1;
  std::size_t full_in = 0, inc_in = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (region[i]) full_in += in_full[i], inc_in += is[i];
  RecordProperty("region_samples_incremental", std::to_string(inc_in));
  RecordProperty("region_samples_full", std::to_string(full_in));
  EXPECT_NEAR(double(inc_in), double(full_in), 0.05 * double(full_in));
}

TEST(SpectralElimination, ReSamplingEveryCellReproducesTheFullRun) {
  // With the whole cloud as the region nothing stays fixed, so the update is
  // the full run with the new weights, sample for sample.
  Surfels cloud = test::plane_patch(20000, 0.08f, 30);
  const SpectralSamplerConfig config = with_selection(SpectralSelection::kElimination, 0.0f, 0.0f);
  IncrementalSpectralSampler inc(cloud, config, 2.0f, 1);
  std::vector<std::uint32_t> changed;  // every 37th point: every cell is dirty
  for (std::uint32_t i = 0; i < cloud.size(); i += 37) changed.push_back(i);
  inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
  cloud.weights.assign(cloud.size(), 1.0f);
  for (const auto i : changed) cloud.weights[i] = 0.5f;
  EXPECT_EQ(inc.samples(), SpectralSampler(config).at_scale(cloud, 2.0f).indices);
}

TEST(SpectralElimination, IncrementalUpdateIsTheSameWithOneOrTwoThreads) {
  const Surfels cloud = test::plane_patch(30000, 0.1f, 25);
  const SpectralSamplerConfig config = with_selection(SpectralSelection::kElimination, 0.0f, 0.0f);
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.05f, 0.05f)) < 0.015f) changed.push_back(i);
  const auto run = [&](std::size_t threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    IncrementalSpectralSampler inc(cloud, config, 2.0f, 1);
    inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
    return inc.samples();
  };
  EXPECT_EQ(run(1), run(2));
}

// The feature region keeps more samples, but fewer than the 3.5-4.5x the
// other schemes keep (measured 3.33 here, 3.09 on the head against the single
// pass's 3.48): where w = 0.5 the input is only ~5x the samples, against ~19x
// on the skin, and samples snapped to a sparser pool pack less densely at the
// same crowding weight. One reason it is not the default (issue 26's report).
TEST(SpectralElimination, KeepsOverThreeTimesTheDensityWhereTheWeightIsAHalf) {
  Surfels cloud = test::plane_patch(120000, 0.2f, 4);
  test::set_disc_weight(cloud, {0.1f, 0.1f}, 0.04f, 0.5f);
  const SpectralSampling got =
      SpectralSampler(with_selection(SpectralSelection::kElimination, 0.0f, 0.0f)).at_scale(cloud, 2.0f);
  std::size_t in_disc = 0, in_ring = 0, pts_disc = 0, pts_ring = 0;
  auto zone = [&](std::size_t i) {
    const float r = glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.1f, 0.1f));
    return r < 0.035f ? 1 : (r > 0.05f && r < 0.09f ? 2 : 0);
  };
  for (std::size_t i = 0; i < cloud.size(); ++i) pts_disc += zone(i) == 1, pts_ring += zone(i) == 2;
  for (const std::uint32_t i : got.indices) in_disc += zone(i) == 1, in_ring += zone(i) == 2;
  const double ratio = (double(in_disc) / double(pts_disc)) / (double(in_ring) / double(pts_ring));
  RecordProperty("density_ratio", std::to_string(ratio));
  EXPECT_GE(ratio, 3.0);
  EXPECT_LE(ratio, 4.5);
}

}  // namespace
}  // namespace facestream
