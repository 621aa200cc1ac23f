// `facestream eval illumination --report F.json --plot F.png` (issue 25): the
// hard-light benchmark. Renders the virtual rig's still faces under one
// directional light at a time (configs/eval-illumination.yaml,
// `illumination.benchmark`), trains every feature variant of the AAM on the
// IMM persons that colour none of the benchmark faces (configs/aam.yaml for
// the AAM, aam.eval.train_types for the photos), and, as the live tracker's
// model is, 68-point AAMs on the rig's own renders whose faces exclude the
// benchmark's (`illumination.render_trained`, rows `<variant>_rig68`), and
// reports how far each variant's fit moves with the light (stages/aam
// illumination_eval.h).
#include <algorithm>
#include <chrono>
#include <fstream>
#include <optional>
#include <set>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "cli_io.h"
#include "commands.h"
#include "facestream/aam/aam_settings.h"
#include "facestream/aam/aam_training.h"
#include "facestream/aam/illumination_eval.h"
#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"
#include "facestream/core/error.h"
#include "facestream/core/progress.h"
#include "facestream/replay/aam_training_renders.h"
#include "facestream/replay/illumination_benchmark.h"

namespace facestream::cli {

namespace {

struct Options {
  std::filesystem::path report = "out/illumination/report.json";
  std::filesystem::path plot = "out/illumination/heatmap.png";
  std::filesystem::path config = project_config_dir() / "eval-illumination.yaml";
  std::filesystem::path aam_config = project_config_dir() / "aam.yaml";
  std::filesystem::path images;       ///< where to write the stills, empty = nowhere
  std::filesystem::path from_images;  ///< read the stills written by --images instead of rendering
  std::filesystem::path renders;      ///< overrides illumination.render_trained.renders_dir
  std::filesystem::path renders_config;  ///< overrides illumination.render_trained.renders_config
};

/// `illumination.render_trained`: 68-point AAMs trained as the live
/// tracker's is (README "Tracking a turning head"), on the virtual rig's
/// renders, one per feature variant, reported as `<variant>_rig68`.
struct RenderTrainedConfig {
  /// renders_config: the training-render settings (aam_training_renders.h),
  /// relative to the benchmark config's directory; its split must hold the
  /// benchmark's faces out (require_split_excludes_benchmark_faces).
  std::filesystem::path renders_config = "aam-training-renders-hard-light.yaml";
  /// renders_dir: where the renders are; rendered there when it has no
  /// renders.csv, reused (and checked against the benchmark faces) otherwise.
  std::filesystem::path renders_dir = "out/illumination/renders-hard-light";
  std::vector<std::string> variants;     ///< variants: feature variants; empty = no render-trained rows
  double shape_retained_variance = 0.998;  ///< shape_retained_variance: as `aam train --shape-retained-variance`, (0, 1]

