// Simplification benchmark of issue 4: the Lee Perry-Smith scan sampled at
// 1,004k points, simplified to 15 % and 10 % (the paper's 85 % and 90 %) by
// the spectral sampler (issue 26: with the relaxation sweeps and the old
// single pass, full kernel and position only), the three baselines and, when CGAL was found at
// configure time, CGAL's hierarchy_simplify_point_set and
// wlop_simplify_and_regularize_point_set. Every run reports its wall time,
// its CPU time (all threads) and every metric of simplification_metrics.h as
// counters (evenness on the mesh's area, see README); the incremental
// benchmark re-weights 5 % of the points.
//
// Run by hand: build/bench/resample_simplify_bench [--benchmark_filter=...].
// Pin to two cores for the figure: taskset -c 0,1 ... (TBB follows
// the affinity mask). Needs the lee-perry-smith dataset (skips otherwise).
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <numeric>

#include <benchmark/benchmark.h>
#include <glm/geometric.hpp>

#include "facestream/core/data_root.h"
#include "facestream/geometry/knn.h"
#include "facestream/geometry/mesh.h"
#include "facestream/geometry/scan.h"
#include "facestream/resample/baselines.h"
#include "facestream/resample/color_regression.h"
#include "facestream/resample/resample_config.h"
#include "facestream/resample/simplification_metrics.h"
#include "facestream/resample/spectral_sampler.h"

#ifdef FACESTREAM_HAVE_CGAL
#include <CGAL/Simple_cartesian.h>
#include <CGAL/hierarchy_simplify_point_set.h>
#include <CGAL/property_map.h>
#include <CGAL/wlop_simplify_and_regularize_point_set.h>
#endif

