// The feature-adaptive path of `facestream simplify` (issue 6), and
// `facestream eval simplification` (the paper's Fig. 4 measured).
#include <chrono>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "chain_setup.h"
#include "cli_io.h"
#include "commands.h"
#include "facestream/core/error.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/ply.h"
#include "facestream/geometry/scan.h"
#include "facestream/runtime/simplification_eval.h"

namespace facestream::cli {

namespace {

nlohmann::json labelling_json(const FeatureLabelling& l) {
  nlohmann::json j;
  for (std::size_t i = 0; i < l.stats.points_per_label.size(); ++i)
    j["points"][std::string(to_string(static_cast<FeatureLabel>(i)))] = l.stats.points_per_label[i];
  j["seen"] = l.stats.seen;
  j["inherited"] = l.stats.inherited;
  j["propagation_radius_m"] = l.stats.propagation_radius_m;
  for (const ChainViewResult& v : l.views)
    j["views"][v.camera.id] = {{"face_found", v.face_found},
                               {"fit_used", v.used},
                               {"fit_confidence", v.fit.confidence},
                               {"fit_residual_rms", v.fit.residual_rms},
                               {"fit_iterations", v.fit.iterations}};
  j["time_s"] = {{"render", l.seconds_render}, {"fit", l.seconds_fit}, {"label", l.seconds_label}};
  return j;
}

}  // namespace

FeatureAdaptiveLabeller::FeatureAdaptiveLabeller(const ChainPaths& paths, std::filesystem::path images_dir)
    : setup_(make_chain_setup(paths)), images_(std::move(images_dir)) {}

nlohmann::json FeatureAdaptiveLabeller::label(Surfels& cloud, const std::string& input_name) {
  if (!cloud.has_colors() || !cloud.has_normals())
    fail(ErrorCode::kInput, "{}: the feature-adaptive chain needs colours and normals (red green blue, nx ny nz)",
         input_name);
  ConsoleProgress bar;
  FeatureLabelling labelling =
      label_features(cloud, setup_.chain, *setup_.renderer, *setup_.fitter, *setup_.detector, bar.callback());
  for (const ChainViewResult& v : labelling.views) {
    spdlog::info("view {}: {}", v.camera.id,
                 !v.face_found ? "no face" : v.used ? fmt::format("fit used (confidence {:.2f})", v.fit.confidence)
                                                    : fmt::format("fit rejected (confidence {:.2f})", v.fit.confidence));
    cameras_.push_back(v.camera);
    if (!images_.empty()) {
      write_image(images_ / ("before_" + v.camera.id + ".png"), v.rendered_bgr);
      write_image(images_ / ("landmarks_" + v.camera.id + ".png"), draw_view_overlay(v));
    }
  }
  spdlog::info("labels: eyes {}, brows {}, lips {}, skin {}, none {} ({} unseen points inherited a label)",
               labelling.stats.points_per_label[2], labelling.stats.points_per_label[3],
               labelling.stats.points_per_label[4], labelling.stats.points_per_label[1],
               labelling.stats.points_per_label[0], labelling.stats.inherited);
  cloud = std::move(labelling.cloud);
  return labelling_json(labelling);
}

void FeatureAdaptiveLabeller::write_after_images(const Surfels& simplified) {
  if (images_.empty()) return;
  Surfels drawn = simplified;
  drawn.radii.clear();  // eq. 6 radii for the simplified density
  setup_.renderer->upload(drawn);
  for (const PinholeCamera& camera : cameras_)
    write_image(images_ / ("after_" + camera.id + ".png"), render_bgr(*setup_.renderer, camera, setup_.chain.render_method));
  spdlog::info("wrote before/after renders and landmark overlays to {}", images_.string());
}

void add_eval_command(CLI::App& app, const GlobalOptions& global) {
  CLI::App* eval = app.add_subcommand("eval", "Evaluations that reproduce the paper's figures");
  eval->require_subcommand(1);
  add_eval_sampling_command(*eval, global);
  add_eval_illumination_command(*eval, global);
  struct Options {
    std::filesystem::path input;
    std::size_t points = 1004000;
    std::filesystem::path scan = project_config_dir() / "scans" / "lee-perry-smith.yaml";
    std::vector<double> ratios{0.15, 0.10};
    std::filesystem::path report = "out/fig4/report.json";
    std::filesystem::path panel = "out/fig4/panel.png";
    std::filesystem::path aam;
    std::filesystem::path resample_config;  ///< empty = configs/resample.yaml
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = eval->add_subcommand(
      "simplification", "Fig. 4: original vs uniform vs feature-adaptive renders, PSNR/SSIM in feature regions");
  cmd->add_option("--input", o->input, "Input PLY (default: sample the scan config at --points)");
  cmd->add_option("--points", o->points, "Points sampled from the scan when no --input")->capture_default_str();
  cmd->add_option("--scan", o->scan, "Scan config used when no --input")->capture_default_str();
  cmd->add_option("--ratios", o->ratios, "Kept fractions (0.15 0.10 = the paper's 85 % and 90 %)")->capture_default_str();
  cmd->add_option("--report", o->report, "JSON report")->capture_default_str();
  cmd->add_option("--panel", o->panel, "Side-by-side panel PNG")->capture_default_str();
  cmd->add_option("--aam", o->aam, "AAM model (default: chain.aam_model of configs/feature-adaptive.yaml)");
  cmd->add_option("--resample-config", o->resample_config, "Resample config (default: configs/resample.yaml)")
      ->check(CLI::ExistingFile);
  cmd->callback([o, &global] {
    ChainPaths paths = default_chain_paths();
    paths.aam_model = o->aam;
    if (!o->resample_config.empty()) paths.resample_config = o->resample_config;
    ChainSetup s = make_chain_setup(paths);
    ConsoleProgress bar;
    Surfels cloud;
    if (!o->input.empty()) {
      cloud = read_ply(o->input);
    } else {
      const ScanConfig scan = ScanConfig::load(o->scan);
      cloud = sample_scan(scan, global.data_root(), o->points, scan.seed, bar.callback());
    }
    SimplificationEvalOptions options;
    options.ratios = o->ratios;
    const auto t0 = std::chrono::steady_clock::now();
    SimplificationEvalResult r =
        evaluate_simplification(cloud, s.chain, s.resample, *s.renderer, *s.fitter, *s.detector, options, bar.callback());
    r.report["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    r.report["input"] = o->input.empty() ? o->scan.string() : o->input.string();
    r.report["gl_renderer"] = s.context->info().gl_renderer;
    write_json_report(o->report, r.report);
    write_image(o->panel, r.panel_bgr);
    for (const auto& [ratio, rj] : r.report["ratios"].items())
      for (const char* region : {"features", "eyes", "brows", "lips", "face"})
        if (rj["feature_adaptive_minus_uniform_db"].contains(region))
          spdlog::info("kept {}: {} PSNR feature-adaptive {:.2f} dB, uniform {:.2f} dB (difference {:+.2f} dB)", ratio,
                       region, rj["methods"]["feature_adaptive"]["mean"][region]["psnr_db"].get<double>(),
                       rj["methods"]["uniform"]["mean"][region]["psnr_db"].get<double>(),
                       rj["feature_adaptive_minus_uniform_db"][region].get<double>());
    spdlog::info("wrote {} and {}", o->report.string(), o->panel.string());
  });
}

}  // namespace facestream::cli
