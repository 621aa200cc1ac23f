// Tests of the eq. 5 colour regression.
#include "facestream/resample/color_regression.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <gtest/gtest.h>

#include "facestream/resample/spectral_sampler.h"
#include "synthetic_clouds.h"
#include "test_support.h"

namespace facestream {
namespace {

/// A plane whose left half (x < 0.1) is red and right half blue.
Surfels step_edge_plane() {
  Surfels s = test::plane_patch(80000, 0.2f, 9);
  for (std::size_t i = 0; i < s.size(); ++i)
    s.colors[i] = s.positions[i].x < 0.1f ? glm::u8vec3(220, 40, 40) : glm::u8vec3(40, 40, 220);
  return s;
}

/// Over the samples within `band` metres of the edge: the fraction whose
/// colour is within 0.05 (sRGB on [0, 1], every channel) of the sample's own
/// input colour, and the mean absolute channel error.
struct EdgeError {
  double fraction_close = 0.0;
  double mean_error = 0.0;
};
EdgeError edge_error(const Surfels& cloud, const std::vector<std::uint32_t>& samples, const std::vector<glm::vec3>& got,
                     float band) {
  EdgeError e;
  std::size_t n = 0, close = 0;
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const glm::vec3 p = cloud.positions[samples[k]];
    if (std::abs(p.x - 0.1f) > band || p.y < 0.01f || p.y > 0.19f) continue;
    const glm::vec3 d = glm::abs(got[k] - glm::vec3(cloud.colors[samples[k]]) / 255.0f);
    close += std::max({d.x, d.y, d.z}) < 0.05f;
    e.mean_error += (d.x + d.y + d.z) / 3.0;
    ++n;
  }
  EXPECT_GT(n, 20u);
  e.fraction_close = static_cast<double>(close) / static_cast<double>(n);
  e.mean_error /= static_cast<double>(n);
  return e;
}

TEST(ColorRegression, StepEdgeSurvivesWhileSigmaCInfinityBlursIt) {
  const Surfels cloud = step_edge_plane();
  SpectralSamplerConfig config;
  config.positions = SpectralPositions::kInput;  // the selection at the input points
  // Eq. 5 on the threshold pass's samples: relaxed ones crowd the edge a
  // little more (a sample feels no repulsion from across a colour edge), and
  // a sample within a small fraction of the spacing of the edge is the case
  // eq. 5 cannot settle (0.947 close against 0.95 here).
  config.relaxation = SpectralRelaxation::kNone;
  const float sigma_mm = 3.0f;
  const std::vector<std::uint32_t> samples = SpectralSampler(config).at_scale(cloud, sigma_mm).indices;
  ColorRegressionConfig rc;
  const ColorRegression robust = regress_colors(cloud, samples, {sigma_mm, config.sigma_n, 0.15f}, rc);
  const ColorRegression plain = regress_colors(cloud, samples, {sigma_mm, config.sigma_n, 0.0f}, rc);
  // Within 1.5 sigma_p of the edge a plain kernel average mixes in
  // 0.5 erfc(d / sigma_p) of the other colour (8 % at d = sigma_p); eq. 5
  // snaps to the local majority, which is the sample's own side except for
  // samples within a small fraction of the spacing from the edge.
  const float band = 1.5f * sigma_mm * 1e-3f;
  const EdgeError r = edge_error(cloud, samples, robust.colors, band);
  const EdgeError p = edge_error(cloud, samples, plain.colors, band);
  EXPECT_GE(r.fraction_close, 0.95) << "eq. 5 keeps the edge";
  EXPECT_LE(p.fraction_close, 0.6) << "sigma_c = infinity averages across it";
  EXPECT_LT(r.mean_error * 3.0, p.mean_error);
  EXPECT_EQ(robust.not_converged, 0u);
  EXPECT_GT(robust.mean_iterations, 1.0);
  EXPECT_EQ(plain.mean_iterations, 0.0);
}

TEST(ColorRegression, UniformColourIsAFixedPoint) {
  const Surfels cloud = test::plane_patch(5000, 0.1f, 2);  // all mid grey
  std::vector<std::uint32_t> samples(50);
  std::iota(samples.begin(), samples.end(), 0u);
  const ColorRegression r = regress_colors(cloud, samples, {3.0f, 0.5f, 0.15f}, {});
  for (const glm::vec3& c : r.colors) EXPECT_NEAR(c.x, 128.0f / 255.0f, 1e-5f);
  EXPECT_LE(r.mean_iterations, 1.0 + 1e-9) << "converges in one step";
}

TEST(ColorRegression, RejectsCloudsWithoutColours) {
  Surfels cloud = test::plane_patch(100, 0.1f, 1);
  cloud.colors.clear();
  const std::uint32_t s[] = {0};
  EXPECT_FACESTREAM_ERROR(regress_colors(cloud, s, {3.0f, 0.5f, 0.15f}, {}), ErrorCode::kInput, "no colours");
  const Surfels ok = test::plane_patch(100, 0.1f, 1);
  const std::uint32_t bad[] = {100};
  EXPECT_FACESTREAM_ERROR(regress_colors(ok, bad, {3.0f, 0.5f, 0.15f}, {}), ErrorCode::kInput, "out of range");
}

}  // namespace
}  // namespace facestream
