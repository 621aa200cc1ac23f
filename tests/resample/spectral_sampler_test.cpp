// Tests of SpectralSampler and IncrementalSpectralSampler against a
// brute-force global reference (design note section 8) and the behaviour
// issue 4 asks for.
#include "facestream/resample/spectral_sampler.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

#include <glm/gtc/matrix_transform.hpp>
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "facestream/resample/simplification_metrics.h"
#include "synthetic_clouds.h"
#include "test_support.h"

namespace facestream {
namespace {

// ---------------------------------------------------------------------------
// Brute-force reference: the threshold pass over the full (global) kernel
// matrix in float64. For every distinct weight class it keeps the Cholesky
// factor of K_S at that class's scale (per-query scale, design note 2.4), so
// Delta_S(x) = 1 - |L^-1 k|^2 is exact against *all* samples, not just near ones.
struct Reference {
  std::vector<std::uint8_t> accepted;  ///< by input index
  std::vector<double> delta;           ///< Delta at the candidate's turn
  std::vector<std::uint32_t> samples;  ///< in acceptance order
  std::vector<double> final_delta;     ///< every point against the final sample set
};

Reference brute_force_threshold(const Surfels& cloud, const SpectralSamplerConfig& config, double sigma_p_m,
                                const std::vector<std::uint32_t>& order) {
  const std::size_t n = cloud.size();
  std::vector<double> classes;
  for (std::size_t i = 0; i < n; ++i) classes.push_back(weight_at(cloud, i));
  std::sort(classes.begin(), classes.end());
  classes.erase(std::unique(classes.begin(), classes.end()), classes.end());
  const double inv_n = config.sigma_n > 0 ? 1.0 / config.sigma_n : 0.0;
  const double inv_c = config.sigma_c_rgb > 0 ? 1.0 / (255.0 * config.sigma_c_rgb) : 0.0;
  auto kernel = [&](std::size_t a, std::size_t b, double w) {
    const glm::dvec3 dp = glm::dvec3(cloud.positions[a]) - glm::dvec3(cloud.positions[b]);
    const glm::dvec3 dn = (glm::dvec3(cloud.normals[a]) - glm::dvec3(cloud.normals[b])) * inv_n;
    const glm::dvec3 dc = (glm::dvec3(cloud.colors[a]) - glm::dvec3(cloud.colors[b])) * inv_c;
    const double s = sigma_p_m * w;
    return std::exp(-(glm::dot(dp, dp) / (s * s) + glm::dot(dn, dn) + glm::dot(dc, dc)));
  };
  constexpr double kJitter = 1e-12;
  struct Factor {
    std::vector<std::vector<double>> rows;  // L, row i has i+1 entries
  };
  std::vector<Factor> factors(classes.size());
  auto class_of = [&](double w) {
    return static_cast<std::size_t>(std::lower_bound(classes.begin(), classes.end(), w) - classes.begin());
  };
  Reference ref;
  ref.accepted.assign(n, 0);
  ref.delta.assign(n, 0.0);
  auto solve = [&](const Factor& f, std::size_t q, double w, std::vector<double>& y) {
    const std::size_t m = ref.samples.size();
    y.assign(m, 0.0);
    for (std::size_t i = 0; i < m; ++i) {
      double v = kernel(q, ref.samples[i], w);
      for (std::size_t t = 0; t < i; ++t) v -= f.rows[i][t] * y[t];
      y[i] = v / f.rows[i][i];
    }
    double s = 0;
    for (const double v : y) s += v * v;
    return 1.0 - s;
  };
  std::vector<double> y;
  for (const std::uint32_t q : order) {
    const double w = weight_at(cloud, q);
    const double d = solve(factors[class_of(w)], q, w, y);
    ref.delta[q] = d;
    if (d <= config.tau) continue;
    for (std::size_t c = 0; c < classes.size(); ++c) {
      const double dc = solve(factors[c], q, classes[c], y);
      y.push_back(std::sqrt(std::max(dc + kJitter, 1e-300)));
      factors[c].rows.push_back(y);
    }
    ref.accepted[q] = 1;
    ref.samples.push_back(q);
  }
  ref.final_delta.resize(n);
  for (std::size_t q = 0; q < n; ++q) {
    const double w = weight_at(cloud, q);
    ref.final_delta[q] = ref.accepted[q] ? 0.0 : solve(factors[class_of(w)], q, w, y);
  }
  return ref;
}

/// A 2,000-point test surface with everything the kernel reacts to: a curved
/// cap (normals turn), two colours (a step along x) and a w = 0.5 disc.
Surfels rich_surface(std::size_t n, std::uint64_t seed) {
  Surfels s = test::sphere(n, 0.05f, seed);
  for (std::size_t i = 0; i < n; ++i)
    s.colors[i] = s.positions[i].x < 0.0f ? glm::u8vec3(200, 60, 60) : glm::u8vec3(60, 60, 200);
  s.weights.assign(n, 1.0f);
  for (std::size_t i = 0; i < n; ++i)
    if (glm::length(s.positions[i] - glm::vec3(0, 0, 0.05f)) < 0.02f) s.weights[i] = 0.5f;
  return s;
}

SpectralSamplerConfig exact_config() {
  SpectralSamplerConfig c;
  c.positions = SpectralPositions::kInput;  // the selection at the input points (positions: surface has its own tests)
  c.sigma_n = 0.8f;
  c.sigma_c_rgb = 0.3f;
  c.tau = 0.5f;
  c.neighbourhood_radius = 5.0f;  // local == global to 1e-11 (design note 8.3)
  c.max_neighbours = 0;
  c.arithmetic = SpectralArithmetic::kDouble;
  c.seed = 7;
  // These tests check the threshold pass itself (against the brute-force
  // reference, its invariants); the relaxation after it has its own tests
  // in spectral_relaxation_test.cpp.
  c.relaxation = SpectralRelaxation::kNone;
  return c;
}

constexpr float kRichSigmaMm = 9.0f;

/// Index of the first candidate (in processing order) whose reference Delta is
/// within `tie` of tau: decisions after it may legitimately diverge.
std::size_t first_tie(const Reference& ref, const std::vector<std::uint32_t>& order, double tau, double tie) {
  for (std::size_t k = 0; k < order.size(); ++k)
    if (std::abs(ref.delta[order[k]] - tau) < tie) return k;
  return order.size();
}

/// The exact-config selection at `sigma_mm` against the brute-force global
/// greedy: identical except ties (design note 8.3), and the reference's
/// invariant that every rejected point ends with Delta <= tau.
void expect_matches_brute_force(const Surfels& cloud, float sigma_mm, std::size_t min_samples) {
  const SpectralSamplerConfig config = exact_config();
  const SpectralSampler sampler(config);
  const auto order = sampler.processing_order(cloud.size());
  const Reference ref = brute_force_threshold(cloud, config, sigma_mm * 1e-3, order);
  const SpectralSampling got = sampler.at_scale(cloud, sigma_mm);
  EXPECT_EQ(got.threshold_count, got.indices.size()) << "the engine counted samples it does not hold";
  ASSERT_GT(ref.samples.size(), min_samples);
  ASSERT_LT(ref.samples.size(), cloud.size() * 3 / 4);
  // Design note 8.3: identical except ties |Delta - tau| < 1e-9.
  const std::size_t tie = first_tie(ref, order, config.tau, 1e-9);
  std::vector<std::uint8_t> mine(cloud.size(), 0);
  for (const std::uint32_t i : got.indices) mine[i] = 1;
  std::size_t mismatches = 0;
  for (std::size_t k = 0; k < tie; ++k) mismatches += mine[order[k]] != ref.accepted[order[k]];
  EXPECT_EQ(mismatches, 0u) << "first tie at " << tie << " of " << order.size();
  if (tie == order.size()) {
    std::vector<std::uint32_t> expected = ref.samples;
    std::sort(expected.begin(), expected.end());
    EXPECT_EQ(got.indices, expected);
  }
  // Invariant (ii): after the pass every rejected point has Delta <= tau.
  for (std::size_t q = 0; q < cloud.size(); ++q)
    if (!ref.accepted[q]) {
      EXPECT_LE(ref.final_delta[q], config.tau + 1e-9) << q;
    }
}

TEST(SpectralSampler, LocalSelectionEqualsBruteForceGlobalGreedy) {
  expect_matches_brute_force(rich_surface(2000, 3), kRichSigmaMm, 100);
}

TEST(SpectralSampler, DenseGridCellsStillMatchBruteForce) {
  // A 3 cm square at sigma_p 2 mm: the grid's cells (5 sigma_p wide in the
  // exact config) hold ~200 points each, so late batches put tens of
  // candidates into one cell, and the parallel insertion of a batch's
  // survivors (one thread per cell) gets chunks that begin and end inside a
  // cell. No sample may be inserted twice or missed.
  expect_matches_brute_force(test::plane_patch(2000, 0.03f, 9), 2.0f, 100);
}

TEST(SpectralSampler, FloatArithmeticMatchesReferenceUpToItsTieTolerance) {
  const Surfels cloud = rich_surface(2000, 4);
  SpectralSamplerConfig config = exact_config();
  config.arithmetic = SpectralArithmetic::kFloat;
  const SpectralSampler sampler(config);
  const auto order = sampler.processing_order(cloud.size());
  const Reference ref = brute_force_threshold(cloud, config, kRichSigmaMm * 1e-3, order);
  const SpectralSampling got = sampler.at_scale(cloud, kRichSigmaMm);
  // Float solves are good to ~1e-5 in Delta (A4 in spectral_sampler.cpp):
  // every decision before the first reference Delta that close to tau agrees.
  const std::size_t tie = first_tie(ref, order, config.tau, 1e-4);
  std::vector<std::uint8_t> mine(cloud.size(), 0);
  for (const std::uint32_t i : got.indices) mine[i] = 1;
  for (std::size_t k = 0; k < tie; ++k) ASSERT_EQ(mine[order[k]], ref.accepted[order[k]]) << "candidate " << k;
  EXPECT_GT(tie, order.size() / 4) << "a near-tie this early makes the check weak";
}

TEST(SpectralSampler, AcceptedPointsRespectTheHardDiskRadius) {
  // Invariant (i): Delta_S(x) <= 1 - k(x, s)^2, so two samples are at least
  // sqrt(-ln(1 - tau) / 2) apart at the later one's scale.
  const Surfels cloud = rich_surface(2000, 5);
  const SpectralSamplerConfig config = exact_config();
  const SpectralSampler sampler(config);
  const auto order = sampler.processing_order(cloud.size());
  std::vector<std::uint32_t> rank(cloud.size());
  for (std::size_t k = 0; k < order.size(); ++k) rank[order[k]] = static_cast<std::uint32_t>(k);
  const SpectralSampling got = sampler.at_scale(cloud, kRichSigmaMm);
  const double bound = std::sqrt(-std::log(1.0 - config.tau) / 2.0);
  double min_d = 1e9;
  for (const std::uint32_t a : got.indices)
    for (const std::uint32_t b : got.indices) {
      if (rank[a] <= rank[b]) continue;  // a is the later one
      const double s = kRichSigmaMm * 1e-3 * weight_at(cloud, a);
      const glm::dvec3 dp = glm::dvec3(cloud.positions[a] - cloud.positions[b]) / s;
      const glm::dvec3 dn = glm::dvec3(cloud.normals[a] - cloud.normals[b]) / double(config.sigma_n);
      const glm::dvec3 dc = glm::dvec3(glm::vec3(cloud.colors[a]) - glm::vec3(cloud.colors[b])) / (255.0 * config.sigma_c_rgb);
      min_d = std::min(min_d, std::sqrt(glm::dot(dp, dp) + glm::dot(dn, dn) + glm::dot(dc, dc)));
    }
  EXPECT_GT(min_d, bound);
}

TEST(SpectralSampler, ResultDoesNotDependOnThreadCount) {
  const Surfels cloud = test::sphere(30000, 0.1f, 11);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.seed = 3;
  const SpectralSampler sampler(config);
  const SampleTarget target{.count = 3000};
  const SpectralSampling parallel = sampler(cloud, target);
  SpectralSampling serial;
  {
    tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
    serial = sampler(cloud, target);
  }
  EXPECT_EQ(parallel.indices, serial.indices);
  EXPECT_EQ(sampler(cloud, target).indices, parallel.indices) << "same seed, same output";
  config.seed = 4;
  EXPECT_NE(SpectralSampler(config)(cloud, target).indices, parallel.indices) << "the seed matters";
}

TEST(SpectralSampler, RigidMotionLeavesTheSelectionUnchanged) {
  // Design note 8.5(v): catches the per-point-weight pitfall of section 2.4.
  const Surfels cloud = rich_surface(2000, 6);
  const SpectralSamplerConfig config = exact_config();
  const SpectralSampler sampler(config);
  Surfels moved = cloud;
  const glm::mat4 rot = glm::rotate(glm::mat4(1.0f), 1.1f, glm::normalize(glm::vec3(0.3f, -0.5f, 0.8f)));
  for (std::size_t i = 0; i < moved.size(); ++i) {
    moved.positions[i] = glm::vec3(rot * glm::vec4(cloud.positions[i], 1.0f)) + glm::vec3(0.3f, -0.2f, 0.45f);
    moved.normals[i] = glm::vec3(rot * glm::vec4(cloud.normals[i], 0.0f));
  }
  EXPECT_EQ(sampler.at_scale(cloud, kRichSigmaMm).indices, sampler.at_scale(moved, kRichSigmaMm).indices);
}

// ---------------------------------------------------------------------------
// Counts, spacing, adaptivity.

TEST(SpectralSampler, HitsTheTargetCountOnASphere) {
  const Surfels cloud = test::sphere(60000, 0.1f, 1);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  const SpectralSampler sampler(config);
  for (const std::size_t target : {1500u, 6000u}) {
    const SpectralSampling got = sampler(cloud, {.count = target});
    EXPECT_EQ(got.indices.size(), target);
    EXPECT_LE(std::abs(static_cast<double>(got.threshold_count) - target), 0.02 * target + 1)
        << "the sigma_p search itself lands within target_tolerance_rel";
  }
}

TEST(SpectralSampler, PilotPredictsTheCountOfTheFullPass) {
  // The pilot (A5) runs threshold passes on one block in pilot_block_stride
  // and extrapolates the count from the block interiors; the full pass at the
  // sigma_p it predicts must land within target_tolerance_rel, so the search
  // needs a single full pass.
  const Surfels cloud = test::plane_patch(200000, 0.4f, 8);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;
  config.pilot_min_points = 1000;
  const SpectralSampling got = SpectralSampler(config)(cloud, {.count = 4000});
  EXPECT_EQ(got.indices.size(), 4000u);
  EXPECT_EQ(got.threshold_passes, 1u);
  EXPECT_LE(std::abs(static_cast<double>(got.threshold_count) - 4000.0), 0.02 * 4000.0);
  const auto pilots = std::count_if(got.phases.begin(), got.phases.end(), [](const SpectralPhase& p) { return p.name == "pilot"; });
  EXPECT_GE(pilots, 1);
  config.pilot_min_points = 0;  // no pilot: same target, same exact count
  EXPECT_EQ(SpectralSampler(config)(cloud, {.count = 4000}).indices.size(), 4000u);
}

TEST(SpectralSampler, HitsTheTargetRatioOnAPlane) {
  const Surfels cloud = test::plane_patch(50000, 0.2f, 2);
  const SpectralSampler sampler(SpectralSamplerConfig{});
  const SpectralSampling got = sampler(cloud, {.ratio = 0.1});
  EXPECT_EQ(got.indices.size(), 5000u);
}

TEST(SpectralSampler, SamplesAreBlueNoise) {
  // Normalised minimum spacing (closest pair over mean nearest-neighbour
  // distance) with the default tau; i.i.d. uniform points are far lower.
  const float radius = 0.1f;
  const Surfels cloud = test::sphere(80000, radius, 3);
  const double area = 4.0 * M_PI * radius * radius;
  const std::size_t target = 4000;
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;  // sphere: curvature is uniform anyway
  config.relaxation = SpectralRelaxation::kNone;  // the pass's hard-disk bound (relaxation trades it for evenness)
  const SpectralSampling got = SpectralSampler(config)(cloud, {.count = target});
  const SimplificationMetrics m =
      measure_simplification(cloud, cloud.select(got.indices), {.surface_area_m2 = area});
  EXPECT_GE(m.min_spacing_rel, 0.7);
  // The hard-disk bound of invariant (i), sqrt(-ln(1 - tau) / 2) sigma_p, in metres.
  EXPECT_GE(m.relative_radius * std::sqrt(2.0 * area / (std::sqrt(3.0) * target)),
            std::sqrt(-std::log(1.0 - config.tau) / 2.0) * got.sigma_p_mm * 1e-3 * 0.999);
  std::vector<std::uint32_t> iid(target);
  std::iota(iid.begin(), iid.end(), 0u);  // the cloud is i.i.d. uniform already
  const SimplificationMetrics u = measure_simplification(cloud, cloud.select(iid), {.surface_area_m2 = area});
  EXPECT_LT(u.min_spacing_rel, 0.2);
  EXPECT_LT(u.relative_radius, 0.2);
}

TEST(SpectralSampler, FeatureWeightQuadruplesTheDensity) {
  // Density ~ 1 / (sigma_p w)^2: the w = 0.5 disc gets ~4x its surroundings.
  Surfels cloud = test::plane_patch(120000, 0.2f, 4);
  test::set_disc_weight(cloud, {0.1f, 0.1f}, 0.04f, 0.5f);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;
  config.sigma_c_rgb = 0.0f;
  const SpectralSampling got = SpectralSampler(config).at_scale(cloud, 2.0f);
  // Count in the disc interior and in a ring well outside it (away from the
  // disc border and the patch border), per input point (input is uniform).
  std::size_t in_disc = 0, in_ring = 0, pts_disc = 0, pts_ring = 0;
  auto zone = [&](std::size_t i) {
    const float r = glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.1f, 0.1f));
    return r < 0.035f ? 1 : (r > 0.05f && r < 0.09f ? 2 : 0);
  };
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (zone(i) == 1) ++pts_disc;
    if (zone(i) == 2) ++pts_ring;
  }
  for (const std::uint32_t i : got.indices) {
    if (zone(i) == 1) ++in_disc;
    if (zone(i) == 2) ++in_ring;
  }
  const double ratio = (double(in_disc) / pts_disc) / (double(in_ring) / pts_ring);
  EXPECT_GE(ratio, 3.5);
  EXPECT_LE(ratio, 4.5);
}

