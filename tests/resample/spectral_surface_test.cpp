// Tests of `positions: surface` (issue 26): the spectral samples moved off the
// input points, over the surface, to spread evenly. They lie on the surface,
// are more even than the input-point samples, keep the feature density, are
// the same for any thread count, and incremental re-sampling keeps the
// samples outside the changed region bit for bit. Small synthetic surfaces,
// so they are quick under ASan.
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "facestream/geometry/knn.h"
#include "facestream/resample/color_regression.h"
#include "facestream/resample/simplification_metrics.h"
#include "facestream/resample/spectral_sampler.h"
#include "synthetic_clouds.h"

namespace facestream {
namespace {

SpectralSamplerConfig with_positions(SpectralPositions positions, float sigma_n, float sigma_c) {
  SpectralSamplerConfig c;
  c.sigma_n = sigma_n;
  c.sigma_c_rgb = sigma_c;
  c.positions = positions;
  // A quarter of the shipped full-run steps: what the tests assert held at
  // 16 as at 32, in a fraction of the time under the sanitizers.
  c.surface_iterations = 16;
  return c;
}

double evenness(const Surfels& samples, const Surfels& cloud, double area_m2) {
  return measure_simplification(cloud, samples, {.surface_area_m2 = area_m2}).mean_spacing_rel;
}

TEST(SpectralSurface, SpreadsTheSamplesOfAFlatPatchMoreEvenlyThanTheInputPoints) {
  // i.i.d. input at 10x the sample density, position only. Measured: 0.747
  // at the input points, 0.90 on the surface (a hexagonal packing is 1).
  const Surfels cloud = test::plane_patch(40000, 0.1f, 21);
  const SampleTarget target{.count = 4000};
  const SpectralSampling input = SpectralSampler(with_positions(SpectralPositions::kInput, 0.0f, 0.0f))(cloud, target);
  const SpectralSampling surface =
      SpectralSampler(with_positions(SpectralPositions::kSurface, 0.0f, 0.0f))(cloud, target);
  EXPECT_TRUE(input.positions.empty()) << "input points need no positions of their own";
  ASSERT_EQ(surface.indices, input.indices) << "the same selection, then moved";
  ASSERT_EQ(surface.positions.size(), 4000u);
  ASSERT_EQ(surface.normals.size(), 4000u);
  const double before = evenness(sampled_points(cloud, input), cloud, 0.01);
  const double after = evenness(sampled_points(cloud, surface), cloud, 0.01);
  RecordProperty("evenness_input_points", std::to_string(before));
  RecordProperty("evenness_surface", std::to_string(after));
  EXPECT_GT(after, before + 0.1) << before << " -> " << after;
  EXPECT_GT(after, 0.87);
  for (std::size_t k = 0; k < surface.positions.size(); ++k) {
    ASSERT_NEAR(surface.positions[k].z, 0.0f, 1e-9f) << "sample " << k << " left the plane";
    ASSERT_NEAR(surface.normals[k].z, 1.0f, 1e-6f);
  }
  // No sample leaves the scan: each has an input point within 0.5 sigma_p
  // (past the patch's edges a move that would leave it is not taken).
  const KnnIndex index(cloud.positions);
  float farthest_m = 0.0f;
  for (const glm::vec3& p : surface.positions) {
    std::uint32_t i = 0;
    float d2 = 0.0f;
    index.nearest(p, 1, &i, &d2);
    farthest_m = std::max(farthest_m, std::sqrt(d2));
  }
  EXPECT_LE(farthest_m, 0.5f * surface.sigma_p_mm * 1e-3f);
  ASSERT_EQ(surface.phases.back().name, "surface");
}

TEST(SpectralSurface, SamplesLieOnTheSphereWithItsNormals) {
  // The full kernel (normal term live). The plane fit of a sphere of 50 mm
  // over a radius of ~2 mm is off by ~r^2 / 2R = 0.04 mm at most.
  const float radius = 0.05f;
  const Surfels cloud = test::sphere(30000, radius, 22);
  const double area = 4.0 * M_PI * radius * radius;
  const SampleTarget target{.count = 3000};
  const SpectralSampling input = SpectralSampler(with_positions(SpectralPositions::kInput, 0.5f, 0.15f))(cloud, target);
  const SpectralSampling surface = SpectralSampler(with_positions(SpectralPositions::kSurface, 0.5f, 0.15f))(cloud, target);
  double worst = 0.0;
  for (std::size_t k = 0; k < surface.positions.size(); ++k) {
    const glm::vec3 p = surface.positions[k];
    worst = std::max(worst, double(std::abs(glm::length(p) - radius)));
    ASSERT_NEAR(glm::length(surface.normals[k]), 1.0f, 1e-5f);
    ASSERT_GT(glm::dot(surface.normals[k], glm::normalize(p)), 0.999f) << "sample " << k;
  }
  RecordProperty("worst_distance_to_sphere_mm", std::to_string(worst * 1e3));
  EXPECT_LT(worst, 5e-5) << "metres";
  const double before = evenness(sampled_points(cloud, input), cloud, area);
  const double after = evenness(sampled_points(cloud, surface), cloud, area);
  EXPECT_GT(after, before + 0.05) << before << " -> " << after;
}

TEST(SpectralSurface, SameSamplesWithAnyThreadCount) {
  const Surfels cloud = test::sphere(8000, 0.05f, 23);
  const SpectralSampler sampler(with_positions(SpectralPositions::kSurface, 0.5f, 0.15f));
  const SpectralSampling parallel = sampler(cloud, {.count = 800});
  const SpectralSampling at_scale = sampler.at_scale(cloud, 3.0f);
  ASSERT_FALSE(at_scale.positions.empty());
  for (const std::size_t threads : {1, 3}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    const SpectralSampling again = sampler(cloud, {.count = 800});
    EXPECT_EQ(again.positions, parallel.positions) << threads << " threads";
    EXPECT_EQ(again.normals, parallel.normals) << threads << " threads";
    EXPECT_EQ(sampler.at_scale(cloud, 3.0f).positions, at_scale.positions) << threads << " threads";
  }
}

TEST(SpectralSurface, KeepsFourTimesTheDensityWhereTheWeightIsAHalf) {
  Surfels cloud = test::plane_patch(120000, 0.2f, 4);
  test::set_disc_weight(cloud, {0.1f, 0.1f}, 0.04f, 0.5f);
  const SpectralSampling got =
      SpectralSampler(with_positions(SpectralPositions::kSurface, 0.0f, 0.0f)).at_scale(cloud, 2.0f);
  // Samples per area in the disc interior and in a ring well outside it.
  std::size_t in_disc = 0, in_ring = 0;
  for (const glm::vec3& p : got.positions) {
    const float r = glm::length(glm::vec2(p) - glm::vec2(0.1f, 0.1f));
    in_disc += r < 0.035f;
    in_ring += r > 0.05f && r < 0.09f;
  }
  const double ratio = (double(in_disc) / (0.035 * 0.035)) / (double(in_ring) / (0.09 * 0.09 - 0.05 * 0.05));
  RecordProperty("density_ratio", std::to_string(ratio));
  EXPECT_GE(ratio, 3.5);
  EXPECT_LE(ratio, 4.5);
}

TEST(SpectralSurface, FeatureSamplesStayAtTheirInputPoints) {
  // surface_still_below_weight 1 (the default): the w = 0.5 disc's samples
  // keep the input points the selection chose (on a plane the plane fit is
  // the point itself) while the skin around them spreads; at 0 they move
  // too, and so they do with a position-only kernel (no normal or colour
  // term placed them). The plane's normals are all the same, so its normal
  // term changes no kernel value, only that rule.
  Surfels cloud = test::plane_patch(20000, 0.1f, 6);
  test::set_disc_weight(cloud, {0.05f, 0.05f}, 0.02f, 0.5f);
  SpectralSamplerConfig config = with_positions(SpectralPositions::kSurface, 0.5f, 0.0f);
  ASSERT_EQ(config.surface_still_below_weight, 1.0f);
  const auto count_moved = [&cloud](const SpectralSampling& s, float weight) {
    std::size_t moved = 0, of = 0;
    for (std::size_t k = 0; k < s.indices.size(); ++k) {
      if (cloud.weights[s.indices[k]] != weight) continue;
      ++of;
      moved += glm::length(s.positions[k] - cloud.positions[s.indices[k]]) > 1e-7f;
    }
    return std::pair{moved, of};
  };
  const SpectralSampling still = SpectralSampler(config).at_scale(cloud, 3.0f);
  const auto [features_moved, features] = count_moved(still, 0.5f);
  const auto [skin_moved, skin] = count_moved(still, 1.0f);
  ASSERT_GT(features, 100u);
  EXPECT_EQ(features_moved, 0u) << "of " << features << " feature samples";
  EXPECT_GT(skin_moved, skin * 9 / 10) << "of " << skin << " skin samples";
  config.surface_still_below_weight = 0.0f;
  const SpectralSampling all = SpectralSampler(config).at_scale(cloud, 3.0f);
  EXPECT_EQ(all.indices, still.indices) << "the same selection";
  EXPECT_GT(count_moved(all, 0.5f).first, features * 9 / 10);
  const SpectralSampling position_only =
      SpectralSampler(with_positions(SpectralPositions::kSurface, 0.0f, 0.0f)).at_scale(cloud, 3.0f);
  EXPECT_EQ(position_only.indices, still.indices) << "the same selection";
  EXPECT_GT(count_moved(position_only, 0.5f).first, features * 9 / 10) << "position only: every sample spreads";
}

TEST(SpectralSurface, StillSweepsSpreadTheFeatureSamplesAmongTheirInputPoints) {
  // surface_still_sweeps: the w = 0.5 disc's samples move, but only to other
  // input points of the disc, and end up farther apart; the count and the
  // skin's share stay; the same for any thread count.
  Surfels cloud = test::plane_patch(20000, 0.1f, 6);
  test::set_disc_weight(cloud, {0.05f, 0.05f}, 0.02f, 0.5f);
  // A normal term (a no-op on the plane) keeps the features still.
  SpectralSamplerConfig config = with_positions(SpectralPositions::kSurface, 0.5f, 0.0f);
  const SpectralSampling before = SpectralSampler(config).at_scale(cloud, 3.0f);
  config.surface_still_sweeps = 2;
  const SpectralSampling after = SpectralSampler(config).at_scale(cloud, 3.0f);
  ASSERT_EQ(after.indices.size(), before.indices.size());
  const auto disc = [&cloud](const SpectralSampling& s) {
    Surfels out;
    for (std::size_t k = 0; k < s.indices.size(); ++k)
      if (cloud.weights[s.indices[k]] == 0.5f) {
        EXPECT_EQ(s.positions[k], cloud.positions[s.indices[k]]) << "feature sample " << k << " left its input point";
        EXPECT_EQ(s.normals[k], cloud.normals[s.indices[k]]);
        out.positions.push_back(s.positions[k]);
      }
    return out;
  };
  const Surfels disc_before = disc(before), disc_after = disc(after);
  ASSERT_GT(disc_before.size(), 100u);
  EXPECT_EQ(disc_after.size(), disc_before.size()) << "moves stay inside the disc";
  EXPECT_NE(after.indices, before.indices) << "some feature samples moved";
  const auto mean_nn = [](const Surfels& s) {
    const KnnIndex index(s.positions);
    double sum = 0.0;
    std::uint32_t nn[2];
    float d2[2];
    for (const glm::vec3& p : s.positions) index.nearest(p, 2, nn, d2), sum += std::sqrt(static_cast<double>(d2[1]));
    return sum / static_cast<double>(s.size());
  };
  EXPECT_GT(mean_nn(disc_after), 1.03 * mean_nn(disc_before));
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  const SpectralSampling serial = SpectralSampler(config).at_scale(cloud, 3.0f);
  EXPECT_EQ(serial.indices, after.indices);
  EXPECT_EQ(serial.positions, after.positions);
}

TEST(SpectralSurface, IncrementalUpdateTakesItsOwnStepCount) {
  // surface_incremental_iterations 0: an update's new samples keep their
  // start points (the plane fit at their input points); the initial state is
  // still the full run's (surface_iterations).
  Surfels cloud = test::plane_patch(20000, 0.1f, 7);
  SpectralSamplerConfig config = with_positions(SpectralPositions::kSurface, 0.0f, 0.0f);
  config.surface_incremental_iterations = 0;
  IncrementalSpectralSampler inc(cloud, config, 3.0f, 1);
  EXPECT_EQ(inc.sample_positions(), SpectralSampler(config).at_scale(cloud, 3.0f).positions);
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.05f, 0.05f)) < 0.01f) changed.push_back(i);
  // 0.9: the changed samples still move (not below surface_still_below_weight).
  inc.update_weights(changed, std::vector<float>(changed.size(), 0.9f));
  const std::vector<std::uint8_t> region = inc.last_region_mask();
  const std::vector<std::uint32_t> samples = inc.samples();
  const std::vector<glm::vec3> at = inc.sample_positions();
  std::size_t in_region = 0;
  for (std::size_t k = 0; k < samples.size(); ++k)
    if (region[samples[k]]) {
      ++in_region;
      EXPECT_EQ(at[k], cloud.positions[samples[k]]) << "a new sample of the region moved";
    }
  EXPECT_GT(in_region, 20u);
}