namespace facestream {
namespace {

constexpr std::size_t kPoints = 1004000;

/// The 1,004k-point head, sampled once per process.
const Surfels* head() {
  static const std::unique_ptr<Surfels> cloud = [] {
    const DataRoot root = resolve_data_root();
    if (!has_dataset(root, "lee-perry-smith")) return std::unique_ptr<Surfels>();
    const ScanConfig scan = ScanConfig::load(project_config_dir() / "scans/lee-perry-smith.yaml");
    return std::make_unique<Surfels>(sample_scan(scan, root, kPoints, 1));
  }();
  return cloud.get();
}

/// Surface area of the head's mesh (m^2): A of the evenness metric (the
/// displacement map adds a few percent that the mesh does not have).
double head_area_m2() {
  static const double area = [] {
    const DataRoot root = resolve_data_root();
    if (!has_dataset(root, "lee-perry-smith")) return 0.0;
    const ScanConfig scan = ScanConfig::load(project_config_dir() / "scans/lee-perry-smith.yaml");
    const TriangleMesh mesh = load_mesh(root.path / scan.mesh);
    double a = 0.0;
    for (const glm::uvec3& t : mesh.triangles)
      a += 0.5 * glm::length(glm::cross(glm::dvec3(mesh.positions[t.y] - mesh.positions[t.x]),
                                        glm::dvec3(mesh.positions[t.z] - mesh.positions[t.x])));
    return a * scan.mesh_units_m * scan.mesh_units_m;
  }();
  return area;
}

const ResampleConfig& config() {
  static const ResampleConfig c = ResampleConfig::load(project_config_dir() / "resample.yaml");
  return c;
}

double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

void add_metrics(benchmark::State& state, const Surfels& original, const Surfels& simplified) {
  const SimplificationMetrics m = measure_simplification(original, simplified, {.surface_area_m2 = head_area_m2()});
  state.counters["points"] = static_cast<double>(m.output_points);
  state.counters["evenness"] = m.mean_spacing_rel;
  state.counters["ref_to_sample_rel"] = m.reference_to_sample_rel;
  state.counters["hausdorff_rel"] = m.hausdorff_rel;
  state.counters["rms_rel"] = m.rms_rel;
  state.counters["chamfer_rel"] = m.chamfer_rel;
  state.counters["dE_mean"] = m.delta_e_mean;
  state.counters["dE_p95"] = m.delta_e_p95;
  state.counters["min_spacing_rel"] = m.min_spacing_rel;
  state.counters["rel_radius"] = m.relative_radius;
  state.counters["density_ratio"] = m.density_ratio;
}

/// The head with w = 0.5 on a ball holding 5 % of the points (a stand-in
/// for a feature region until the feature stage, issue 6, provides weights),
/// so the density-ratio metric has something to measure.
const Surfels* weighted_head() {
  static const std::unique_ptr<Surfels> cloud = []() -> std::unique_ptr<Surfels> {
    const Surfels* h = head();
    if (!h) return nullptr;
    auto c = std::make_unique<Surfels>(*h);
    const KnnIndex index(c->positions);
    std::vector<std::uint32_t> ball(c->size() / 20);
    std::vector<float> d2(ball.size());
    index.nearest(c->positions[c->size() / 3], ball.size(), ball.data(), d2.data());
    c->weights.assign(c->size(), 1.0f);
    for (const std::uint32_t i : ball) c->weights[i] = 0.5f;
    return c;
  }();
  return cloud.get();
}

/// Runs `simplify` (returns the simplified cloud) once per iteration, timing
/// wall and CPU, then measures the last result.
template <typename Fn>
void run(benchmark::State& state, Fn&& simplify, bool weighted = false) {
  const Surfels* cloud = weighted ? weighted_head() : head();
  if (!cloud) {
    state.SkipWithError("dataset lee-perry-smith not found (set FACESTREAM_DATA)");
    return;
  }
  Surfels out;
  double cpu = 0.0;
  for (auto _ : state) {
    const double c0 = cpu_seconds();
    out = simplify(*cloud, static_cast<double>(state.range(0)) / 100.0);
    cpu += cpu_seconds() - c0;
  }
  state.counters["cpu_s"] = cpu / static_cast<double>(state.iterations());
  add_metrics(state, *cloud, out);
}

Surfels spectral_with(const Surfels& cloud, double ratio, const SpectralSamplerConfig& c) {
  const SpectralSampling s = SpectralSampler(c)(cloud, {.ratio = ratio});
  Surfels out = sampled_points(cloud, s);
  const KernelBandwidths k{s.sigma_p_mm, c.sigma_n, c.sigma_c_rgb};
  out.colors = to_srgb8((s.positions.empty() ? regress_colors(cloud, s.indices, k, config().color_regression)
                                             : regress_colors(cloud, out, k, config().color_regression))
                            .colors);
  return out;
}
/// configs/resample.yaml with the relaxation sweeps on (issue 26's "after",
/// whatever the shipped default).
SpectralSamplerConfig relaxed() {
  SpectralSamplerConfig c = config().spectral;
  c.relaxation = SpectralRelaxation::kDelta;
  c.positions = SpectralPositions::kInput;
  return c;
}
/// configs/resample.yaml with the old single pass at the input points (issue 26's "before").
SpectralSamplerConfig old_scheme() {
  SpectralSamplerConfig c = config().spectral;
  c.relaxation = SpectralRelaxation::kNone;
  c.positions = SpectralPositions::kInput;
  return c;
}
Surfels spectral(const Surfels& cloud, double ratio) { return spectral_with(cloud, ratio, relaxed()); }
SpectralSamplerConfig position_only(SpectralSamplerConfig c) {
  c.sigma_n = 0.0f;
  c.sigma_c_rgb = 0.0f;
  return c;
}

void BM_Spectral(benchmark::State& state) { run(state, spectral); }
void BM_SpectralOldScheme(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) { return spectral_with(cloud, ratio, old_scheme()); });
}
/// positions: surface (issue 26) after the single pass, full kernel and position only.
SpectralSamplerConfig surface_scheme() {
  SpectralSamplerConfig c = old_scheme();
  c.positions = SpectralPositions::kSurface;
  return c;
}
void BM_SpectralSurface(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) { return spectral_with(cloud, ratio, surface_scheme()); });
}
void BM_SpectralSurfacePositionOnly(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return sampled_points(cloud, SpectralSampler(position_only(surface_scheme()))(cloud, {.ratio = ratio}));
  });
}
void BM_SpectralPositionOnly(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return sampled_points(cloud, SpectralSampler(position_only(relaxed()))(cloud, {.ratio = ratio}));
  });
}
void BM_SpectralPositionOnlyOldScheme(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return sampled_points(cloud, SpectralSampler(position_only(old_scheme()))(cloud, {.ratio = ratio}));
  });
}
void BM_SpectralOldSchemeWeightedBall(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) { return spectral_with(cloud, ratio, old_scheme()); }, true);
}
void BM_SpectralWeightedBall(benchmark::State& state) { run(state, spectral, true); }
void BM_SpectralSurfaceWeightedBall(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) { return spectral_with(cloud, ratio, surface_scheme()); }, true);
}
void BM_VoxelGridWeightedBall(benchmark::State& state) {
  run(
      state,
      [](const Surfels& cloud, double ratio) {
        return cloud.select(voxel_grid_simplify(cloud, SampleTarget{.ratio = ratio}.resolve(cloud.size()),
                                                config().baselines).indices);
      },
      true);
}
void BM_SpectralNoColorRegression(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return sampled_points(cloud, SpectralSampler(relaxed())(cloud, {.ratio = ratio}));
  });
}
void BM_SpectralNoColorRegressionOldScheme(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return cloud.select(SpectralSampler(old_scheme())(cloud, {.ratio = ratio}).indices);
  });
}
void BM_Uniform(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return cloud.select(uniform_random_simplify(cloud, SampleTarget{.ratio = ratio}.resolve(cloud.size()),
                                                config().baselines).indices);
  });
}
void BM_VoxelGrid(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return cloud.select(voxel_grid_simplify(cloud, SampleTarget{.ratio = ratio}.resolve(cloud.size()),
                                            config().baselines).indices);
  });
}
void BM_PoissonDisk(benchmark::State& state) {
  run(state, [](const Surfels& cloud, double ratio) {
    return cloud.select(poisson_disk_simplify(cloud, SampleTarget{.ratio = ratio}.resolve(cloud.size()),
                                              config().baselines).indices);
  });
}

