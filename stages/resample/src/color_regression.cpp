// Robust colour regression, Kim et al., ETRI J. 2012, eq. 5. The kernel and
// the per-query scale are those of the sampler (spectral_sampler.cpp, A2):
// weights use |p_q - p_i|^2 / (sigma_p w_q)^2, the query's own weight. Starting
// from sigma_c = infinity gives c0, the position-and-normal kernel average
// (design note 5); each further step is one mean-shift step in colour. The
// transfer of RIMLS's refitting (MeshLab, rimls.tpp) to colour is by analogy.
#include "facestream/resample/color_regression.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "facestream/core/error.h"
#include "point_grid.h"

namespace facestream {

ColorRegressionConfig ColorRegressionConfig::from_config(const ConfigNode& node) {
  ColorRegressionConfig c;
  node.read("radius", c.radius);
  node.read("tolerance_rgb", c.tolerance_rgb);
  node.read("max_iterations", c.max_iterations);
  if (!(c.radius >= 1.0f && c.radius <= 8.0f)) node.fail("radius", fmt::format("must be in [1, 8], got {}", c.radius));
  if (!(c.tolerance_rgb > 0.0f)) node.fail("tolerance_rgb", fmt::format("must be > 0, got {}", c.tolerance_rgb));
  if (c.max_iterations < 1) node.fail("max_iterations", "must be >= 1");
  return c;
}

namespace {

/// One query of the regression: where it sits and its kernel scale.
struct ColorQuery {
  glm::vec3 position;
  glm::vec3 normal;  ///< unused when the normal term is off
  float weight;
};

/// eq. 5 at `count` queries, query(k) giving the k-th. Shared by the subset
/// and the point-set forms.
template <typename Query>
ColorRegression regress(const Surfels& cloud, std::size_t count, Query&& query, bool use_normals,
                        const KernelBandwidths& kernel, const ColorRegressionConfig& config, const ProgressFn& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  ColorRegression out;
  out.colors.resize(count);
  if (count == 0) return out;

  const float sigma_p = kernel.sigma_p_mm * 1e-3f;
  const float inv_n2 = use_normals ? 1.0f / (kernel.sigma_n * kernel.sigma_n) : 0.0f;
  const bool robust = kernel.sigma_c_rgb > 0.0f;
  const float inv_c2 = robust ? 1.0f / (kernel.sigma_c_rgb * kernel.sigma_c_rgb) : 0.0f;
  const float r2 = config.radius * config.radius;
  const Bounds b = bounds_of(cloud.positions);
  const resample_detail::PointGrid grid(
      cloud.positions, resample_detail::clamp_cell_size(config.radius * sigma_p, b.diagonal()), b.min);

  report(progress, 0.0, "colour regression");
  std::atomic<std::size_t> steps{0}, not_converged{0};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, count, 64), [&](const tbb::blocked_range<std::size_t>& r) {
    std::vector<glm::vec3> colour;
    std::vector<float> weight;
    std::size_t local_steps = 0, local_nc = 0;
    for (std::size_t k = r.begin(); k != r.end(); ++k) {
      const ColorQuery q = query(k);
      const glm::vec3 pq = q.position;
      const float alpha = 1.0f / (sigma_p * q.weight * sigma_p * q.weight);
      colour.clear();
      weight.clear();
      grid.for_each_near(pq, config.radius * sigma_p * q.weight, [&](std::uint32_t i) {
        const glm::vec3 d = cloud.positions[i] - pq;
        float e = alpha * glm::dot(d, d);
        if (e >= r2) return;
        if (use_normals) {
          const glm::vec3 dn = cloud.normals[i] - q.normal;
          e += glm::dot(dn, dn) * inv_n2;
          if (e >= r2) return;
        }
        colour.push_back(glm::vec3(cloud.colors[i]) * (1.0f / 255.0f));
        weight.push_back(std::exp(-e));
      });
      // c0: sigma_c = infinity.
      glm::vec3 c(0.0f);
      float sum = 0.0f;
      for (std::size_t i = 0; i < colour.size(); ++i) {
        c += weight[i] * colour[i];
        sum += weight[i];
      }
      if (!(sum > 0.0f)) {
        // Only a point set's query can have no input point in its kernel
        // (an input point is in its own): take the nearest input point's.
        float best = std::numeric_limits<float>::max();
        const float limit = 2.0f * (glm::length(pq - b.center()) + b.diagonal());
        for (float reach = 2.0f * config.radius * sigma_p * q.weight; best == std::numeric_limits<float>::max() && reach < limit;
             reach *= 4.0f)
          grid.for_each_near(pq, reach, [&](std::uint32_t i) {
            const glm::vec3 d = cloud.positions[i] - pq;
            if (glm::dot(d, d) < best) best = glm::dot(d, d), c = glm::vec3(cloud.colors[i]) * (1.0f / 255.0f);
          });
        out.colors[k] = c;
        continue;
      }
      c /= sum;
      if (robust) {
        std::uint32_t it = 0;
        bool converged = false;
        for (; it < config.max_iterations && !converged; ++it) {
          glm::vec3 next(0.0f);
          float total = 0.0f;
          for (std::size_t i = 0; i < colour.size(); ++i) {
            const glm::vec3 dc = colour[i] - c;
            const float wi = weight[i] * std::exp(-glm::dot(dc, dc) * inv_c2);
            next += wi * colour[i];
            total += wi;
          }
          if (!(total > 0.0f)) {  // every neighbour underflowed: keep the estimate
            converged = true;
            break;
          }
          next /= total;
          const glm::vec3 change = glm::abs(next - c);
          c = next;
          converged = std::max({change.x, change.y, change.z}) < config.tolerance_rgb;
        }
        local_steps += it;
        if (!converged) ++local_nc;
      }
      out.colors[k] = c;
    }
    steps += local_steps;
    not_converged += local_nc;
  });
  report(progress, 1.0, "colour regression");
  out.mean_iterations = static_cast<double>(steps.load()) / static_cast<double>(count);
  out.not_converged = not_converged.load();
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

void check_regression_input(const Surfels& cloud, const KernelBandwidths& kernel) {
  if (!cloud.has_colors()) fail(ErrorCode::kInput, "colour regression: the point cloud has no colours");
  if (!(kernel.sigma_p_mm > 0.0f))
    fail(ErrorCode::kInput, "colour regression: sigma_p_mm must be > 0, got {}", kernel.sigma_p_mm);
}

}  // namespace

