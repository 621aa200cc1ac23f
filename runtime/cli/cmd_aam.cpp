// `facestream aam train|fit|eval`: the AAM stage from the command line
// (configs/aam.yaml; stages/aam, stages/detect).
//
//   facestream aam train --variant dog [--images LIST_OR_DIR] --out MODEL
//   facestream aam fit --model MODEL IMAGE... --out DIR [--overlay]
//   facestream aam eval --report out/aam/report.json --plot out/aam/ced.png [--monocular-config F.yaml]
//   facestream aam render-training configs/aam-training-renders.yaml --out DIR
#include <algorithm>
#include <chrono>
#include <fstream>
#include <memory>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "commands.h"
#include "facestream/aam/aam_eval.h"
#include "facestream/aam/aam_settings.h"
#include "facestream/aam/aam_tracker.h"
#include "facestream/aam/aam_training.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "facestream/aam/landmarks.h"
#include "facestream/core/config.h"
#include "facestream/core/error.h"
#include "facestream/core/progress.h"
#include "facestream/detect/face_detector.h"
#include "facestream/avatar/deformable_face.h"
#include "facestream/avatar/face_model_config.h"
#include "facestream/replay/aam_training_renders.h"
#include "facestream/track/monocular_face_fitter.h"

namespace facestream::cli {

namespace {

using Clock = std::chrono::steady_clock;

bool is_image(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".jpg" || ext == ".jpeg" || ext == ".png" || ext == ".bmp";
}

// The annotation beside an image: same stem, .pts preferred over .asf.
std::filesystem::path annotation_for(const std::filesystem::path& image) {
  for (const char* ext : {".pts", ".asf"}) {
    std::filesystem::path a = image;
    a.replace_extension(ext);
    if (std::filesystem::exists(a)) return a;
  }
  fail(ErrorCode::kData, "training image '{}' has no annotation (.pts or .asf with the same name)", image.string());
}

// Training images: an IMM directory (types aam.eval.train_types), any other
// directory (every image with an annotation beside it), or a text file with
// one image path per line (relative paths from the list's directory).
std::vector<std::filesystem::path> training_images(const std::filesystem::path& source, const AamEvalConfig& eval) {
  std::vector<std::filesystem::path> images;
  if (std::filesystem::is_directory(source)) {
    bool imm = false;
    try {
      for (const ImmSample& s : list_imm(source))
        if (std::find(eval.train_types.begin(), eval.train_types.end(), s.type) != eval.train_types.end())
          images.push_back(s.image);
      imm = !images.empty();
    } catch (const Error&) {
      imm = false;  // not an IMM folder: fall back to "every annotated image"
    }
    if (!imm) {
      for (const auto& e : std::filesystem::directory_iterator(source))
        if (is_image(e.path())) images.push_back(e.path());
      std::sort(images.begin(), images.end());
    }
  } else {
    std::ifstream in(source);
    if (!in) fail(ErrorCode::kIo, "cannot read image list '{}'", source.string());
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::filesystem::path p = line;
      images.push_back(p.is_absolute() ? p : source.parent_path() / p);
    }
  }
  if (images.empty()) fail(ErrorCode::kData, "no training images in '{}'", source.string());
  return images;
}

void add_train(CLI::App& aam, const GlobalOptions& global, std::shared_ptr<std::filesystem::path> config) {
  struct Options {
    std::string variant;
    std::filesystem::path images;
    std::filesystem::path out;
    double shape_retained_variance = 0;  // 0: aam.shape.retained_variance
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = aam.add_subcommand("train", "Train an AAM on annotated images (default: IMM from the data root)");
  cmd->add_option("--variant", opt->variant, "Feature image: intensity, dog, canny, igo or dog_lcn")
      ->required()
      ->check(CLI::IsMember({"intensity", "dog", "canny", "igo", "dog_lcn"}));
  cmd->add_option("--images", opt->images, "Image list file or directory (default: <data>/imm)");
  cmd->add_option("--out", opt->out, "Model file to write")->required();
  cmd->add_option("--shape-retained-variance", opt->shape_retained_variance,
                  "Fraction of the shape variance kept, (0, 1] (default: aam.shape.retained_variance). Renders at "
                  "+-45 deg of yaw put almost all variance in the pose: keep 0.998 for their expressions")
      ->check(CLI::Range(1e-6, 1.0));
  cmd->callback([&global, opt, config] {
    const AamSettings s = AamSettings::load(*config);
    const std::filesystem::path source = opt->images.empty() ? require_dataset(global.data_root(), "imm") : opt->images;
    FaceDetector detector(s.detect);
    std::vector<AamTrainingSample> samples;
    for (const auto& image : training_images(source, s.eval))
      samples.push_back(load_training_sample(image, annotation_for(image), detector));
    const auto detected = std::count_if(samples.begin(), samples.end(), [](const auto& t) { return t.detection.has_value(); });
    spdlog::info("{} training images from {}, {} with a matching detection", samples.size(), source.string(), detected);
    AamTrainingConfig tc = s.training;
    tc.variant = parse_feature_variant(opt->variant);
    if (opt->shape_retained_variance > 0) tc.shape.retained_variance = opt->shape_retained_variance;
    ConsoleProgress bar;
    const auto t0 = Clock::now();
    const AamModel model = train_aam(samples, tc, bar.callback());
    if (model.box_init.samples == 0)
      fail(ErrorCode::kDetection, "no training image had a face detection matching its landmarks: cannot learn the box initialisation");
    model.save(opt->out);
    spdlog::info("trained {} AAM in {:.1f} s: {} shape components, {} levels (finest {} pixels, {} appearance components) -> {}",
                 opt->variant, std::chrono::duration<double>(Clock::now() - t0).count(), model.shape.component_count(),
                 model.levels.size(), model.levels[0].pixel_count(), model.levels[0].appearance_components(),
                 opt->out.string());
  });
}

void draw_overlay(cv::Mat& bgr, const Landmarks& l) {
  if (l.size() == imm::kPointCount) {  // the IMM markup: draw its paths (eyes and mouth closed)
    for (const imm::Range& path : imm::kPaths) {
      const bool closed = path.begin == imm::kLeftEye.begin || path.begin == imm::kRightEye.begin || path.begin == imm::kMouth.begin;
      const std::size_t segments = closed ? path.count : path.count - 1;
      for (std::size_t k = 0; k < segments; ++k) {
        const std::size_t i = path.begin + k, j = path.begin + (k + 1) % path.count;
        cv::line(bgr, cv::Point2f(l.x[i], l.y[i]), cv::Point2f(l.x[j], l.y[j]), cv::Scalar(0, 200, 0), 1, cv::LINE_AA);
      }
    }
  }
  for (std::size_t i = 0; i < l.size(); ++i) cv::circle(bgr, cv::Point2f(l.x[i], l.y[i]), 2, cv::Scalar(0, 0, 255), -1, cv::LINE_AA);
}

void add_fit(CLI::App& aam, std::shared_ptr<std::filesystem::path> config) {
  struct Options {
    std::filesystem::path model;
    std::vector<std::filesystem::path> images;
    std::filesystem::path out;
    bool overlay = false;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = aam.add_subcommand("fit", "Fit an AAM to images from Viola-Jones detections; write iBUG .pts files");
  cmd->add_option("--model", opt->model, "Model file (facestream aam train)")->required();
  cmd->add_option("images", opt->images, "Images to fit")->required();
  cmd->add_option("--out", opt->out, "Output directory for <stem>.pts (and <stem>_overlay.png)")->required();
  cmd->add_flag("--overlay", opt->overlay, "Also write a PNG with the landmarks drawn");
  cmd->callback([opt, config] {
    const AamSettings s = AamSettings::load(*config);
    auto model = std::make_shared<const AamModel>(AamModel::load(opt->model));
    const IcAamFitter fitter(model, s.fit);
    FaceDetector detector(s.detect);
    std::filesystem::create_directories(opt->out);
    int ok = 0, not_found = 0, failed = 0;
    for (const auto& path : opt->images) {
      const cv::Mat image = cv::imread(path.string(), cv::IMREAD_COLOR);
      if (image.empty()) {
        spdlog::warn("{}: cannot decode, skipped", path.string());
        ++failed;
        continue;
      }
      const auto box = detector.detect_largest(image);
      if (!box) {
        spdlog::warn("{}: no face found", path.string());
        ++not_found;
        continue;
      }
      const auto t0 = Clock::now();
      const AamFitResult r = fitter.fit_from_box(image, *box);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      if (r.landmarks.empty()) {
        spdlog::warn("{}: fit failed (no usable appearance)", path.string());
        ++failed;
        continue;
      }
      const std::string stem = path.stem().string();
      write_pts(opt->out / (stem + ".pts"), r.landmarks);
      if (opt->overlay) {
        cv::Mat canvas = image.clone();
        draw_overlay(canvas, r.landmarks);
        cv::imwrite((opt->out / (stem + "_overlay.png")).string(), canvas);
      }
      if (r.failed) {
        spdlog::warn("{}: not converged to a plausible face (residual {:.3f}, shape Mahalanobis {:.2f}); landmarks written anyway",
                     path.string(), r.residual_rms, r.shape_mahalanobis);
        ++failed;
      } else {
        spdlog::info("{}: {} iterations, {:.2f} ms, residual {:.3f}, confidence {:.2f}", path.string(), r.iterations, ms,
                     r.residual_rms, r.confidence);
        ++ok;
      }
    }
    spdlog::info("fitted {} of {} images ({} without a face, {} failed) -> {}", ok, opt->images.size(), not_found, failed,
                 opt->out.string());
  });
}

// configs/aam-monocular.yaml: the monocular 2D+3D rows of `aam eval`.
struct MonocularEvalSettings {
  MonocularFitConfig monocular;
  ExpressionFitter::Config fit;
  FaceModelConfig face;
  std::vector<std::string> variants;  ///< 2D variants that get a "<variant>_2d3d" row

  static MonocularEvalSettings load(const std::filesystem::path& file) {
    const ConfigNode root = ConfigNode::load_file(file);
    MonocularEvalSettings s;
    s.face.model = FaceModelConfig::Model::kIct;
    if (auto m = root.optional_child("monocular")) s.monocular = MonocularFitConfig::from_config(*m);
    if (auto f = root.optional_child("fit")) s.fit = ExpressionFitter::Config::from_config(*f);
    if (auto f = root.optional_child("face")) s.face = FaceModelConfig::from_config(*f, s.face);
    if (auto e = root.optional_child("eval")) {
      e->read("variants", s.variants);
      for (const auto& v : s.variants) {
        try {
          (void)parse_feature_variant(v);
        } catch (const Error& err) {
          e->fail("variants", err.message());
        }
      }
    }
    root.reject_unknown_keys();
    return s;
  }
};

// The 2D+3D rows: one per listed variant, its 3D face built once.
std::vector<AamEvalMethod> monocular_eval_methods(const MonocularEvalSettings& m, const AamSettings& s,
                                                  const DataRoot& data) {
  std::vector<AamEvalMethod> methods;
  if (m.variants.empty()) return methods;
  if (!has_dataset(data, "ict-facekit")) {
    spdlog::warn("aam eval: no ict-facekit dataset under '{}': the 2D+3D rows (the 3D face) are skipped",
                 data.path.string());
    return methods;
  }
  const DeformableFaceModel face(m.face, 1, std::nullopt, data);
  const LandmarkBlendshapeModel landmarks = face.landmark_model();
  for (const std::string& v : m.variants) {
    AamTrainingConfig tc = s.training;
    tc.variant = parse_feature_variant(v);
    methods.push_back(monocular_eval_method(v + "_2d3d", tc, s.fit, landmarks, m.fit, m.monocular));
  }
  return methods;
}

void add_eval(CLI::App& aam, const GlobalOptions& global, std::shared_ptr<std::filesystem::path> config) {
  struct Options {
    std::filesystem::path report;
    std::filesystem::path plot;
    std::filesystem::path monocular = project_config_dir() / "aam-monocular.yaml";
    int threads = 1;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = aam.add_subcommand("eval", "IMM 4-fold-by-subject evaluation of every variant and FacemarkAAM");
  cmd->add_option("--report", opt->report, "JSON report to write")->required();
  cmd->add_option("--plot", opt->plot, "CED plot (PNG) to write")->required();
  cmd->add_option("--threads", opt->threads, "OpenCV threads (1 = the single-core timings the report quotes)")
      ->check(CLI::Range(1, 64));
  cmd->add_option("--monocular-config", opt->monocular,
                  "The monocular 2D+3D rows (default: configs/aam-monocular.yaml; its eval.variants: [] for none)");
  cmd->callback([&global, opt, config] {
    const AamSettings s = AamSettings::load(*config);
    const MonocularEvalSettings mono = MonocularEvalSettings::load(opt->monocular);
    const std::filesystem::path imm = require_dataset(global.data_root(), "imm");
    const std::vector<AamEvalMethod> extra = monocular_eval_methods(mono, s, global.data_root());
    cv::setNumThreads(opt->threads);
    for (const auto& f : {opt->report, opt->plot})
      if (f.has_parent_path()) std::filesystem::create_directories(f.parent_path());
    ConsoleProgress bar;
    const auto t0 = Clock::now();
    const AamEvalReport report = evaluate_imm(imm, s.eval, s.training, s.fit, s.detect, bar.callback(), extra);
    write_eval_report_json(report, opt->report);
    write_eval_ced_plot(report, opt->plot);
    spdlog::info("{} test images, {} without a matching detection; {:.0f} s", report.test_images,
                 report.detection_failures, std::chrono::duration<double>(Clock::now() - t0).count());
    for (const auto& m : report.methods)
      spdlog::info("{:<20} spotlight {:.2f} px (features {:.2f} px, NME {:.4f}, w/o off annotations {:.2f} px)  welllit "
                   "{:.2f} px (features {:.2f} px, NME {:.4f}, AUC08 {:.3f}, fail08 {:.3f})  rotated {:.2f} px (NME {:.4f}, "
                   "fail08 {:.3f})  fit {:.2f} ms (CPU {:.2f}), tracked {:.2f} ms (CPU {:.2f}), {} iterations",
                   m.name, m.spotlight_metrics.mean_px, m.spotlight_metrics.features_mean_px, m.spotlight_metrics.nme,
                   m.spotlight_clean_metrics.mean_px, m.welllit_metrics.mean_px, m.welllit_metrics.features_mean_px,
                   m.welllit_metrics.nme, m.welllit_metrics.auc08, m.welllit_metrics.fail08, m.rotated_metrics.mean_px,
                   m.rotated_metrics.nme, m.rotated_metrics.fail08,
                   m.fit_ms_median, m.fit_cpu_ms_median, m.tracked_fit_ms_median, m.tracked_fit_cpu_ms_median,
                   m.iterations_median);
    spdlog::info("wrote {} and {}", opt->report.string(), opt->plot.string());
  });
}

// Rendered training images of the virtual rig's faces, with iBUG-68 .pts
// ground truth (facestream/replay/aam_training_renders.h): the input of
// `aam train --images DIR` for a 68-point AAM.
void add_render_training(CLI::App& aam, const GlobalOptions& global) {
  struct Options {
    std::filesystem::path config;
    std::filesystem::path out;
  };
  auto opt = std::make_shared<Options>();
  CLI::App* cmd = aam.add_subcommand(
      "render-training", "Render 68-point (iBUG) AAM training images of ICT identities coloured from IMM photos");
  cmd->add_option("CONFIG", opt->config, "Render config (e.g. configs/aam-training-renders.yaml)")->required();
  cmd->add_option("--out", opt->out, "Output directory (new or empty): NNNNN.png + NNNNN.pts, renders.csv")->required();
  cmd->callback([&global, opt] {
    const AamRenderConfig config = AamRenderConfig::load(opt->config);
    spdlog::info("aam render-training: {} images, {} per face, seed {} -> {}", config.count, config.renders_per_face,
                 config.seed, opt->out.string());
    ConsoleProgress bar;
    const AamRenderReport r = render_aam_training_set(config, opt->out, global.data_root(), bar.callback());
    spdlog::info("aam render-training: {} images of {} faces; faces built in {:.1f} s, images rendered in {:.1f} s "
                 "({:.0f} ms per image); {:.1f} of 68 landmarks visible on average",
                 r.images, r.faces, r.face_seconds, r.render_seconds, 1000.0 * r.render_seconds / static_cast<double>(r.images),
                 r.mean_visible_landmarks);
  });
}

}  // namespace

void add_aam_command(CLI::App& app, const GlobalOptions& global) {
  CLI::App* aam = app.add_subcommand("aam", "Active appearance models: train, fit, evaluate on IMM");
  aam->require_subcommand(1);
  auto config = std::make_shared<std::filesystem::path>(project_config_dir() / "aam.yaml");
  aam->add_option("--config", *config, "AAM/detector config (default: configs/aam.yaml)");
  add_train(*aam, global, config);
  add_fit(*aam, config);
  add_eval(*aam, global, config);
  add_render_training(*aam, global);
}

}  // namespace facestream::cli
