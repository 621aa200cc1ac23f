// `facestream eval sampling --report F.json --plot F.png` (issue 26): how
// evenly each sampler spreads its samples. Spectral sampling by greedy
// maximum-Delta selection (selection: greedy) alone and with 1 or 2
// relaxation sweeps, the single pass with the relaxation sweeps
// (relaxation: delta) and without (the old scheme), each also with the normal
// and colour terms off (position only, head only), the single pass and the
// relaxation each followed by surface positions (positions: surface: the
// samples moved off the input points, over the surface), then Poisson disk, voxel
// grid and uniform random, on
//  - a flat patch of i.i.d. points: the radially averaged power spectrum and
//    a picture of the points (how sampling papers show blue noise);
//  - the Lee Perry-Smith head with w = 0.5 on a ball of 5 % of the points (as
//    in the simplification benchmark): a histogram of each sample's
//    nearest-neighbour distance over its region's hexagonal spacing, per
//    region, and each method's time over the voxel grid's in the same run.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "cli_io.h"
#include "commands.h"
#include "facestream/core/plot.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/knn.h"
#include "facestream/geometry/ply.h"
#include "facestream/geometry/scan.h"
#include "facestream/resample/baselines.h"
#include "facestream/resample/resample_config.h"
#include "facestream/resample/simplification_metrics.h"
#include "facestream/resample/spectral_sampler.h"