TEST(SpectralSurface, WithoutNormalsTheSamplesStayInputPoints) {
  Surfels cloud = test::plane_patch(10000, 0.1f, 5);
  cloud.normals.clear();
  const SpectralSampling got = SpectralSampler(with_positions(SpectralPositions::kSurface, 0.0f, 0.0f))(cloud, {.count = 1000});
  EXPECT_TRUE(got.positions.empty());
  EXPECT_EQ(sampled_points(cloud, got).positions, cloud.select(got.indices).positions);
}

TEST(SpectralSurface, IncrementalKeepsTheOutsideBitForBit) {
  Surfels cloud = test::plane_patch(30000, 0.1f, 24);
  const SpectralSamplerConfig config = with_positions(SpectralPositions::kSurface, 0.0f, 0.0f);
  const float sigma_mm = 2.0f;
  IncrementalSpectralSampler inc(cloud, config, sigma_mm, 1);
  const std::vector<std::uint32_t> before = inc.samples();
  const std::vector<glm::vec3> before_at = inc.sample_positions();
  const SpectralSampling full = SpectralSampler(config).at_scale(cloud, sigma_mm);
  ASSERT_EQ(before, full.indices) << "same state as a full run";
  ASSERT_EQ(before_at, full.positions) << "same state as a full run";
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.05f, 0.05f)) < 0.015f) changed.push_back(i);
  const IncrementalUpdate stats = inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
  EXPECT_GT(stats.added, stats.removed);
  const std::vector<std::uint8_t> region = inc.last_region_mask();
  std::map<std::uint32_t, glm::vec3> was, is;
  for (std::size_t k = 0; k < before.size(); ++k) was[before[k]] = before_at[k];
  const std::vector<std::uint32_t> after = inc.samples();
  const std::vector<glm::vec3> after_at = inc.sample_positions();
  ASSERT_EQ(after_at.size(), after.size());
  for (std::size_t k = 0; k < after.size(); ++k) is[after[k]] = after_at[k];
  std::size_t outside = 0;
  for (const auto& [i, p] : was)
    if (!region[i]) {
      ++outside;
      ASSERT_TRUE(is.contains(i)) << "sample of point " << i << " outside the region went";
      ASSERT_EQ(is[i], p) << "sample of point " << i << " outside the region moved";
    }
  for (const auto& [i, p] : is) {
    ASSERT_TRUE(region[i] || was.contains(i)) << "sample of point " << i << " outside the region came";
    ASSERT_NEAR(p.z, 0.0f, 1e-9f) << "sample of point " << i << " left the plane";
  }
  EXPECT_GT(outside, before.size() / 2);
  // The same update with one thread: the same positions.
  tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  IncrementalSpectralSampler serial(cloud, config, sigma_mm, 1);
  serial.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
  EXPECT_EQ(serial.samples(), after);
  EXPECT_EQ(serial.sample_positions(), after_at);
}