#ifdef FACESTREAM_HAVE_CGAL
using Kernel = CGAL::Simple_cartesian<double>;
using Point = Kernel::Point_3;
using IndexedPoint = std::pair<Point, std::uint32_t>;

/// CGAL's hierarchical clustering (Pauly et al. 2002): clusters are split
/// until at most `size` points and variation <= 1/3 (CGAL's default); `size`
/// is searched so the count lands within 2 % of the target.
Surfels cgal_hierarchy(const Surfels& cloud, double ratio) {
  const std::size_t want = SampleTarget{.ratio = ratio}.resolve(cloud.size());
  double size = 1.0 / ratio;
  std::vector<IndexedPoint> points;
  for (int pass = 0; pass < 6; ++pass) {
    points.clear();
    for (std::uint32_t i = 0; i < cloud.size(); ++i)
      points.emplace_back(Point(cloud.positions[i].x, cloud.positions[i].y, cloud.positions[i].z), i);
    const auto end = CGAL::hierarchy_simplify_point_set(
        points, CGAL::parameters::point_map(CGAL::First_of_pair_property_map<IndexedPoint>())
                    .size(static_cast<unsigned int>(std::max(1.0, std::round(size))))
                    .maximum_variation(1.0 / 3.0));
    points.erase(end, points.end());
    const double got = static_cast<double>(points.size());
    if (std::abs(got - want) <= 0.02 * want) break;
    size *= got / want;
  }
  std::vector<std::uint32_t> idx;
  for (const auto& p : points) idx.push_back(p.second);
  return cloud.select(idx);
}

