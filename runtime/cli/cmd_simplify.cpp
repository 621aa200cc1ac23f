// `facestream simplify IN.ply --method spectral|uniform|voxel|poisson
//  (--ratio R | --count N) --out OUT.ply --report FILE.json`: point-cloud
// simplification (Kim et al. 2012, section III) or one of its baselines, with
// the quality metrics of issue 4 in a JSON report (metrics, parameters, time,
// peak memory).
#include <sys/resource.h>
#include <time.h>

#include <chrono>
#include <optional>
#include <fstream>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "chain_setup.h"
#include "cli_io.h"
#include "commands.h"
#include "facestream/core/error.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/ply.h"
#include "facestream/resample/baselines.h"
#include "facestream/resample/color_regression.h"
#include "facestream/resample/resample_config.h"
#include "facestream/resample/simplification_metrics.h"
#include "facestream/resample/spectral_sampler.h"

namespace facestream::cli {

namespace {

enum class SimplifyMethod { kSpectral, kUniform, kVoxel, kPoisson };

struct SimplifyOptions {
  std::filesystem::path input;
  std::filesystem::path out;
  std::filesystem::path report;
  std::filesystem::path config;
  std::string method = "spectral";
  double ratio = 0.0;
  std::size_t count = 0;
  bool no_color_regression = false;
  bool feature_adaptive = false;       ///< --feature-adaptive: weights from the paper's chain (issue 6)
  std::filesystem::path aam;           ///< --aam: model for the chain (default: configs/feature-adaptive.yaml)
  std::filesystem::path images;        ///< --images: before/after renders and landmark overlays
};

/// Where the per-point feature weights come from: the input's `weight`
/// property (absent = 1 everywhere), or with `--feature-adaptive` the chain
/// (FeatureAdaptiveLabeller), which sets w = 0.5 on eyes, brows and lips.
void prepare_weights(Surfels& cloud, const SimplifyOptions& /*options*/) {
  if (cloud.has_weights()) {
    std::size_t feature = 0;
    for (const float w : cloud.weights) feature += w < 1.0f;
    spdlog::info("weights from the input: {} of {} points below 1", feature, cloud.size());
  }
}

/// CPU time of the whole process (all threads), seconds: with the wall time
/// it shows how busy both cores were, and it is less affected by other load.
double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

std::size_t peak_rss_bytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<std::size_t>(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

nlohmann::json metrics_json(const SimplificationMetrics& m) {
  auto number = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  return {{"input_points", m.input_points},
          {"output_points", m.output_points},
          {"bbox_diagonal_m", m.bbox_diagonal_m},
          {"surface_area_m2", m.surface_area_m2},
          {"hausdorff_rel", m.hausdorff_rel},
          {"rms_rel", m.rms_rel},
          {"reference_to_sample_rel", m.reference_to_sample_rel},
          {"chamfer_rel", m.chamfer_rel},
          {"delta_e_mean", number(m.delta_e_mean)},
          {"delta_e_p95", number(m.delta_e_p95)},
          {"delta_e_max", number(m.delta_e_max)},
          {"min_spacing_rel", m.min_spacing_rel},
          {"relative_radius", m.relative_radius},
          {"mean_spacing_rel", m.mean_spacing_rel},
          {"density_ratio", number(m.density_ratio)}};
}

nlohmann::json spectral_json(const SpectralSamplerConfig& c) {
  return {{"sigma_p_mm", c.sigma_p_mm},
          {"sigma_n", c.sigma_n},
          {"sigma_c_rgb", c.sigma_c_rgb},
          {"tau", c.tau},
          {"neighbourhood_radius", c.neighbourhood_radius},
          {"max_neighbours", c.max_neighbours},
          {"arithmetic", c.arithmetic == SpectralArithmetic::kDouble ? "double" : "float"},
          {"seed", c.seed},
          {"target_tolerance_rel", c.target_tolerance_rel},
          {"target_max_passes", c.target_max_passes},
          {"top_up_tau_step", c.top_up_tau_step},
          {"oversample_rel", c.oversample_rel},
          {"pilot_min_points", c.pilot_min_points},
          {"pilot_block_stride", c.pilot_block_stride},
          {"relaxation", c.relaxation == SpectralRelaxation::kDelta ? "delta" : "none"},
          {"relaxation_sweeps", c.relaxation_sweeps},
          {"relaxation_step_radius", c.relaxation_step_radius},
          {"relaxation_sharpness", c.relaxation_sharpness},
          {"positions", c.positions == SpectralPositions::kSurface ? "surface" : "input"},
          {"surface_iterations", c.surface_iterations},
          {"surface_incremental_iterations", c.surface_incremental_iterations},
          {"surface_still_sweeps", c.surface_still_sweeps},
          {"surface_still_step_radius", c.surface_still_step_radius},
          {"surface_step", c.surface_step},
          {"surface_momentum", c.surface_momentum},
          {"surface_reach", c.surface_reach},
          {"surface_sharpness", c.surface_sharpness},
          {"surface_fit_radius", c.surface_fit_radius}};
}

/// Evenness of the spectral samples of the same target with the normal and
/// colour terms off (sigma_n = sigma_c = 0): how even the scheme spreads
/// samples where nothing but the feature weights asks for more. A second,
/// timed-apart run; the baselines are position-only already.
double spectral_evenness_position_only(const Surfels& cloud, const SampleTarget& target,
                                       const SpectralSamplerConfig& config, double area_m2) {
  SpectralSamplerConfig position_only = config;
  position_only.sigma_n = 0.0f;
  position_only.sigma_c_rgb = 0.0f;
  const SpectralSampling s = SpectralSampler(position_only)(cloud, target);
  return measure_simplification(cloud, sampled_points(cloud, s), {.surface_area_m2 = area_m2}).mean_spacing_rel;
}

void run_simplify(const SimplifyOptions& opt) {
  const ResampleConfig config = ResampleConfig::load(opt.config);
  SimplifyMethod method = SimplifyMethod::kSpectral;
  if (opt.method == "uniform") method = SimplifyMethod::kUniform;
  else if (opt.method == "voxel") method = SimplifyMethod::kVoxel;
  else if (opt.method == "poisson") method = SimplifyMethod::kPoisson;

  const auto t_read = std::chrono::steady_clock::now();
  Surfels cloud = read_ply(opt.input);
  std::optional<FeatureAdaptiveLabeller> chain;
  nlohmann::json labelling;
  if (opt.feature_adaptive) {
    if (method != SimplifyMethod::kSpectral) fail(ErrorCode::kInput, "--feature-adaptive needs --method spectral");
    ChainPaths paths = default_chain_paths();
    paths.aam_model = opt.aam;
    paths.resample_config = opt.config;
    chain.emplace(paths, opt.images);
    labelling = chain->label(cloud, opt.input.string());
  }
  prepare_weights(cloud, opt);
  spdlog::info("read {} points from {} in {:.2f} s", cloud.size(), opt.input.string(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t_read).count());
  const SampleTarget target{.count = opt.count, .ratio = opt.ratio};
  const std::size_t wanted = target.resolve(cloud.size());
  if (wanted == 0 || wanted > cloud.size())
    fail(ErrorCode::kInput, "{}: target of {} points is outside [1, {}] (the input size)", opt.input.string(), wanted,
         cloud.size());

  nlohmann::json report;
  report["input"] = opt.input.string();
  report["output"] = opt.out.string();
  report["method"] = opt.feature_adaptive ? "spectral_feature_adaptive" : opt.method;
  if (opt.feature_adaptive) report["labelling"] = labelling;
  report["config"] = opt.config.string();
  report["target"] = {{"count", wanted}, {"ratio", static_cast<double>(wanted) / static_cast<double>(cloud.size())}};
  nlohmann::json params;
  ConsoleProgress bar;
  Surfels out;
  double simplify_s = 0.0;
  const double cpu_simplify0 = process_cpu_seconds();
  switch (method) {
    case SimplifyMethod::kSpectral: {
      const SpectralSampling s = SpectralSampler(config.spectral)(cloud, target, bar.callback());
      out = sampled_points(cloud, s);
      simplify_s = s.seconds;
      params = spectral_json(config.spectral);
      params["sigma_p_mm_found"] = s.sigma_p_mm;
      params["threshold_passes"] = s.threshold_passes;
      params["threshold_count"] = s.threshold_count;
      params["topped_up"] = s.topped_up;
      params["trimmed"] = s.trimmed;
      for (const SpectralPhase& p : s.phases)
        report["phases"].push_back({{"name", p.name},
                                    {"wall_s", p.seconds},
                                    {"cpu_s", p.cpu_seconds},
                                    {"sigma_p_mm", p.sigma_p_mm},
                                    {"samples", p.samples},
                                    {"evaluations", p.evaluations},
                                    {"hard_rejections", p.hard_rejections},
                                    {"gathered", p.gathered},
                                    {"solved_rows", p.solved_rows},
                                    {"resolves", p.resolves}});
      break;
    }
    case SimplifyMethod::kUniform:
    case SimplifyMethod::kVoxel:
    case SimplifyMethod::kPoisson: {
      const BaselineSampling b = method == SimplifyMethod::kUniform ? uniform_random_simplify(cloud, wanted, config.baselines)
                                 : method == SimplifyMethod::kVoxel ? voxel_grid_simplify(cloud, wanted, config.baselines)
                                                                    : poisson_disk_simplify(cloud, wanted, config.baselines);
      out = cloud.select(b.indices);
      simplify_s = b.seconds;
      params = {{"seed", config.baselines.seed},
                {"target_tolerance_rel", config.baselines.target_tolerance_rel},
                {"max_search_passes", config.baselines.max_search_passes},
                {"parameter_mm", b.parameter_mm},
                {"search_passes", b.search_passes},
                {"adjusted", b.adjusted}};
      break;
    }
  }
  const double simplify_cpu_s = process_cpu_seconds() - cpu_simplify0;
  spdlog::info("{}: {} -> {} points in {:.3f} s", opt.method, cloud.size(), out.size(), simplify_s);
  double color_s = 0.0, color_cpu_s = 0.0;
  if (method == SimplifyMethod::kSpectral && cloud.has_colors() && !opt.no_color_regression) {
    const KernelBandwidths kernel{params["sigma_p_mm_found"].get<float>(), config.spectral.sigma_n,
                                  config.spectral.sigma_c_rgb};
    const double cpu0 = process_cpu_seconds();
    // eq. 5 at the samples' own positions, normals and weights: the same
    // colours as at their input points where they are input points, and the
    // right ones where positions: surface moved them.
    const ColorRegression colors = regress_colors(cloud, out, kernel, config.color_regression, bar.callback());
    color_cpu_s = process_cpu_seconds() - cpu0;
    out.colors = to_srgb8(colors.colors);
    color_s = colors.seconds;
    params["color_regression"] = {{"radius", config.color_regression.radius},
                                  {"tolerance_rgb", config.color_regression.tolerance_rgb},
                                  {"max_iterations", config.color_regression.max_iterations},
                                  {"mean_iterations", colors.mean_iterations},
                                  {"not_converged", colors.not_converged}};
    spdlog::info("colour regression (eq. 5): {:.2f} steps per sample, {:.3f} s", colors.mean_iterations, color_s);
  }
  report["parameters"] = params;
  report["time_s"] = {{"simplify", simplify_s}, {"color_regression", color_s}};
  report["cpu_s"] = {{"simplify", simplify_cpu_s}, {"color_regression", color_cpu_s}};
  // Peak RSS of the simplification itself, before the metrics build their
  // kNN trees over the whole input.
  const std::size_t rss = peak_rss_bytes();
  const auto t_metrics = std::chrono::steady_clock::now();
  const SimplificationMetrics metrics = measure_simplification(cloud, out);
  report["time_s"]["metrics"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_metrics).count();
  report["metrics"] = metrics_json(metrics);
  // Evenness (README, "Evenness"): mean nearest-neighbour distance over the
  // hexagonal spacing sqrt(2 A / (sqrt(3) N)) of as many points on the area.
  report["metrics"]["evenness"] = metrics.mean_spacing_rel;
  report["metrics"]["evenness_position_only"] =
      method == SimplifyMethod::kSpectral
          ? spectral_evenness_position_only(cloud, target, config.spectral, metrics.surface_area_m2)
          : metrics.mean_spacing_rel;
  report["memory"] = {{"peak_rss_bytes_before_metrics", rss},
                      {"bytes_per_input_point", static_cast<double>(rss) / static_cast<double>(cloud.size())},
                      {"peak_rss_bytes_total", peak_rss_bytes()}};
  spdlog::info("hausdorff {:.4g}, rms {:.4g}, chamfer {:.4g} (of the diagonal); dE mean {:.2f}; min spacing {:.3f}; "
               "evenness {:.3f}",
               metrics.hausdorff_rel, metrics.rms_rel, metrics.chamfer_rel, metrics.delta_e_mean,
               metrics.min_spacing_rel, metrics.mean_spacing_rel);

  PlyWriteOptions write;
  write.comment = fmt::format("facestream simplify --method {} ({} of {} points)", opt.method, out.size(), cloud.size());
  write_ply(opt.out, out, write);
  if (chain) chain->write_after_images(out);
  if (!opt.report.empty()) {
    write_json_report(opt.report, report);
    spdlog::info("wrote {} and {}", opt.out.string(), opt.report.string());
  }
}

}  // namespace

void add_simplify_command(CLI::App& app, const GlobalOptions& /*global*/) {
  auto opt = std::make_shared<SimplifyOptions>();
  opt->config = project_config_dir() / "resample.yaml";
  CLI::App* cmd = app.add_subcommand("simplify", "Simplify a point cloud (spectral sampling or a baseline) with metrics");
  cmd->add_option("input", opt->input, "Input PLY")->required()->check(CLI::ExistingFile);
  cmd->add_option("--method", opt->method, "spectral, uniform, voxel or poisson")
      ->check(CLI::IsMember({"spectral", "uniform", "voxel", "poisson"}))
      ->capture_default_str();
  auto* ratio = cmd->add_option("--ratio", opt->ratio, "Fraction of the input to keep, in (0, 1]")
                    ->check(CLI::Range(1e-9, 1.0));
  auto* count = cmd->add_option("--count", opt->count, "Number of points to keep")->check(CLI::PositiveNumber);
  ratio->excludes(count);
  count->excludes(ratio);
  cmd->add_option("--out", opt->out, "Output PLY")->required();
  cmd->add_option("--report", opt->report, "JSON report: metrics, parameters, time, memory");
  cmd->add_option("--config", opt->config, "Resample config")->capture_default_str()->check(CLI::ExistingFile);
  cmd->add_flag("--no-color-regression", opt->no_color_regression,
                "Spectral: keep the input colours instead of eq. 5's regressed ones");
  cmd->add_flag("--feature-adaptive", opt->feature_adaptive,
                "Weights from the paper's chain: render, Viola-Jones + DoG AAM, w = 0.5 on eyes, brows, lips");
  cmd->add_option("--aam", opt->aam, "AAM model for --feature-adaptive (default: chain.aam_model)");
  cmd->add_option("--images", opt->images, "With --feature-adaptive: directory for before/after renders and overlays");
  cmd->callback([opt] {
    if (opt->ratio <= 0.0 && opt->count == 0) throw CLI::RequiredError("--ratio or --count");
    run_simplify(*opt);
  });
}

}  // namespace facestream::cli