TEST(SpectralSurface, IncrementalColoursAreTheSurfacesWhereTheSamplesNowLie) {
  // A colour ramp across x, steep enough that the half-spacing a sample
  // moves changes its colour: the colours the incremental sampler reports
  // (what the live stream draws) are the ramp's at the sample's new surface
  // point, not its start point's, before and after an update.
  Surfels cloud = test::plane_patch(20000, 0.1f, 9);
  auto ramp = [](const glm::vec3& p) { return 20.0f + 2000.0f * p.x; };  // 8-bit levels, 2 per mm
  for (std::size_t i = 0; i < cloud.size(); ++i)
    cloud.colors[i] = glm::u8vec3(static_cast<std::uint8_t>(std::lround(ramp(cloud.positions[i]))), 128, 128);
  const SpectralSamplerConfig config = with_positions(SpectralPositions::kSurface, 0.0f, 0.0f);
  IncrementalSpectralSampler inc(cloud, config, 3.0f, 1);
  auto errors = [&](double& start_error, double& reported_error, std::size_t& moved) {
    const std::vector<std::uint32_t> samples = inc.samples();
    const std::vector<glm::vec3> at = inc.sample_positions();
    const std::vector<glm::u8vec3> colours = inc.sample_colors();
    ASSERT_EQ(colours.size(), samples.size());
    start_error = reported_error = 0.0;
    moved = 0;
    for (std::size_t k = 0; k < samples.size(); ++k) {
      const glm::vec3& p = at[k];
      // Away from the patch's edges, where the neighbourhood is one-sided.
      if (p.x < 0.01f || p.x > 0.09f || p.y < 0.01f || p.y > 0.09f) continue;
      if (glm::length(p - cloud.positions[samples[k]]) < 2e-4f) continue;  // moved at least 0.2 mm
      ++moved;
      start_error += std::abs(static_cast<double>(cloud.colors[samples[k]].r) - ramp(p));
      reported_error += std::abs(static_cast<double>(colours[k].r) - ramp(p));
      ASSERT_EQ(colours[k].g, 128);
    }
    start_error /= static_cast<double>(moved);
    reported_error /= static_cast<double>(moved);
  };
  double start = 0.0, reported = 0.0;
  std::size_t moved = 0;
  errors(start, reported, moved);
  EXPECT_GT(moved, 100u);
  EXPECT_GT(start, 0.8) << "the samples moved far enough for their start colour to be off";
  EXPECT_LT(reported, 0.5 * start);
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.05f, 0.05f)) < 0.015f) changed.push_back(i);
  inc.update_weights(changed, std::vector<float>(changed.size(), 0.9f));
  errors(start, reported, moved);
  EXPECT_LT(reported, 0.5 * start) << "after an update";
  // Without colours there are none to report.
  cloud.colors.clear();
  EXPECT_TRUE(IncrementalSpectralSampler(cloud, config, 3.0f, 1).sample_colors().empty());
}