/// CGAL's WLOP (Huang et al. 2009): moved, regularised points, so normals are
/// dropped and colours/weights are those of the nearest input point.
Surfels cgal_wlop(const Surfels& cloud, double ratio) {
  std::vector<Point> points;
  points.reserve(cloud.size());
  for (const glm::vec3& p : cloud.positions) points.emplace_back(p.x, p.y, p.z);
  std::vector<Point> output;
  // Neighbour radius: CGAL recommends about the sample spacing times a few;
  // 4 x the output's mean spacing from the area estimate.
  const double area = head_area_m2();
  const double spacing = std::sqrt(area / (ratio * static_cast<double>(cloud.size())));
  CGAL::wlop_simplify_and_regularize_point_set<CGAL::Parallel_if_available_tag>(
      points, std::back_inserter(output),
      CGAL::parameters::select_percentage(ratio * 100.0).neighbor_radius(4.0 * spacing).number_of_iterations(10));
  Surfels out;
  for (const Point& p : output)
    out.positions.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
  const KnnIndex index(cloud.positions);
  std::vector<std::uint32_t> nearest;
  std::vector<float> d2;
  index.nearest_batch(out.positions, 1, nearest, d2);
  if (cloud.has_colors())
    for (const std::uint32_t i : nearest) out.colors.push_back(cloud.colors[i]);
  return out;
}

void BM_CgalHierarchy(benchmark::State& state) { run(state, cgal_hierarchy); }
void BM_CgalWlop(benchmark::State& state) { run(state, cgal_wlop); }
#endif

/// Incremental re-sampling: 5 % of the points (a ball around a point of the
/// face, like an eye region) change weight 1 -> 0.5, at the sigma_p the 15 %
/// target needs; the state is reset between iterations outside the timing.
void incremental_5_percent(benchmark::State& state, const SpectralSamplerConfig& spectral_config) {
  const Surfels* cloud = head();
  if (!cloud) {
    state.SkipWithError("dataset lee-perry-smith not found (set FACESTREAM_DATA)");
    return;
  }
  const float sigma_mm = SpectralSampler(spectral_config)(*cloud, {.ratio = 0.15}).sigma_p_mm;
  const KnnIndex index(cloud->positions);
  std::vector<std::uint32_t> region(cloud->size() / 20);
  std::vector<float> d2(region.size());
  index.nearest(cloud->positions[cloud->size() / 3], region.size(), region.data(), d2.data());
  const std::vector<float> half(region.size(), 0.5f), one(region.size(), 1.0f);
  IncrementalSpectralSampler sampler(*cloud, spectral_config, sigma_mm, config().incremental.halo_cells);
  IncrementalUpdate last;
  double cpu = 0.0;
  for (auto _ : state) {
    const double c0 = cpu_seconds();
    last = sampler.update_weights(region, half);
    cpu += cpu_seconds() - c0;
    state.PauseTiming();
    sampler.update_weights(region, one);
    state.ResumeTiming();
  }
  state.counters["cpu_s"] = cpu / static_cast<double>(state.iterations());
  state.counters["region_points"] = static_cast<double>(last.region_points);
  state.counters["added"] = static_cast<double>(last.added);
  state.counters["removed"] = static_cast<double>(last.removed);
  state.counters["sigma_p_mm"] = sigma_mm;
  if (spectral_config.positions == SpectralPositions::kSurface) {
    // How even the region's moved samples end up: the mean distance from
    // each w = 1 sample of the region (the halo) to its nearest other sample,
    // after the update and in a full run at the same weights.
    sampler.update_weights(region, half);
    Surfels weighted = *cloud;
    weighted.weights.assign(cloud->size(), 1.0f);
    for (const std::uint32_t i : region) weighted.weights[i] = 0.5f;
    const SpectralSampling full = SpectralSampler(spectral_config).at_scale(weighted, sigma_mm);
    const std::vector<std::uint8_t> mask = sampler.last_region_mask();
    const auto halo_mean_nn_mm = [&](const std::vector<std::uint32_t>& indices, const std::vector<glm::vec3>& at) {
      const KnnIndex samples(at);
      double sum = 0.0;
      std::size_t count = 0;
      std::uint32_t nn[2];
      float nn_d2[2];
      for (std::size_t k = 0; k < indices.size(); ++k) {
        if (!mask[indices[k]] || weighted.weights[indices[k]] != 1.0f) continue;
        samples.nearest(at[k], 2, nn, nn_d2);
        sum += std::sqrt(static_cast<double>(nn_d2[1])), ++count;
      }
      return count > 0 ? 1e3 * sum / static_cast<double>(count) : 0.0;
    };
    state.counters["halo_nn_mm"] = halo_mean_nn_mm(sampler.samples(), sampler.sample_positions());
    state.counters["halo_nn_full_run_mm"] = halo_mean_nn_mm(full.indices, full.positions);
  }
}
void BM_Incremental5Percent(benchmark::State& state) { incremental_5_percent(state, relaxed()); }
void BM_Incremental5PercentOldScheme(benchmark::State& state) { incremental_5_percent(state, old_scheme()); }
/// positions: surface (issue 26) after the single pass (arg 0) or the relaxation (arg 1).
void BM_Incremental5PercentSurface(benchmark::State& state) {
  SpectralSamplerConfig c = state.range(0) > 0 ? relaxed() : old_scheme();
  c.positions = SpectralPositions::kSurface;
  incremental_5_percent(state, c);
}
/// positions: surface with the feature samples moving too
/// (surface_still_below_weight 0, the scheme before they were kept still).
void BM_Incremental5PercentSurfaceFeaturesMove(benchmark::State& state) {
  SpectralSamplerConfig c = old_scheme();
  c.positions = SpectralPositions::kSurface;
  c.surface_still_below_weight = 0.0f;
  incremental_5_percent(state, c);
}
/// Greedy maximum-Delta selection (issue 26), arg = relaxation sweeps after it.
void BM_Incremental5PercentGreedy(benchmark::State& state) {
  SpectralSamplerConfig c = old_scheme();
  c.selection = SpectralSelection::kGreedy;
  if (state.range(0) > 0) c.relaxation = SpectralRelaxation::kDelta, c.relaxation_sweeps = static_cast<std::uint32_t>(state.range(0));
  incremental_5_percent(state, c);
}

