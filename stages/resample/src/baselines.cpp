// Baseline simplifiers: uniform random, voxel grid, Poisson-disk dart throwing
// (Cook 1986; the maximal dart-throwing variant of Lagae & Dutré 2008's
// comparison). Sequential and simple on purpose: they are reference points.
#include "facestream/resample/baselines.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <unordered_map>

#include <glm/geometric.hpp>

#include "facestream/core/error.h"
#include "point_grid.h"

namespace facestream {

namespace {

void check_input(const Surfels& cloud, std::size_t count, std::string_view who) {
  if (cloud.empty()) fail(ErrorCode::kInput, "{}: the point cloud is empty", who);
  if (count < 1 || count > cloud.size())
    fail(ErrorCode::kInput, "{}: target of {} samples is outside [1, {}] (the input size)", who, count, cloud.size());
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const glm::vec3& p = cloud.positions[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      fail(ErrorCode::kInput, "{}: point {} has a non-finite coordinate", who, i);
  }
}

std::vector<std::uint32_t> shuffled(std::size_t n, std::uint64_t seed) {
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::mt19937_64 rng(seed);
  for (std::size_t i = n; i > 1; --i) std::swap(order[i - 1], order[static_cast<std::size_t>(rng() % i)]);
  return order;
}

/// Drops or adds random points so that `picked` has exactly `count` entries.
std::size_t adjust_to_count(std::vector<std::uint32_t>& picked, std::size_t n, std::size_t count, std::uint64_t seed) {
  std::size_t adjusted = 0;
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);
  if (picked.size() > count) {
    adjusted = picked.size() - count;
    for (std::size_t i = picked.size(); i > 1; --i) std::swap(picked[i - 1], picked[static_cast<std::size_t>(rng() % i)]);
    picked.resize(count);
  } else if (picked.size() < count) {
    std::vector<std::uint8_t> in(n, 0);
    for (const std::uint32_t i : picked) in[i] = 1;
    for (const std::uint32_t i : shuffled(n, seed ^ 0x5bd1e995ull)) {
      if (picked.size() >= count) break;
      if (!in[i]) {
        picked.push_back(i);
        ++adjusted;
      }
    }
  }
  std::sort(picked.begin(), picked.end());
  return adjusted;
}

/// Next parameter of a search for `count` where the result falls like
/// parameter^-2 (a surface): secant in log-log once two points are known,
/// kept inside the bracket [lo (too many), hi (too few)].
struct PowerLawSearch {
  double lo = 0.0, hi = 0.0, prev_log_x = 0.0, prev_log_y = 0.0;
  bool have_prev = false;
  double next(double x, double got, double want) {
    if (got > want) lo = std::max(lo, x);
    else hi = hi == 0.0 ? x : std::min(hi, x);
    const double lx = std::log(x), ly = std::log(std::max(got, 1.0));
    double slope = -2.0;
    if (have_prev && std::abs(lx - prev_log_x) > 1e-12) slope = std::clamp((ly - prev_log_y) / (lx - prev_log_x), -4.0, -0.5);
    double out = std::exp(lx + (std::log(want) - ly) / slope);
    if (lo > 0.0 && hi > 0.0 && !(out > lo && out < hi)) out = std::sqrt(lo * hi);
    prev_log_x = lx, prev_log_y = ly, have_prev = true;
    return out;
  }
};

double elapsed(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

BaselineConfig BaselineConfig::from_config(const ConfigNode& node) {
  BaselineConfig c;
  node.read("seed", c.seed);
  node.read("target_tolerance_rel", c.target_tolerance_rel);
  node.read("max_search_passes", c.max_search_passes);
  if (!(c.target_tolerance_rel > 0.0f && c.target_tolerance_rel < 0.5f))
    node.fail("target_tolerance_rel", fmt::format("must be in (0, 0.5), got {}", c.target_tolerance_rel));
  if (c.max_search_passes < 1) node.fail("max_search_passes", "must be >= 1");
  return c;
}

BaselineSampling uniform_random_simplify(const Surfels& cloud, std::size_t count, const BaselineConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  check_input(cloud, count, "uniform random simplification");
  std::vector<std::uint32_t> all(cloud.size());
  std::iota(all.begin(), all.end(), 0u);
  std::mt19937_64 rng(config.seed);
  for (std::size_t i = 0; i < count; ++i)
    std::swap(all[i], all[i + static_cast<std::size_t>(rng() % (all.size() - i))]);
  all.resize(count);
  std::sort(all.begin(), all.end());
  BaselineSampling out;
  out.indices = std::move(all);
  out.seconds = elapsed(t0);
  return out;
}

BaselineSampling voxel_grid_simplify(const Surfels& cloud, std::size_t count, const BaselineConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  check_input(cloud, count, "voxel-grid simplification");
  const Bounds b = bounds_of(cloud.positions);
  const double diag = std::max<double>(b.diagonal(), 1e-9);
  // Surface guess: count ~ area / s^2 with area ~ diag^2 / 3.
  double s = diag / std::sqrt(3.0 * static_cast<double>(count));
  PowerLawSearch search;
  std::vector<std::uint32_t> picked;
  BaselineSampling out;
  for (std::uint32_t pass = 0; pass < config.max_search_passes; ++pass) {
    ++out.search_passes;
    const float cell = resample_detail::clamp_cell_size(static_cast<float>(s), static_cast<float>(diag));
    const resample_detail::PointGrid grid(cloud.positions, cell, b.min);
    const double got = static_cast<double>(grid.cell_count());
    if (std::abs(got - static_cast<double>(count)) <= config.target_tolerance_rel * static_cast<double>(count) ||
        pass + 1 == config.max_search_passes) {
      picked.clear();
      picked.reserve(grid.cell_count());
      for (std::uint32_t c = 0; c < grid.cell_count(); ++c) {
        const auto pts = grid.points_in(c);
        glm::dvec3 centroid(0.0);
        for (const std::uint32_t i : pts) centroid += glm::dvec3(cloud.positions[i]);
        centroid /= static_cast<double>(pts.size());
        std::uint32_t best = pts[0];
        double best_d = 1e300;
        for (const std::uint32_t i : pts) {
          const double d = glm::dot(glm::dvec3(cloud.positions[i]) - centroid, glm::dvec3(cloud.positions[i]) - centroid);
          if (d < best_d) best_d = d, best = i;
        }
        picked.push_back(best);
      }
      out.parameter_mm = static_cast<float>(cell * 1e3);
      break;
    }
    s = search.next(s, got, static_cast<double>(count));
  }
  out.adjusted = adjust_to_count(picked, cloud.size(), count, config.seed);
  out.indices = std::move(picked);
  out.seconds = elapsed(t0);
  return out;
}

BaselineSampling poisson_disk_simplify(const Surfels& cloud, std::size_t count, const BaselineConfig& config) {
  const auto t0 = std::chrono::steady_clock::now();
  check_input(cloud, count, "Poisson-disk simplification");
  const Bounds b = bounds_of(cloud.positions);
  const double diag = std::max<double>(b.diagonal(), 1e-9);
  const std::vector<std::uint32_t> order = shuffled(cloud.size(), config.seed);
  // Maximal dart throwing reaches relative radius ~0.75: count ~ area / (1.9 r^2).
  double radius = diag / std::sqrt(3.0 * 1.9 * static_cast<double>(count));
  PowerLawSearch search;
  BaselineSampling out;
  std::vector<std::uint32_t> picked;
  auto dart_pass = [&](double r, std::size_t stop_at) {
    const float cell = resample_detail::clamp_cell_size(static_cast<float>(r), static_cast<float>(diag));
    const resample_detail::PointGrid grid(cloud.positions, cell, b.min);
    std::vector<std::vector<std::uint32_t>> neighbours(grid.cell_count());
    for (std::uint32_t c = 0; c < grid.cell_count(); ++c) neighbours[c] = grid.neighbours_of(c);
    std::vector<std::uint32_t> slots(cloud.size());
    std::vector<std::uint32_t> filled(grid.cell_count(), 0);
    const float r2 = static_cast<float>(r * r);
    picked.clear();
    for (const std::uint32_t q : order) {
      if (picked.size() >= stop_at) break;
      const glm::vec3 pq = cloud.positions[q];
      const std::uint32_t cq = grid.cell_of(q);
      bool free = true;
      for (const std::uint32_t c : neighbours[cq]) {
        const std::uint32_t* s = slots.data() + grid.cell_begin(c);
        for (std::uint32_t k = 0; k < filled[c] && free; ++k) {
          const glm::vec3 d = cloud.positions[s[k]] - pq;
          free = glm::dot(d, d) >= r2;
        }
        if (!free) break;
      }
      if (!free) continue;
      slots[grid.cell_begin(cq) + filled[cq]++] = q;
      picked.push_back(q);
    }
    ++out.search_passes;
  };
  // The radius of the pass that came closest above the count: its first
  // `count` darts keep the full disk radius, where topping a short pass up
  // with random points would put some of them almost on top of others.
  double over_radius = 0.0;
  std::size_t over_count = std::numeric_limits<std::size_t>::max();
  for (std::uint32_t pass = 0; pass < config.max_search_passes; ++pass) {
    dart_pass(radius, cloud.size());
    if (picked.size() >= count && picked.size() < over_count) over_count = picked.size(), over_radius = radius;
    const double got = static_cast<double>(picked.size());
    if (std::abs(got - static_cast<double>(count)) <= config.target_tolerance_rel * static_cast<double>(count)) break;
    if (pass + 1 < config.max_search_passes) radius = search.next(radius, got, static_cast<double>(count));
  }
  if (picked.size() < count && over_radius > 0.0) {
    radius = over_radius;
    dart_pass(radius, count);
  } else if (picked.size() > count) {
    dart_pass(radius, count);  // the first `count` darts of the same pass
  }
  out.parameter_mm = static_cast<float>(radius * 1e3);
  out.adjusted = adjust_to_count(picked, cloud.size(), count, config.seed);
  out.indices = std::move(picked);
  out.seconds = elapsed(t0);
  return out;
}

}  // namespace facestream