ColorRegression regress_colors(const Surfels& cloud, std::span<const std::uint32_t> samples,
                               const KernelBandwidths& kernel, const ColorRegressionConfig& config,
                               const ProgressFn& progress) {
  check_regression_input(cloud, kernel);
  for (const std::uint32_t s : samples)
    if (s >= cloud.size())
      fail(ErrorCode::kInput, "colour regression: sample index {} out of range ({} points)", s, cloud.size());
  const bool use_normals = cloud.has_normals() && kernel.sigma_n > 0.0f;
  return regress(
      cloud, samples.size(),
      [&](std::size_t k) {
        const std::uint32_t q = samples[k];
        return ColorQuery{cloud.positions[q], use_normals ? cloud.normals[q] : glm::vec3(0.0f), weight_at(cloud, q)};
      },
      use_normals, kernel, config, progress);
}

ColorRegression regress_colors(const Surfels& cloud, const Surfels& points, const KernelBandwidths& kernel,
                               const ColorRegressionConfig& config, const ProgressFn& progress) {
  check_regression_input(cloud, kernel);
  points.validate();
  for (std::size_t k = 0; k < points.size(); ++k)
    if (!(std::isfinite(points.positions[k].x) && std::isfinite(points.positions[k].y) &&
          std::isfinite(points.positions[k].z)))
      fail(ErrorCode::kInput, "colour regression: point {} has a non-finite position", k);
  for (std::size_t k = 0; points.has_weights() && k < points.size(); ++k)
    if (!(points.weights[k] > 0.0f && points.weights[k] <= 1.0f))
      fail(ErrorCode::kInput, "colour regression: point {} has weight {} outside (0, 1]", k, points.weights[k]);
  const bool use_normals = cloud.has_normals() && points.has_normals() && kernel.sigma_n > 0.0f;
  return regress(
      cloud, points.size(),
      [&](std::size_t k) {
        return ColorQuery{points.positions[k], use_normals ? points.normals[k] : glm::vec3(0.0f), weight_at(points, k)};
      },
      use_normals, kernel, config, progress);
}

std::vector<glm::u8vec3> to_srgb8(std::span<const glm::vec3> colors) {
  std::vector<glm::u8vec3> out(colors.size());
  for (std::size_t i = 0; i < colors.size(); ++i) {
    const glm::vec3 c = glm::clamp(colors[i], 0.0f, 1.0f) * 255.0f + 0.5f;
    out[i] = glm::u8vec3(static_cast<std::uint8_t>(c.x), static_cast<std::uint8_t>(c.y), static_cast<std::uint8_t>(c.z));
  }
  return out;
}

}  // namespace facestream