// ---------------------------------------------------------------------------
// Incremental re-sampling.

TEST(IncrementalSpectralSampler, ChangesNothingOutsideTheRegionAndMatchesAFullRerunInside) {
  Surfels cloud = test::plane_patch(100000, 0.2f, 5);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;
  // The pass's sample-by-sample agreement; relaxed, the region's samples
  // settle in another local optimum than the full run's (same count and
  // evenness: spectral_relaxation_test.cpp).
  config.relaxation = SpectralRelaxation::kNone;
  const float sigma_mm = 2.0f;
  IncrementalSpectralSampler inc(cloud, config, sigma_mm, 1);
  const std::vector<std::uint32_t> before = inc.samples();
  EXPECT_EQ(before, SpectralSampler(config).at_scale(cloud, sigma_mm).indices) << "same state as a full pass";
  // An "eye": 5 % of the points (a disc) change to w = 0.5.
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.06f, 0.12f)) < 0.025f) changed.push_back(i);
  ASSERT_NEAR(double(changed.size()) / cloud.size(), 0.05, 0.01);
  const std::vector<float> w(changed.size(), 0.5f);
  const IncrementalUpdate stats = inc.update_weights(changed, w);
  const std::vector<std::uint32_t> after = inc.samples();
  const std::vector<std::uint8_t> region = inc.last_region_mask();
  EXPECT_GT(stats.added, stats.removed) << "w = 0.5 adds samples";
  // Outside: exactly as before.
  std::vector<std::uint8_t> was(cloud.size(), 0), is(cloud.size(), 0);
  for (const auto i : before) was[i] = 1;
  for (const auto i : after) is[i] = 1;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (!region[i]) {
      ASSERT_EQ(was[i], is[i]) << "point " << i << " outside the region changed";
    }
  // Inside: against a full re-run with the new weights. Documented tolerance:
  // the sample counts agree to 2 % and at least 90 % of the full re-run's
  // samples in the region are picked identically (the rest differ by the
  // cascade that the frozen outside cuts off, near the region border).
  cloud.weights.assign(cloud.size(), 1.0f);
  for (const auto i : changed) cloud.weights[i] = 0.5f;
  const std::vector<std::uint32_t> full = SpectralSampler(config).at_scale(cloud, sigma_mm).indices;
  std::size_t full_in = 0, inc_in = 0, same = 0;
  std::vector<std::uint8_t> in_full(cloud.size(), 0);
  for (const auto i : full) in_full[i] = 1;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (!region[i]) continue;
    full_in += in_full[i];
    inc_in += is[i];
    same += in_full[i] && is[i];
  }
  EXPECT_NEAR(double(inc_in), double(full_in), 0.02 * full_in);
  EXPECT_GE(double(same), 0.9 * full_in);
}