TEST(ColorRegressionAtPoints, AtTheInputPointsEqualsTheSubsetForm) {
  Surfels cloud = test::plane_patch(5000, 0.05f, 6);
  for (std::size_t i = 0; i < cloud.size(); ++i)
    cloud.colors[i] = cloud.positions[i].x < 0.025f ? glm::u8vec3(200, 40, 40) : glm::u8vec3(30, 30, 220);
  std::vector<std::uint32_t> samples;
  for (std::uint32_t i = 0; i < cloud.size(); i += 10) samples.push_back(i);
  const KernelBandwidths kernel{1.0f, 0.5f, 0.15f};
  const ColorRegression subset = regress_colors(cloud, samples, kernel, ColorRegressionConfig{});
  const ColorRegression points = regress_colors(cloud, cloud.select(samples), kernel, ColorRegressionConfig{});
  EXPECT_EQ(points.colors, subset.colors);
  // A point off every input point's kernel takes its nearest input point's colour.
  Surfels far;
  far.positions = {glm::vec3(-0.2f, 0.01f, 0.0f)};
  EXPECT_NEAR(regress_colors(cloud, far, kernel, ColorRegressionConfig{}).colors[0].r, 200.0f / 255.0f, 1e-6f);
}

}  // namespace
}  // namespace facestream