/// Weighted sample elimination (issue 26), arg = relaxation sweeps after it.
void BM_Incremental5PercentElimination(benchmark::State& state) {
  SpectralSamplerConfig c = old_scheme();
  c.selection = SpectralSelection::kElimination;
  if (state.range(0) > 0) c.relaxation = SpectralRelaxation::kDelta, c.relaxation_sweeps = static_cast<std::uint32_t>(state.range(0));
  incremental_5_percent(state, c);
}

/// Peak RSS of the process after the 1M spectral run (the cloud included).
void BM_PeakRss(benchmark::State& state) {
  const Surfels* cloud = head();
  if (!cloud) {
    state.SkipWithError("dataset lee-perry-smith not found (set FACESTREAM_DATA)");
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(SpectralSampler(config().spectral)(*cloud, {.ratio = 0.15}));
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  state.counters["peak_rss_MiB"] = static_cast<double>(u.ru_maxrss) / 1024.0;
  state.counters["bytes_per_point"] = static_cast<double>(u.ru_maxrss) * 1024.0 / static_cast<double>(cloud->size());
}

// Ratios in percent of the input. One iteration each: a run is seconds long.
BENCHMARK(BM_PeakRss)->Iterations(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Spectral)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralOldScheme)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralSurface)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralSurfacePositionOnly)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralPositionOnly)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralPositionOnlyOldScheme)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralWeightedBall)->Arg(15)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralOldSchemeWeightedBall)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralSurfaceWeightedBall)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_VoxelGridWeightedBall)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralNoColorRegression)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_SpectralNoColorRegressionOldScheme)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_VoxelGrid)->Arg(15)->Arg(10)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Uniform)->Arg(15)->Arg(10)->Iterations(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_PoissonDisk)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
#ifdef FACESTREAM_HAVE_CGAL
BENCHMARK(BM_CgalHierarchy)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_CgalWlop)->Arg(15)->Arg(10)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
#endif
BENCHMARK(BM_Incremental5Percent)->Iterations(7)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Incremental5PercentOldScheme)->Iterations(7)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Incremental5PercentSurface)->Arg(0)->Arg(1)->Iterations(7)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Incremental5PercentSurfaceFeaturesMove)->Iterations(7)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Incremental5PercentGreedy)->Arg(0)->Arg(2)->Iterations(7)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Incremental5PercentElimination)->Arg(0)->Arg(2)->Iterations(7)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace facestream

BENCHMARK_MAIN();