TEST(IncrementalSpectralSampler, ReSamplingEveryCellReproducesTheFullRerun) {
  // Every 37th point changes, so every cell is dirty and the region is the
  // whole cloud: the update must then be exactly the full pass.
  Surfels cloud = test::plane_patch(20000, 0.1f, 6);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;
  const float sigma_mm = 2.0f;
  IncrementalSpectralSampler inc(cloud, config, sigma_mm, 1);
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); i += 37) changed.push_back(i);
  inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
  cloud.weights.assign(cloud.size(), 1.0f);
  for (const auto i : changed) cloud.weights[i] = 0.5f;
  EXPECT_EQ(inc.samples(), SpectralSampler(config).at_scale(cloud, sigma_mm).indices);
}

TEST(IncrementalSpectralSampler, RestoringTheWeightsRestoresTheSamplesExactly) {
  // The region is re-run in rank order against the untouched outside, so with
  // the old weights back it must make exactly the old decisions (and the
  // per-update stamps must not leak from one update into the next). Without
  // relaxation only: relaxed, the region's pass sees relaxed neighbours
  // outside instead of the pass's own, and the relaxation then starts from
  // a different state (spectral_relaxation_test.cpp checks what holds then).
  const Surfels cloud = test::plane_patch(60000, 0.15f, 8);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;
  config.relaxation = SpectralRelaxation::kNone;
  IncrementalSpectralSampler inc(cloud, config, 2.0f, 1);
  const std::vector<std::uint32_t> before = inc.samples();
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - glm::vec2(0.07f, 0.08f)) < 0.02f) changed.push_back(i);
  for (int round = 0; round < 2; ++round) {
    const IncrementalUpdate there = inc.update_weights(changed, std::vector<float>(changed.size(), 0.5f));
    EXPECT_GT(there.added, there.removed);
    EXPECT_NE(inc.samples(), before);
    const IncrementalUpdate back = inc.update_weights(changed, std::vector<float>(changed.size(), 1.0f));
    EXPECT_EQ(back.region_points, there.region_points);
    EXPECT_EQ(inc.samples(), before) << "round " << round;
  }
}

