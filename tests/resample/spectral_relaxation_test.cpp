// Tests of the relaxation sweeps after the spectral threshold pass (issue 26):
// evenness against the old single pass, the feature density, determinism
// across thread counts, and incremental re-sampling that keeps the outside of
// the changed region bit for bit. Small synthetic surfaces, so they are quick
// under ASan.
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

SpectralSamplerConfig with_relaxation(SpectralRelaxation relaxation, float sigma_n, float sigma_c) {
  SpectralSamplerConfig c;
  c.positions = SpectralPositions::kInput;  // the selection at the input points (positions: surface has its own tests)
  c.sigma_n = sigma_n;
  c.sigma_c_rgb = sigma_c;
  c.relaxation = relaxation;
  return c;
}

double evenness(const Surfels& cloud, const std::vector<std::uint32_t>& samples, double area_m2) {
  return measure_simplification(cloud, cloud.select(samples), {.surface_area_m2 = area_m2}).mean_spacing_rel;
}

TEST(SpectralRelaxation, SpreadsThePositionOnlySamplesMoreEvenlyThanThePass) {
  // i.i.d. input at 10x the sample density. Measured: 0.747 -> 0.838 (the
  // single pass is random sequential adsorption in effect; a hexagonal
  // packing would be 1, i.i.d. points 0.47).
  const Surfels cloud = test::plane_patch(40000, 0.1f, 21);
  const SampleTarget target{.count = 4000};
  const SpectralSampling old =
      SpectralSampler(with_relaxation(SpectralRelaxation::kNone, 0.0f, 0.0f))(cloud, target);
  const SpectralSampling relaxed =
      SpectralSampler(with_relaxation(SpectralRelaxation::kDelta, 0.0f, 0.0f))(cloud, target);
  ASSERT_EQ(relaxed.indices.size(), 4000u) << "the sweeps keep the count";
  const double before = evenness(cloud, old.indices, 0.01), after = evenness(cloud, relaxed.indices, 0.01);
  RecordProperty("evenness_single_pass", std::to_string(before));
  RecordProperty("evenness_relaxed", std::to_string(after));
  EXPECT_GT(before, 0.70);
  EXPECT_GT(after, before + 0.05) << before << " -> " << after;
  ASSERT_EQ(relaxed.phases.back().name, "output");
  EXPECT_EQ(relaxed.phases[relaxed.phases.size() - 2].name, "relax");
}

TEST(SpectralRelaxation, SpreadsTheFullKernelSamplesMoreEvenlyOnASphere) {
  // Normals vary over the sphere, so the normal term is live (uniformly).
  // Measured: 0.738 -> 0.829.
  const float radius = 0.05f;
  const Surfels cloud = test::sphere(30000, radius, 22);
  const double area = 4.0 * M_PI * radius * radius;
  const SampleTarget target{.count = 3000};
  const SpectralSampling old = SpectralSampler(with_relaxation(SpectralRelaxation::kNone, 0.5f, 0.15f))(cloud, target);
  const SpectralSampling relaxed =
      SpectralSampler(with_relaxation(SpectralRelaxation::kDelta, 0.5f, 0.15f))(cloud, target);
  const double before = evenness(cloud, old.indices, area), after = evenness(cloud, relaxed.indices, area);
  RecordProperty("evenness_single_pass", std::to_string(before));
  RecordProperty("evenness_relaxed", std::to_string(after));
  EXPECT_GT(after, before + 0.04) << before << " -> " << after;
}

TEST(SpectralRelaxation, SameSamplesWithAnyThreadCount) {
  const Surfels cloud = test::sphere(20000, 0.05f, 23);
  const SpectralSampler sampler(with_relaxation(SpectralRelaxation::kDelta, 0.5f, 0.15f));
  const SpectralSampling parallel = sampler(cloud, {.count = 2000});
  for (const std::size_t threads : {1, 3}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    EXPECT_EQ(sampler(cloud, {.count = 2000}).indices, parallel.indices) << threads << " threads";
    EXPECT_EQ(sampler.at_scale(cloud, 1.0f).indices, sampler.at_scale(cloud, 1.0f).indices);
  }
}