namespace facestream::cli {

namespace {

struct EvalSamplingOptions {
  std::filesystem::path report = "out/sampling/report.json";
  std::filesystem::path plot = "out/sampling/sampling.png";
  std::filesystem::path config = project_config_dir() / "resample.yaml";
  std::filesystem::path input;  ///< head PLY; empty = sample the scan
  std::filesystem::path scan = project_config_dir() / "scans" / "lee-perry-smith.yaml";
  std::size_t points = 1004000;
  double head_ratio = 0.15;
  std::size_t patch_points = 100000;
  double patch_side_mm = 100.0;
  double patch_ratio = 0.10;
  std::uint64_t patch_seed = 1;
  std::vector<std::string> only;  ///< keep the methods whose name contains one of these (empty = all)
};

/// A sampler under comparison: a name for the legend and the samples (the
/// chosen input points, or new surface points with the start point's
/// attributes, positions: surface).
struct Method {
  std::string name;
  std::function<Surfels(const Surfels&, std::size_t)> select;
  bool position_only = false;  ///< normal and colour terms off (not drawn on the flat patch, where they change nothing)
};

std::vector<Method> methods(const ResampleConfig& config) {
  const auto variant = [&config](SpectralSelection selection, std::uint32_t sweeps, bool position_only,
                                 SpectralPositions positions = SpectralPositions::kInput) {
    SpectralSamplerConfig c = config.spectral;
    c.selection = selection;
    c.positions = positions;
    c.relaxation = sweeps > 0 ? SpectralRelaxation::kDelta : SpectralRelaxation::kNone;
    if (sweeps > 0) c.relaxation_sweeps = sweeps;
    if (position_only) c.sigma_n = 0.0f, c.sigma_c_rgb = 0.0f;
    return c;
  };
  const auto spectral = [](SpectralSamplerConfig c) {
    return [c](const Surfels& cloud, std::size_t count) {
      return sampled_points(cloud, SpectralSampler(c)(cloud, {.count = count}));
    };
  };
  const BaselineConfig b = config.baselines;
  const std::uint32_t sweeps = config.spectral.relaxation_sweeps;
  using enum SpectralSelection;
  std::vector<Method> out;
  // Full kernel, then the same with the normal and colour terms off (the
  // position-only evenness of the issue-26 goals).
  for (const bool position_only : {false, true}) {
    const std::string suffix = position_only ? ", position only" : "";
    out.push_back({fmt::format("spectral + relaxation ({} sweeps) + surface{}", sweeps, suffix),
                   spectral(variant(kThreshold, sweeps, position_only, SpectralPositions::kSurface)), position_only});
    out.push_back({"spectral, single pass + surface" + suffix,
                   spectral(variant(kThreshold, 0, position_only, SpectralPositions::kSurface)), position_only});
    out.push_back({"spectral elimination" + suffix, spectral(variant(kElimination, 0, position_only)), position_only});
    out.push_back({"spectral elimination + 1 sweep" + suffix, spectral(variant(kElimination, 1, position_only)), position_only});
    out.push_back({"spectral elimination + 2 sweeps" + suffix, spectral(variant(kElimination, 2, position_only)), position_only});
    out.push_back({"spectral greedy" + suffix, spectral(variant(kGreedy, 0, position_only)), position_only});
    out.push_back({"spectral greedy + 1 sweep" + suffix, spectral(variant(kGreedy, 1, position_only)), position_only});
    out.push_back({"spectral greedy + 2 sweeps" + suffix, spectral(variant(kGreedy, 2, position_only)), position_only});
    out.push_back({fmt::format("spectral + relaxation ({} sweeps){}", sweeps, suffix),
                   spectral(variant(kThreshold, sweeps, position_only)), position_only});
    out.push_back({"spectral, single pass (old)" + suffix, spectral(variant(kThreshold, 0, position_only)), position_only});
  }
  out.push_back({"Poisson disk", [b](const Surfels& c, std::size_t n) { return c.select(poisson_disk_simplify(c, n, b).indices); }, false});
  out.push_back({"voxel grid", [b](const Surfels& c, std::size_t n) { return c.select(voxel_grid_simplify(c, n, b).indices); }, false});
  out.push_back({"uniform random", [b](const Surfels& c, std::size_t n) { return c.select(uniform_random_simplify(c, n, b).indices); }, false});
  return out;
}

/// `count` i.i.d. uniform points on a `side_m` square at z = 0, normals +z, mid grey.
Surfels flat_patch(std::size_t count, double side_m, std::uint64_t seed) {
  Surfels s;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, side_m);
  s.positions.resize(count);
  for (glm::vec3& p : s.positions) p = glm::vec3(static_cast<float>(u(rng)), static_cast<float>(u(rng)), 0.0f);
  s.normals.assign(count, glm::vec3(0.0f, 0.0f, 1.0f));
  s.colors.assign(count, glm::u8vec3(128, 128, 128));
  return s;
}

/// The head with w = 0.5 on the 5 % of points nearest the point N / 3 (the
/// simplification benchmark's stand-in for a feature region).
void weight_a_ball(Surfels& cloud) {
  const KnnIndex index(cloud.positions);
  std::vector<std::uint32_t> ball(cloud.size() / 20);
  std::vector<float> d2(ball.size());
  index.nearest(cloud.positions[cloud.size() / 3], ball.size(), ball.data(), d2.data());
  cloud.weights.assign(cloud.size(), 1.0f);
  for (const std::uint32_t i : ball) cloud.weights[i] = 0.5f;
}

/// The palette key of a sampler: its name up to any " (...)" (variant_rgb
/// names "spectral + relaxation", not each sweep count).
std::string method_variant(const std::string& title) { return title.substr(0, title.find(" (")); }

/// Each sampler in its palette colour and, by its position, its own dash
/// pattern: the same in every panel, so that one legend panel names them all.
void style_series(std::vector<PlotSeries>& series) {
  for (std::size_t s = 0; s < series.size(); ++s) {
    series[s].variant = method_variant(series[s].title);
    series[s].style_slot = static_cast<int>(s);
    series[s].dash_type = 0;
  }
}

void run_eval_sampling(const EvalSamplingOptions& o, const DataRoot& data) {
  const ResampleConfig config = ResampleConfig::load(o.config);
  std::vector<Method> all = methods(config);
  if (!o.only.empty())
    std::erase_if(all, [&o](const Method& m) {
      return std::none_of(o.only.begin(), o.only.end(), [&m](const std::string& s) { return m.name.find(s) != std::string::npos; });
    });
  nlohmann::json report;
  report["config"] = o.config.string();
  report["evenness_definition"] = "mean nearest-neighbour distance / sqrt(2 A / (sqrt(3) N))";
  std::vector<PlotSpec> panels;

  // Flat patch.
  const double side_m = o.patch_side_mm * 1e-3;
  const Surfels patch = flat_patch(o.patch_points, side_m, o.patch_seed);
  const std::size_t patch_count = std::max<std::size_t>(1, std::llround(o.patch_ratio * static_cast<double>(o.patch_points)));
  const double patch_area = side_m * side_m;
  const double hex_mm = std::sqrt(2.0 * patch_area / (std::sqrt(3.0) * static_cast<double>(patch_count))) * 1e3;
  report["flat_patch"] = {{"input_points", o.patch_points}, {"side_mm", o.patch_side_mm}, {"samples", patch_count},
                          {"hex_spacing_mm", hex_mm}, {"seed", o.patch_seed}};
  PlotSpec spectrum;
  spectrum.title = fmt::format("Flat patch, {} of {} i.i.d. points: radially averaged power spectrum", patch_count,
                               o.patch_points);
  spectrum.x_label = "frequency (cycles / mm)";
  spectrum.y_label = "power (1 = white noise)";
  spectrum.legend = LegendPlace::kNone;  // the legend panel names the samplers
  spectrum.y_range = std::pair{0.0, 2.5};
  const double window_mm = std::min(o.patch_side_mm, 12.0 * hex_mm);  // the picture: a corner of the patch
  const double max_frequency = 3.0 / hex_mm;
  std::vector<PlotSpec> pictures;
  for (const Method& m : all) {
    if (m.position_only) continue;  // the patch is flat and grey: the same samples
    const auto t0 = std::chrono::steady_clock::now();
    const Surfels samples = m.select(patch, patch_count);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const SimplificationMetrics metrics = measure_simplification(patch, samples, {.surface_area_m2 = patch_area});
    const RadialPowerSpectrum p = radial_power_spectrum(samples.positions, max_frequency, 90);
    report["flat_patch"]["methods"][m.name] = {{"evenness", metrics.mean_spacing_rel},
                                               {"min_spacing_rel", metrics.min_spacing_rel},
                                               {"seconds", seconds},
                                               {"frequency_per_mm", p.frequency_per_mm},
                                               {"power", p.power}};
    PlotSeries curve;
    curve.title = m.name;
    curve.x = p.frequency_per_mm;
    curve.y = p.power;
    spectrum.series.push_back(std::move(curve));
    PlotSeries dots;
    dots.title = m.name;
    dots.variant = method_variant(m.name);
    dots.style = PlotStyle::kPoints;
    dots.point_size = 0.45;
    for (const glm::vec3& q : samples.positions)
      if (q.x * 1e3 < window_mm && q.y * 1e3 < window_mm) dots.x.push_back(q.x * 1e3), dots.y.push_back(q.y * 1e3);
    PlotSpec picture;
    picture.title = fmt::format("{}: evenness {:.3f}", m.name, metrics.mean_spacing_rel);
    picture.legend = LegendPlace::kNone;  // one sampler per picture: the title names it
    picture.x_label = "x (mm)";
    picture.y_label = "y (mm)";
    picture.series = {dots};
    picture.equal_axes = true;
    picture.x_range = std::pair{0.0, window_mm};
    picture.y_range = std::pair{0.0, window_mm};
    pictures.push_back(std::move(picture));
    spdlog::info("flat patch, {}: evenness {:.3f} ({:.2f} s)", m.name, metrics.mean_spacing_rel, seconds);
  }
  style_series(spectrum.series);
  panels.push_back(std::move(spectrum));

  // Head.
  ConsoleProgress bar;
  Surfels head;
  if (!o.input.empty()) {
    head = read_ply(o.input);
  } else {
    const ScanConfig scan = ScanConfig::load(o.scan);
    head = sample_scan(scan, data, o.points, scan.seed, bar.callback());
  }
  weight_a_ball(head);
  const double head_area = estimate_surface_area_m2(head);
  const std::size_t head_count = std::max<std::size_t>(1, std::llround(o.head_ratio * static_cast<double>(head.size())));
  std::size_t feature_points = 0;
  for (const float w : head.weights) feature_points += w < 1.0f;
  const char* region_names[2] = {"skin (w = 1)", "feature ball (w = 0.5)"};
  const double region_area[2] = {head_area * static_cast<double>(head.size() - feature_points) / static_cast<double>(head.size()),
                                 head_area * static_cast<double>(feature_points) / static_cast<double>(head.size())};
  report["head"] = {{"input", o.input.empty() ? o.scan.string() : o.input.string()}, {"input_points", head.size()},
                    {"samples", head_count}, {"area_m2", head_area}};
  PlotSpec histogram[2];
  constexpr double kHistMax = 1.5;
  constexpr std::size_t kHistBins = 60;
  for (int r = 0; r < 2; ++r) {
    histogram[r].title = fmt::format("Head, {} of {} points: {}", head_count, head.size(), region_names[r]);
    histogram[r].x_label = "nearest-neighbour distance / region hexagonal spacing (1)";
    histogram[r].y_label = "fraction of the region's samples per 0.025";
    histogram[r].legend = LegendPlace::kNone;
  }
  for (const Method& m : all) {
    const auto t0 = std::chrono::steady_clock::now();
    const Surfels samples = m.select(head, head_count);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const std::vector<float> nn = nearest_neighbour_distances(samples.positions);
    const SimplificationMetrics metrics = measure_simplification(head, samples, {.surface_area_m2 = head_area});
    report["head"]["methods"][m.name] = {{"evenness", metrics.mean_spacing_rel},
                                         {"reference_to_sample_rel", metrics.reference_to_sample_rel},
                                         {"density_ratio", metrics.density_ratio},
                                         {"seconds", seconds}};
    for (int r = 0; r < 2; ++r) {
      std::vector<double> in_region;
      for (std::size_t j = 0; j < samples.size(); ++j)
        if ((samples.weights[j] < 1.0f) == (r == 1)) in_region.push_back(nn[j]);
      const double hex = std::sqrt(2.0 * region_area[r] / (std::sqrt(3.0) * static_cast<double>(std::max<std::size_t>(in_region.size(), 1))));
      std::vector<double> bins(kHistBins, 0.0), centres(kHistBins);
      double mean = 0.0;
      for (const double d : in_region) {
        mean += d / hex;
        const auto b = static_cast<std::size_t>(d / hex / kHistMax * kHistBins);
        if (b < kHistBins) bins[b] += 1.0 / static_cast<double>(in_region.size());
      }
      for (std::size_t b = 0; b < kHistBins; ++b) centres[b] = (static_cast<double>(b) + 0.5) * kHistMax / kHistBins;
      mean /= static_cast<double>(std::max<std::size_t>(in_region.size(), 1));
      report["head"]["methods"][m.name]["regions"][region_names[r]] = {{"samples", in_region.size()}, {"evenness", mean}};
      PlotSeries steps;
      steps.title = fmt::format("{} ({:.3f})", m.name, mean);
      steps.x = centres;
      steps.y = bins;
      steps.style = PlotStyle::kSteps;
      histogram[r].series.push_back(std::move(steps));
    }
    spdlog::info("head, {}: evenness {:.3f}, reference-to-sample {:.4f}, density ratio {:.2f} ({:.2f} s)", m.name,
                 metrics.mean_spacing_rel, metrics.reference_to_sample_rel, metrics.density_ratio, seconds);
  }
  // Time relative to the voxel grid of the same run (issue 26's goal: <= 3x).
  if (report["head"]["methods"].contains("voxel grid")) {
    const double voxel_s = report["head"]["methods"]["voxel grid"]["seconds"].get<double>();
    for (nlohmann::json& m : report["head"]["methods"])
      m["time_vs_voxel"] = voxel_s > 0.0 ? m["seconds"].get<double>() / voxel_s : 0.0;
  }
  for (PlotSpec& h : histogram) {
    h.series.erase(std::remove_if(h.series.begin(), h.series.end(),
                                  [](const PlotSeries& s) { return s.title.find("position only") != std::string::npos; }),
                   h.series.end());
    style_series(h.series);
  }
  // One legend for the three line panels, which cover every corner of their
  // data: each sampler with its evenness in both head regions.
  PlotSpec legend;
  legend.legend_only = true;
  legend.title = "Samplers (head evenness: skin, feature ball)";
  for (const Method& m : all) {
    if (m.position_only) continue;  // not in the line panels either
    const nlohmann::json& regions = report["head"]["methods"][m.name]["regions"];
    PlotSeries entry(fmt::format("{}: {:.3f}, {:.3f}", m.name, regions[region_names[0]]["evenness"].get<double>(),
                                 regions[region_names[1]]["evenness"].get<double>()),
                     {}, {}, PlotStyle::kLines, method_variant(m.name));
    entry.style_slot = static_cast<int>(legend.series.size());
    legend.series.push_back(std::move(entry));
  }
  for (PlotSpec& h : histogram) panels.push_back(std::move(h));
  panels.push_back(std::move(legend));
  for (PlotSpec& p : pictures) panels.push_back(std::move(p));
  write_json_report(o.report, report);
  std::filesystem::create_directories(o.plot.parent_path().empty() ? "." : o.plot.parent_path());
  write_plot_grid_png(panels, 4, 2400, 1200, o.plot);
  spdlog::info("wrote {} and {}", o.report.string(), o.plot.string());
}

}  // namespace