TEST(IncrementalSpectralSampler, AWiderHaloReachesTwoCellsAndStillFreezesTheOutside) {
  // halo_cells beyond the neighbour lists' ring count takes the hash lookup
  // path of the dilation.
  const Surfels cloud = test::plane_patch(60000, 0.15f, 9);
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  config.sigma_n = 0.0f;
  const glm::vec2 centre(0.07f, 0.07f);
  const float radius = 0.015f;
  std::vector<std::uint32_t> changed;
  for (std::uint32_t i = 0; i < cloud.size(); ++i)
    if (glm::length(glm::vec2(cloud.positions[i]) - centre) < radius) changed.push_back(i);
  const std::vector<float> w(changed.size(), 0.5f);
  IncrementalSpectralSampler one(cloud, config, 2.0f, 1), two(cloud, config, 2.0f, 2);
  const std::vector<std::uint32_t> before = two.samples();
  const IncrementalUpdate s1 = one.update_weights(changed, w);
  const IncrementalUpdate s2 = two.update_weights(changed, w);
  EXPECT_GT(s2.region_points, s1.region_points);
  const std::vector<std::uint8_t> r1 = one.last_region_mask(), r2 = two.last_region_mask();
  const float h = two.cell_size_m();
  // A point within k cell edges of a changed point lies in a cell at
  // Chebyshev distance <= k of that point's cell. Changed points are dense
  // (spacing ~0.6 mm against h of several mm), hence the 1 mm slack.
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const float d = glm::length(glm::vec2(cloud.positions[i]) - centre);
    if (r1[i]) {
      ASSERT_TRUE(r2[i]) << "point " << i << " in the 1-ring region but not the 2-ring one";
    }
    if (d < radius + 2.0f * h - 1e-3f) {
      ASSERT_TRUE(r2[i]) << "point " << i << " at " << d << " m not re-sampled";
    }
  }
  std::vector<std::uint8_t> was(cloud.size(), 0), is(cloud.size(), 0);
  for (const auto i : before) was[i] = 1;
  for (const auto i : two.samples()) is[i] = 1;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (!r2[i]) {
      ASSERT_EQ(was[i], is[i]) << "point " << i << " outside the region changed";
    }
}