TEST(SpectralRelaxation, IncrementalKeepsTheOutsideBitForBitAndAgreesWithAFullRun) {
  Surfels cloud = test::plane_patch(50000, 0.14f, 24);
  const SpectralSamplerConfig config = with_relaxation(SpectralRelaxation::kDelta, 0.0f, 0.0f);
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
  // Inside, the same scheme as a full run with the new weights: the counts
  // agree and the region is as even (the positions differ, as they would
  // with another seed: the relaxation's local optimum depends on its start).
  cloud.weights.assign(cloud.size(), 1.0f);
  for (const auto i : changed) cloud.weights[i] = 0.5f;
  const std::vector<std::uint32_t> full = SpectralSampler(config).at_scale(cloud, sigma_mm).indices;
  std::vector<std::uint8_t> in_full(cloud.size(), 0);
  for (const auto i : full) in_full[i] = 1;
  std::size_t full_in = 0, inc_in = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (region[i]) full_in += in_full[i], inc_in += is[i];
  EXPECT_NEAR(double(inc_in), double(full_in), 0.03 * double(full_in));
  // Restoring the weights gives back the old density: the count within 1 %,
  // and still nothing outside the region moves.
  inc.update_weights(changed, std::vector<float>(changed.size(), 1.0f));
  EXPECT_NEAR(double(inc.samples().size()), double(before.size()), 0.01 * double(before.size()));
  std::vector<std::uint8_t> back(cloud.size(), 0);
  for (const auto i : inc.samples()) back[i] = 1;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (!region[i]) {
      ASSERT_EQ(was[i], back[i]) << "point " << i << " outside the region changed";
    }
}

TEST(SpectralRelaxation, IncrementalUpdateIsTheSameWithAnyThreadCount) {
  const Surfels cloud = test::plane_patch(30000, 0.1f, 25);
  const SpectralSamplerConfig config = with_relaxation(SpectralRelaxation::kDelta, 0.0f, 0.0f);
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.05f, 0.05f)) < 0.015f) changed.push_back(i);
  const auto run = [&] {
    IncrementalSpectralSampler inc(cloud, config, 2.0f, 1);
    inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
    return inc.samples();
  };
  const std::vector<std::uint32_t> parallel = run();
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  EXPECT_EQ(run(), parallel);
}

TEST(SpectralRelaxation, KeepsFourTimesTheDensityWhereTheWeightIsAHalf) {
  Surfels cloud = test::plane_patch(120000, 0.2f, 4);
  test::set_disc_weight(cloud, {0.1f, 0.1f}, 0.04f, 0.5f);
  const SpectralSampling got =
      SpectralSampler(with_relaxation(SpectralRelaxation::kDelta, 0.0f, 0.0f)).at_scale(cloud, 2.0f);
  // Per input point in the disc interior and in a ring well outside it.
  std::size_t in_disc = 0, in_ring = 0, pts_disc = 0, pts_ring = 0;
  auto zone = [&](std::size_t i) {
    const float r = glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.1f, 0.1f));
    return r < 0.035f ? 1 : (r > 0.05f && r < 0.09f ? 2 : 0);
  };
  for (std::size_t i = 0; i < cloud.size(); ++i) pts_disc += zone(i) == 1, pts_ring += zone(i) == 2;
  for (const std::uint32_t i : got.indices) in_disc += zone(i) == 1, in_ring += zone(i) == 2;
  const double ratio = (double(in_disc) / double(pts_disc)) / (double(in_ring) / double(pts_ring));
  EXPECT_GE(ratio, 3.5);
  EXPECT_LE(ratio, 4.5);
}

TEST(SpectralRelaxation, RejectsAStepThatReachesPastTheNeighbourhood) {
  SpectralSamplerConfig c;
  c.positions = SpectralPositions::kInput;  // the selection at the input points (positions: surface has its own tests)
  c.relaxation_step_radius = 2.0f;  // + the repulsion's reach 1.36 > neighbourhood_radius 2.5
  EXPECT_THROW(SpectralSampler{c}, std::invalid_argument);
  c.relaxation_step_radius = 0.8f;
  c.relaxation_sharpness = 0.0f;
  EXPECT_THROW(SpectralSampler{c}, std::invalid_argument);
}

}  // namespace
}  // namespace facestream