void add_eval_sampling_command(CLI::App& eval, const GlobalOptions& global) {
  auto o = std::make_shared<EvalSamplingOptions>();
  CLI::App* cmd = eval.add_subcommand(
      "sampling", "Evenness of spectral (greedy, relaxed, single pass), Poisson disk, voxel and random sampling");
  cmd->add_option("--report", o->report, "JSON report")->capture_default_str();
  cmd->add_option("--plot", o->plot, "PNG: flat-patch spectrum and points, head histograms per region")
      ->capture_default_str();
  cmd->add_option("--config", o->config, "Resample config")->capture_default_str()->check(CLI::ExistingFile);
  cmd->add_option("--input", o->input, "Head PLY (default: sample the scan config at --points)");
  cmd->add_option("--scan", o->scan, "Scan config used when no --input")->capture_default_str();
  cmd->add_option("--points", o->points, "Points sampled from the scan when no --input")->capture_default_str();
  cmd->add_option("--head-ratio", o->head_ratio, "Kept fraction of the head")->check(CLI::Range(1e-6, 1.0))->capture_default_str();
  cmd->add_option("--patch-points", o->patch_points, "i.i.d. points of the flat patch")
      ->check(CLI::Range(100, 10000000))
      ->capture_default_str();
  cmd->add_option("--patch-side-mm", o->patch_side_mm, "Side of the flat patch, millimetres")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--methods", o->only, "Only the methods whose name contains one of these (default: all)");
  cmd->add_option("--patch-ratio", o->patch_ratio, "Kept fraction of the patch")->check(CLI::Range(1e-6, 1.0))->capture_default_str();
  cmd->callback([o, &global] { run_eval_sampling(*o, global.data_root()); });
}

}  // namespace facestream::cli