// ---------------------------------------------------------------------------
// Bad input.

TEST(SpectralSampler, RejectsBadInputWithClearErrors) {
  const SpectralSampler sampler(SpectralSamplerConfig{});
  EXPECT_FACESTREAM_ERROR(sampler(Surfels{}, {.count = 10}), ErrorCode::kInput, "empty");
  Surfels nan_cloud = test::plane_patch(100, 0.1f, 1);
  nan_cloud.positions[17].y = std::nanf("");
  EXPECT_FACESTREAM_ERROR(sampler(nan_cloud, {.count = 10}), ErrorCode::kInput, "point 17 has a non-finite");
  Surfels zero_normal = test::plane_patch(100, 0.1f, 1);
  zero_normal.normals[5] = glm::vec3(0.0f);
  EXPECT_FACESTREAM_ERROR(sampler(zero_normal, {.count = 10}), ErrorCode::kInput, "point 5 has a zero-length");
  const Surfels ok = test::plane_patch(100, 0.1f, 1);
  EXPECT_FACESTREAM_ERROR(sampler(ok, {.count = 101}), ErrorCode::kInput, "exceeds the 100 input points");
  EXPECT_FACESTREAM_ERROR(sampler(ok, {.ratio = 1.5}), ErrorCode::kInput, "ratio");
  Surfels bad_weight = ok;
  bad_weight.weights.assign(100, 1.0f);
  bad_weight.weights[3] = 0.0f;
  EXPECT_FACESTREAM_ERROR(sampler(bad_weight, {.count = 10}), ErrorCode::kInput, "point 3 has weight");
  IncrementalSpectralSampler inc(ok, SpectralSamplerConfig{}, 5.0f, 1);
  const std::uint32_t idx[] = {100};
  const float w[] = {0.5f};
  EXPECT_FACESTREAM_ERROR(inc.update_weights(idx, w), ErrorCode::kInput, "out of range");
}

}  // namespace
}  // namespace facestream