  static RenderTrainedConfig from_config(const ConfigNode& node, const std::filesystem::path& config_file) {
    RenderTrainedConfig c;
    node.read("renders_config", c.renders_config);
    node.read("renders_dir", c.renders_dir);
    node.read("variants", c.variants);
    node.read("shape_retained_variance", c.shape_retained_variance);
    for (const auto& v : c.variants) {
      try {
        (void)parse_feature_variant(v);
      } catch (const Error& err) {
        node.fail("variants", err.message());
      }
    }
    if (!(c.shape_retained_variance > 0 && c.shape_retained_variance <= 1))
      node.fail("shape_retained_variance", fmt::format("must be in (0, 1], got {}", c.shape_retained_variance));
    if (c.renders_config.is_relative()) c.renders_config = config_file.parent_path() / c.renders_config;
    return c;
  }
};

/// The render-trained models: the renders (made when absent, checked against
/// the benchmark faces either way) and one 68-point AAM per variant.
/// `renders` is rt.renders_config as loaded and checked by the caller
/// (before any other work, so a leaking split fails at once).
std::vector<IlluminationModel> render_trained_models(const RenderTrainedConfig& rt, const AamRenderConfig& renders,
                                                     const IlluminationBenchmarkConfig& bench, const AamSettings& aam,
                                                     FaceDetector& detector, const DataRoot& data, nlohmann::json& about) {
  std::vector<IlluminationModel> models;
  if (rt.variants.empty()) return models;
  if (!std::filesystem::exists(rt.renders_dir / "renders.csv")) {
    if (std::filesystem::exists(rt.renders_dir) && !std::filesystem::is_empty(rt.renders_dir))
      fail(ErrorCode::kIo, "'{}' holds files but no renders.csv: not a finished render; remove it", rt.renders_dir.string());
    ConsoleProgress bar;
    spdlog::info("rendering {} training images ({}) into {}", renders.count, rt.renders_config.string(), rt.renders_dir.string());
    const AamRenderReport r = render_aam_training_set(renders, rt.renders_dir, data, bar.callback());
    spdlog::info("rendered {} images of {} faces in {:.0f} s", r.images, r.faces, r.face_seconds + r.render_seconds);
  }
  const std::vector<std::string> rendered = require_renders_exclude_benchmark_faces(bench, rt.renders_dir);
  std::vector<AamTrainingSample> train;
  for (const std::string& name : rendered) {
    const auto image = rt.renders_dir / name;
    train.push_back(load_training_sample(image, std::filesystem::path(image).replace_extension(".pts"), detector));
  }
  for (const std::string& name : rt.variants) {
    AamTrainingConfig tc = aam.training;
    tc.variant = parse_feature_variant(name);
    tc.shape.retained_variance = rt.shape_retained_variance;
    ConsoleProgress bar;
    spdlog::info("training {} (68 points) on {} renders from {}", name, train.size(), rt.renders_dir.string());
    AamModel model = train_aam(train, tc, bar.callback());
    if (model.box_init.samples == 0)
      fail(ErrorCode::kDetection, "'{}': no render had a face detection matching its landmarks", rt.renders_dir.string());
    models.push_back({name + "_rig68", std::make_shared<const AamModel>(std::move(model))});
  }
  about = {{"renders_config", rt.renders_config.string()},
           {"renders_dir", rt.renders_dir.string()},
           {"renders", rendered.size()},
           {"variants", rt.variants},
           {"shape_retained_variance", rt.shape_retained_variance},
           {"train_identities", renders.split.train_identities},
           {"train_imm_persons", renders.split.train_imm_persons},
           {"hard_light_fraction", renders.lighting.hard.fraction}};
  return models;
}

constexpr const char* kStillsIndex = "stills.json";  // beside the PNGs: what each one shows, with its ground truth

/// The stills and their index written by `--images`, read back (no GL needed).
std::vector<IlluminationImage> read_stills(const std::filesystem::path& dir) {
  const std::filesystem::path index = dir / kStillsIndex;
  std::ifstream in(index);
  if (!in) fail(ErrorCode::kIo, "cannot read '{}' (write it with `eval illumination --images {}`)", index.string(), dir.string());
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    fail(ErrorCode::kFormat, "'{}': {}", index.string(), e.what());
  }
  std::vector<IlluminationImage> out;
  for (const auto& s : j.at("stills")) {
    IlluminationImage im;
    im.face = s.at("face");
    im.view = s.at("view");
    im.view_yaw_deg = s.at("view_yaw_deg");
    im.azimuth_deg = s.at("azimuth_deg");
    im.elevation_deg = s.at("elevation_deg");
    im.reference = s.at("reference");
    const auto file = dir / s.at("file").get<std::string>();
    // Colour, then the same conversion as a rendered still: imread's own
    // grey conversion rounds differently, and the detector notices.
    const cv::Mat colour = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (colour.empty()) fail(ErrorCode::kData, "cannot decode still '{}' listed in '{}'", file.string(), index.string());
    cv::cvtColor(colour, im.gray, cv::COLOR_BGR2GRAY);
    for (const auto& p : s.at("landmarks_px")) im.truth.x.push_back(p.at(0)), im.truth.y.push_back(p.at(1));
    im.visible = s.at("visible").get<std::vector<std::uint8_t>>();
    out.push_back(std::move(im));
  }
  return out;
}

void run(const Options& o, const DataRoot& data) {
  const ConfigNode root = ConfigNode::load_file(o.config);
  const ConfigNode ill = root.child("illumination");
  const IlluminationBenchmarkConfig bench = IlluminationBenchmarkConfig::from_config(ill.child("benchmark"));
  const IlluminationEvalConfig eval = IlluminationEvalConfig::from_config(ill.child("eval"));
  RenderTrainedConfig render_trained;
  if (const auto rt = ill.optional_child("render_trained")) render_trained = RenderTrainedConfig::from_config(*rt, o.config);
  if (!o.renders.empty()) render_trained.renders_dir = o.renders;
  if (!o.renders_config.empty()) render_trained.renders_config = o.renders_config;
  root.reject_unknown_keys();
  if (eval.variants.empty() && render_trained.variants.empty())
    fail(ErrorCode::kConfig, "{}: illumination.eval.variants and illumination.render_trained.variants are both empty: nothing to compare",
         o.config.string());
  std::optional<AamRenderConfig> renders;  // the render-trained rows' training set: never a benchmark face
  if (!render_trained.variants.empty()) {
    renders = AamRenderConfig::load(render_trained.renders_config);
    require_split_excludes_benchmark_faces(bench, *renders, render_trained.renders_config.string());
  }
  const AamSettings aam = AamSettings::load(o.aam_config);
  const std::filesystem::path imm = require_dataset(data, "imm");
  cv::setNumThreads(1);  // the single-core fit and detection costs the report quotes
  const auto t0 = std::chrono::steady_clock::now();

  // Training set: every IMM photo of aam.eval.train_types whose person
  // colours no benchmark face, so no model has seen a benchmark face's skin.
  std::set<int> held_out;
  for (const auto& f : bench.faces) held_out.insert(benchmark_face_imm_person(f));
  FaceDetector detector(aam.detect);
  std::vector<AamTrainingSample> train;
  for (const ImmSample& s : list_imm(imm)) {
    if (eval.variants.empty()) break;
    if (held_out.count(s.subject)) continue;
    if (std::find(aam.eval.train_types.begin(), aam.eval.train_types.end(), s.type) == aam.eval.train_types.end()) continue;
    train.push_back(load_training_sample(s.image, s.annotation, detector));
  }
  std::vector<IlluminationModel> models;
  for (const std::string& name : eval.variants) {
    AamTrainingConfig tc = aam.training;
    tc.variant = parse_feature_variant(name);
    ConsoleProgress bar;
    spdlog::info("training {} on {} IMM photos (persons {} held out)", name, train.size(), fmt::join(held_out, ", "));
    models.push_back({name, std::make_shared<const AamModel>(train_aam(train, tc, bar.callback()))});
  }
  nlohmann::json render_trained_about;
  if (renders)
    for (IlluminationModel& m : render_trained_models(render_trained, *renders, bench, aam, detector, data, render_trained_about))
      models.push_back(std::move(m));

  std::vector<IlluminationImage> images;
  nlohmann::json stills_index;
  if (!o.from_images.empty()) {
    images = read_stills(o.from_images);
  } else {
    ConsoleProgress bar;
    if (!o.images.empty()) std::filesystem::create_directories(o.images);
    render_illumination_benchmark(
        bench, data,
        [&](IlluminationStill&& s) {
          IlluminationImage im;
          im.face = s.face;
          im.view = s.view;
          im.view_yaw_deg = s.view_yaw_deg;
          im.azimuth_deg = s.azimuth_deg;
          im.elevation_deg = s.elevation_deg;
          im.reference = s.reference;
          cv::cvtColor(s.image, im.gray, cv::COLOR_BGR2GRAY);
          for (std::size_t p = 0; p < s.landmarks_px.size(); ++p)
            im.truth.x.push_back(static_cast<float>(s.landmarks_px[p].x)), im.truth.y.push_back(static_cast<float>(s.landmarks_px[p].y));
          im.visible = s.landmarks_visible;
          if (!o.images.empty()) {
            const std::string file = s.reference ? fmt::format("face{}_view{}_reference.png", s.face, s.view)
                                                 : fmt::format("face{}_view{}_az{:+06.1f}_el{:+05.1f}.png", s.face, s.view,
                                                               s.azimuth_deg, s.elevation_deg);
            write_image(o.images / file, s.image);
            nlohmann::json points = nlohmann::json::array();
            for (const auto& p : s.landmarks_px) points.push_back({p.x, p.y});
            stills_index["stills"].push_back({{"file", file}, {"face", s.face}, {"view", s.view},
                                              {"view_yaw_deg", s.view_yaw_deg}, {"azimuth_deg", s.azimuth_deg},
                                              {"elevation_deg", s.elevation_deg}, {"reference", s.reference},
                                              {"landmarks_px", points}, {"visible", s.landmarks_visible}});
          }
          images.push_back(std::move(im));
        },
        bar.callback());
    if (!o.images.empty()) write_json_report(o.images / kStillsIndex, stills_index);
  }
  spdlog::info("{} stills {}", images.size(), o.from_images.empty() ? "rendered" : "read from " + o.from_images.string());
  IlluminationReport result;
  {
    ConsoleProgress bar;
    result = evaluate_illumination(images, models, aam.fit, detector, eval, bar.callback());
  }

  nlohmann::json extra;
  extra["benchmark"] = {{"config", o.config.string()},
                        {"seed", bench.seed},
                        {"azimuths_deg", bench.azimuths_deg},
                        {"elevations_deg", bench.elevations_deg},
                        {"ambient", bench.ambient},
                        {"light_intensity", bench.light_intensity},
                        {"views", bench.view_count},
                        {"view_span_deg", bench.view_span_deg},
                        {"images", images.size()}};
  for (const auto& f : bench.faces)
    extra["benchmark"]["faces"].push_back({{"ict_identity", f.ict_identity}, {"identity_weight", f.identity_weight}, {"imm_image", f.imm_image}});
  extra["training"] = {{"imm_photos", train.size()}, {"held_out_persons", held_out}, {"train_types", aam.eval.train_types}};
  if (!render_trained_about.is_null()) extra["render_trained"] = render_trained_about;
  extra["detector"] = {{"cascade_path", aam.detect.cascade_path.string()}};
  extra["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (o.report.has_parent_path()) std::filesystem::create_directories(o.report.parent_path());
  {
    std::ofstream out(o.report);
    out << illumination_report_json(result, extra.dump()) << "\n";
    if (!out) fail(ErrorCode::kIo, "cannot write report '{}'", o.report.string());
  }
  if (o.plot.has_parent_path()) std::filesystem::create_directories(o.plot.parent_path());
  write_illumination_heatmaps(result, o.plot);
  spdlog::info("{} grid images of {} face-view pairs ({} without a reference detection); detector CPU per image "
               "{:.1f} ms median, {:.1f} ms p90, {:.1f} ms max",
               result.grid_images, result.pairs, result.pairs_without_start_box, result.detect_cpu_ms_median,
               result.detect_cpu_ms_p90, result.detect_cpu_ms_max);
  for (const auto& v : result.variants)
    spdlog::info("{:<10} NME {:.4f}  to frontal fit {:.4f}  within {:.2f}: {:.1f} %  detected {:.1f} %  reference NME {:.4f}  "
                 "tracked fit {:.2f} ms CPU",
                 v.name, v.overall.median_nme, v.overall.median_nme_to_frontal_fit, eval.close_nme,
                 100.0 * v.overall.fraction_close, 100.0 * v.overall.detected_fraction, v.reference_median_nme,
                 v.tracked_fit_cpu_ms_median);
  spdlog::info("wrote {} and {}", o.report.string(), o.plot.string());
}

}  // namespace

void add_eval_illumination_command(CLI::App& eval, const GlobalOptions& global) {
  auto o = std::make_shared<Options>();
  CLI::App* cmd = eval.add_subcommand("illumination",
                                      "Hard-light benchmark: AAM variants and the detector under one directional light");
  cmd->add_option("--report", o->report, "JSON report")->capture_default_str();
  cmd->add_option("--plot", o->plot, "Heat maps (PNG) of the error against light azimuth and elevation")->capture_default_str();
  cmd->add_option("--config", o->config, "Benchmark and evaluation settings")->capture_default_str();
  cmd->add_option("--aam-config", o->aam_config, "AAM and detector settings")->capture_default_str();
  cmd->add_option("--images", o->images, "Also write every still as a PNG into this directory, with stills.json (its ground truth)");
  cmd->add_option("--from-images", o->from_images,
                  "Evaluate the stills a run with --images wrote (no rendering; the benchmark block is not used)");
  cmd->add_option("--renders", o->renders,
                  "Training renders of the 68-point rows (default: illumination.render_trained.renders_dir); rendered there if "
                  "it has no renders.csv");
  cmd->add_option("--renders-config", o->renders_config,
                  "Training-render settings of the 68-point rows (default: illumination.render_trained.renders_config)");
  cmd->callback([o, &global] { run(*o, global.data_root()); });
}

}  // namespace facestream::cli
