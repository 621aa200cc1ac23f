// The IMM evaluation (issue 3): our AAM variants and cv::face::FacemarkAAM
// on a 4-fold-by-subject protocol, from the same Viola–Jones detections.
// Anchors: Kim et al., ETRI J. 2012, Table 1 (Original 7.57 px, DoG 4.11 px,
// Canny 4.30 px on IMM); Matthews & Baker, IJCV 2004 (the fitter).
#include "facestream/aam/aam_eval.h"

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <fstream>
#include <memory>

#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <opencv2/face.hpp>
#include <opencv2/imgcodecs.hpp>

#include "facestream/core/clock.h"
#include "facestream/core/error.h"
#include "facestream/core/plot.h"

namespace facestream {
namespace {

bool contains(const std::vector<int>& v, int x) { return std::find(v.begin(), v.end(), x) != v.end(); }

}  // namespace

AamEvalConfig AamEvalConfig::from_config(const ConfigNode& e) {
  AamEvalConfig c;
  e.read("folds", c.folds);
  e.read("train_types", c.train_types);
  e.read("spotlight_types", c.spotlight_types);
  e.read("welllit_types", c.welllit_types);
  e.read("rotated_types", c.rotated_types);
  e.read("variants", c.variants);
  e.read("ced_max_nme", c.ced_max_nme);
  e.read("tracked_shift_px", c.tracked_shift_px);
  if (c.folds < 2 || c.folds > 40) e.fail("folds", fmt::format("must be in 2..40, got {}", c.folds));
  for (int t : c.train_types)
    for (int s : c.spotlight_types)
      if (t == s) e.fail("train_types", fmt::format("type {} is also a spotlight test type", t));
  for (int r : c.rotated_types)
    if (contains(c.spotlight_types, r) || contains(c.welllit_types, r))
      e.fail("rotated_types", fmt::format("type {} is also a spotlight or welllit test type", r));
  for (const auto& v : c.variants) {
    try {
      (void)parse_feature_variant(v);
    } catch (const Error& err) {
      e.fail("variants", err.message());
    }
  }
  if (!(c.ced_max_nme > 0)) e.fail("ced_max_nme", fmt::format("must be > 0, got {}", c.ced_max_nme));
  if (!(c.tracked_shift_px >= 0)) e.fail("tracked_shift_px", fmt::format("must be >= 0, got {}", c.tracked_shift_px));
  if (auto f = e.optional_child("facemark")) {
    f->read("enabled", c.facemark_enabled);
    f->read("folds", c.facemark_folds);
    f->read("shape_components", c.facemark_shape_components);
    f->read("texture_components", c.facemark_texture_components);
    f->read("iterations", c.facemark_iterations);
    f->read("scales", c.facemark_scales);
    if (c.facemark_folds < 1 || c.facemark_folds > c.folds)
      f->fail("folds", fmt::format("must be in 1..{}, got {}", c.folds, c.facemark_folds));
    if (c.facemark_shape_components < 1) f->fail("shape_components", "must be >= 1");
    if (c.facemark_texture_components < 1) f->fail("texture_components", "must be >= 1");
    if (c.facemark_iterations < 1) f->fail("iterations", "must be >= 1");
    if (c.facemark_scales.empty()) f->fail("scales", "must list at least one scale");
  }
  return c;
}

namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// CPU time of the calling thread in ms: what a fit costs on one core.
double thread_cpu_ms() { return static_cast<double>(thread_cpu_now_ns()) * 1e-6; }

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t h = v.size() / 2;
  return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
}

// One method's per-image costs, summarised into its medians.
struct MethodCosts {
  std::vector<double> fit_ms, tracked_ms, iterations, fit_cpu, tracked_cpu;
  void add_fit(const AamEvalImage& r) {
    fit_ms.push_back(r.fit_ms);
    fit_cpu.push_back(r.fit_cpu_ms);
    iterations.push_back(r.iterations);
  }
  void add_tracked(double ms, double cpu_ms) {
    tracked_ms.push_back(ms);
    tracked_cpu.push_back(cpu_ms);
  }
  void summarise(AamMethodResult& m) const {
    m.fit_ms_median = median(fit_ms);
    m.tracked_fit_ms_median = median(tracked_ms);
    m.fit_cpu_ms_median = median(fit_cpu);
    m.tracked_fit_cpu_ms_median = median(tracked_cpu);
    m.iterations_median = median(iterations);
  }
};

// The test subsets of the protocol.
enum class Subset { kWelllit, kSpotlight, kRotated };

std::vector<AamEvalImage>& subset_images(AamMethodResult& m, Subset s) {
  return s == Subset::kSpotlight ? m.spotlight : s == Subset::kWelllit ? m.welllit : m.rotated;
}

struct EvalImage {
  ImmSample sample;
  cv::Mat gray;
  Landmarks truth;
  std::optional<cv::Rect2f> detection;  // the detector box matching the face, if any
  int fold = 0;
};

void score(AamEvalImage& out, const Landmarks& fit, const Landmarks& truth) {
  double sum = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) sum += std::hypot(fit.x[i] - truth.x[i], fit.y[i] - truth.y[i]);
  out.mean_px = static_cast<float>(sum / truth.size());
  const float iod = std::hypot(truth.x[imm::kLeftEyeOuterCorner] - truth.x[imm::kRightEyeOuterCorner],
                               truth.y[imm::kLeftEyeOuterCorner] - truth.y[imm::kRightEyeOuterCorner]);
  out.nme = out.mean_px / iod;
  // Kim et al. detect eyebrows, eyes and lips (their Table 1 scores those);
  // the IMM paths 1-5 are contiguous.
  const std::size_t f0 = imm::kLeftEye.begin, f1 = imm::kMouth.begin + imm::kMouth.count;
  double features = 0;
  for (std::size_t i = f0; i < f1; ++i) features += std::hypot(fit.x[i] - truth.x[i], fit.y[i] - truth.y[i]);
  out.features_px = static_cast<float>(features / static_cast<double>(f1 - f0));
}

nlohmann::json metrics_json(const AamSubsetMetrics& m) {
  return {{"images", m.images},     {"detection_failures", m.detection_failures},
          {"mean_px", m.mean_px},   {"nme", m.nme},
          {"features_mean_px", m.features_mean_px},
          {"auc08", m.auc08},       {"fail08", m.fail08},
          {"fail10", m.fail10},     {"initial_nme", m.initial_nme}};
}

nlohmann::json images_json(const std::vector<AamEvalImage>& images) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& i : images)
    a.push_back({{"image", i.stem}, {"fold", i.fold}, {"detected", i.detected}, {"mean_px", i.mean_px},
                 {"features_px", i.features_px}, {"nme", i.nme}, {"fit_ms", i.fit_ms}, {"fit_cpu_ms", i.fit_cpu_ms}, {"iterations", i.iterations}, {"fit_failed", i.fit_failed}});
  return a;
}

}  // namespace

AamSubsetMetrics subset_metrics(const std::vector<AamEvalImage>& images) {
  AamSubsetMetrics m;
  m.images = static_cast<int>(images.size());
  double px = 0, nme = 0, features = 0;
  for (const auto& i : images) {
    if (!i.detected) {
      ++m.detection_failures;
      continue;
    }
    px += i.mean_px;
    features += i.features_px;
    nme += i.nme;
    m.initial_nme += i.initial_nme;
    m.ced_nme.push_back(i.nme);
  }
  std::sort(m.ced_nme.begin(), m.ced_nme.end());
  const std::size_t n = m.ced_nme.size();
  if (n == 0) return m;
  m.mean_px = px / n;
  m.features_mean_px = features / n;
  m.initial_nme /= n;
  m.nme = nme / n;
  // AUC of the CED on [0, 0.08], normalised: mean over images of
  // max(0, 1 − nme/0.08), the exact area under the step curve.
  double auc = 0;
  for (double e : m.ced_nme) auc += std::max(0.0, 1.0 - e / 0.08);
  m.auc08 = auc / n;
  m.fail08 = static_cast<double>(std::count_if(m.ced_nme.begin(), m.ced_nme.end(), [](double e) { return e > 0.08; })) / n;
  m.fail10 = static_cast<double>(std::count_if(m.ced_nme.begin(), m.ced_nme.end(), [](double e) { return e > 0.10; })) / n;
  return m;
}

AamEvalReport evaluate_imm(const std::filesystem::path& imm_dir, const AamEvalConfig& eval,
                           const AamTrainingConfig& training, const IcAamFitter::Config& fit,
                           const FaceDetector::Config& detect, const ProgressFn& progress,
                           const std::vector<AamEvalMethod>& extra_methods) {
  const std::vector<ImmSample> samples = list_imm(imm_dir);
  if (samples.size() != 240) fail(ErrorCode::kData, "IMM at '{}' has {} images, expected 240", imm_dir.string(), samples.size());
  FaceDetector detector(detect);
  std::vector<EvalImage> images;
  images.reserve(samples.size());
  const int per_fold = (40 + eval.folds - 1) / eval.folds;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    EvalImage e;
    e.sample = samples[i];
    e.gray = cv::imread(samples[i].image.string(), cv::IMREAD_GRAYSCALE);
    if (e.gray.empty()) fail(ErrorCode::kData, "cannot decode IMM image '{}'", samples[i].image.string());
    e.truth = read_asf(samples[i].annotation, e.gray.cols, e.gray.rows);
    for (const cv::Rect2f& box : detector.detect(e.gray))
      if (detection_matches_shape(box, e.truth)) {
        e.detection = box;
        break;
      }
    e.fold = (samples[i].subject - 1) / per_fold;
    images.push_back(std::move(e));
    report(progress, 0.05 * (i + 1.0) / samples.size(), "detection");
  }

  AamEvalReport out;
  out.config = eval;
  for (const auto& e : images) {
    const bool test = contains(eval.spotlight_types, e.sample.type) || contains(eval.welllit_types, e.sample.type) ||
                      contains(eval.rotated_types, e.sample.type);
    if (!test) continue;
    ++out.test_images;
    if (!e.detection) ++out.detection_failures;
  }
  const std::size_t method_count = eval.variants.size() + extra_methods.size() + (eval.facemark_enabled ? 1 : 0);
  std::size_t method_index = 0;
  const auto step = [&](int fold, const char* what) {
    report(progress, 0.05 + 0.95 * (method_index + (fold + 1.0) / eval.folds) / method_count, what);
  };
  // Test images of a fold, split into the subsets.
  const auto for_each_test = [&](int fold, auto&& fn) {
    for (const auto& e : images) {
      if (e.fold != fold) continue;
      if (contains(eval.spotlight_types, e.sample.type)) fn(e, Subset::kSpotlight);
      else if (contains(eval.welllit_types, e.sample.type)) fn(e, Subset::kWelllit);
      else if (contains(eval.rotated_types, e.sample.type)) fn(e, Subset::kRotated);
    }
  };

  // A fold's training images: the other folds' images of the training types.
  const auto training_set = [&](int fold) {
    std::vector<AamTrainingSample> train;
    for (const auto& e : images)
      if (e.fold != fold && contains(eval.train_types, e.sample.type)) train.push_back({e.gray, e.truth, e.detection});
    return train;
  };
  for (const std::string& name : eval.variants) {
    AamMethodResult method;
    method.name = name;
    AamTrainingConfig tc = training;
    tc.variant = parse_feature_variant(name);
    MethodCosts costs;
    for (int fold = 0; fold < eval.folds; ++fold) {
      const std::vector<AamTrainingSample> train = training_set(fold);
      const auto t0 = Clock::now();
      auto model = std::make_shared<const AamModel>(train_aam(train, tc));
      method.train_seconds += ms_since(t0) / 1000.0;
      const IcAamFitter fitter(model, fit);
      for_each_test(fold, [&](const EvalImage& e, Subset subset) {
        AamEvalImage r;
        r.stem = e.sample.stem();
        r.fold = fold;
        r.detected = e.detection.has_value();
        if (r.detected) {
          const auto t1 = Clock::now();
          const double c1 = thread_cpu_ms();
          const AamFitResult f = fitter.fit_from_box(e.gray, *e.detection);
          r.fit_cpu_ms = static_cast<float>(thread_cpu_ms() - c1);
          r.fit_ms = static_cast<float>(ms_since(t1));
          r.iterations = f.iterations;
          r.fit_failed = f.failed;
          {
            AamEvalImage init;
            score(init, fitter.initial_shape(*e.detection), e.truth);
            r.initial_nme = init.nme;
          }
          if (f.landmarks.empty()) {
            // No shape at all (fit aborted): score the initial shape so the
            // image still counts, as a detector-only estimate would.
            score(r, fitter.initial_shape(*e.detection), e.truth);
          } else {
            score(r, f.landmarks, e.truth);
            // A tracked frame: start from this result moved by a typical
            // inter-frame motion and fit the finest level only.
            Landmarks moved = f.landmarks;
            for (auto& x : moved.x) x += eval.tracked_shift_px;
            for (auto& y : moved.y) y += eval.tracked_shift_px;
            const auto t2 = Clock::now();
            const double c2 = thread_cpu_ms();
            (void)fitter.fit(e.gray, moved, 0);
            const double cpu = thread_cpu_ms() - c2;
            costs.add_tracked(ms_since(t2), cpu);
          }
          costs.add_fit(r);
        }
        subset_images(method, subset).push_back(r);
      });
      ++method.folds_run;
      step(fold, "aam");
    }
    costs.summarise(method);
    out.methods.push_back(std::move(method));
    ++method_index;
  }

  // Other methods through the per-image seam (AamEvalMethod), scored as ours.
  for (const AamEvalMethod& extra : extra_methods) {
    AamMethodResult method;
    method.name = extra.name;
    MethodCosts costs;
    for (int fold = 0; fold < eval.folds; ++fold) {
      const std::vector<AamTrainingSample> train = training_set(fold);
      const auto t0 = Clock::now();
      const AamEvalImageFit fit_image = extra.train_fold(train);
      method.train_seconds += ms_since(t0) / 1000.0;
      for_each_test(fold, [&](const EvalImage& e, Subset subset) {
        AamEvalImage r;
        r.stem = e.sample.stem();
        r.fold = fold;
        r.detected = e.detection.has_value();
        if (r.detected) {
          const auto t1 = Clock::now();
          const double c1 = thread_cpu_ms();
          const AamEvalFit f = fit_image(e.gray, *e.detection);
          r.fit_cpu_ms = static_cast<float>(thread_cpu_ms() - c1);
          r.fit_ms = static_cast<float>(ms_since(t1));
          r.iterations = f.iterations;
          r.fit_failed = f.failed;
          if (f.initial.size() != e.truth.size() || (!f.landmarks.empty() && f.landmarks.size() != e.truth.size()))
            precondition_failed("aam eval: method '{}' returned {} landmarks and an initial shape of {} for '{}' "
                                "(expected {}; an empty fit scores the initial shape)",
                                extra.name, f.landmarks.size(), f.initial.size(), r.stem, e.truth.size());
          AamEvalImage init;
          score(init, f.initial, e.truth);
          r.initial_nme = init.nme;
          score(r, f.landmarks.empty() ? f.initial : f.landmarks, e.truth);
          if (f.tracked_ms >= 0) costs.tracked_ms.push_back(f.tracked_ms);
          if (f.tracked_cpu_ms >= 0) costs.tracked_cpu.push_back(f.tracked_cpu_ms);
          costs.add_fit(r);
        }
        subset_images(method, subset).push_back(r);
      });
      ++method.folds_run;
      step(fold, "extra method");
    }
    costs.summarise(method);
    out.methods.push_back(std::move(method));
    ++method_index;
  }

  if (eval.facemark_enabled) {
    AamMethodResult method;
    method.name = "opencv_facemark_aam";
    std::vector<double> fit_ms, fit_cpu;
    for (int fold = 0; fold < eval.facemark_folds; ++fold) {
      cv::face::FacemarkAAM::Params params;
      params.n = params.max_n = eval.facemark_shape_components;
      params.m = params.max_m = params.texture_max_m = eval.facemark_texture_components;
      params.n_iter = eval.facemark_iterations;
      params.scales = eval.facemark_scales;
      params.verbose = false;
      params.save_model = false;
      cv::Ptr<cv::face::FacemarkAAM> facemark = cv::face::FacemarkAAM::create(params);
      std::vector<const EvalImage*> train;
      for (const auto& e : images)
        if (e.fold != fold && contains(eval.train_types, e.sample.type)) train.push_back(&e);
      const auto to_points = [](const Landmarks& l) {
        std::vector<cv::Point2f> p(l.size());
        for (std::size_t i = 0; i < l.size(); ++i) p[i] = {l.x[i], l.y[i]};
        return p;
      };
      const auto t0 = Clock::now();
      for (const EvalImage* e : train) {
        std::vector<cv::Point2f> pts = to_points(e->truth);
        facemark->addTrainingSample(e->gray, pts);
      }
      facemark->training();
      method.train_seconds += ms_since(t0) / 1000.0;
      // Its initial shape is scale·R·s0 + t (FacemarkAAM::Config); learn the
      // box → (scale, t) map for its own s0 exactly as ours is learned.
      cv::face::FacemarkAAM::Data data;
      facemark->getData(&data);
      std::vector<float> s0;
      for (const auto& p : data.s0) s0.insert(s0.end(), {p.x, p.y});
      std::vector<float> ks, kx, ky;
      for (const EvalImage* e : train) {
        if (!e->detection) continue;
        const cv::Rect2f& b = *e->detection;
        const Similarity t = fit_similarity(s0, e->truth.interleaved());
        ks.push_back(t.a / b.width);
        kx.push_back((t.tx - (b.x + 0.5f * b.width)) / b.width);
        ky.push_back((t.ty - (b.y + 0.5f * b.height)) / b.width);
      }
      const auto med = [](std::vector<float> v) {
        std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
        return v.empty() ? 0.0f : v[v.size() / 2];
      };
      const float s_k = med(ks), x_k = med(kx), y_k = med(ky);
      for_each_test(fold, [&](const EvalImage& e, Subset subset) {
        AamEvalImage r;
        r.stem = e.sample.stem();
        r.fold = fold;
        r.detected = e.detection.has_value();
        if (r.detected) {
          const cv::Rect2f& b = *e.detection;
          std::vector<cv::face::FacemarkAAM::Config> conf{cv::face::FacemarkAAM::Config(
              cv::Mat::eye(2, 2, CV_32F),
              cv::Point2f(b.x + 0.5f * b.width + x_k * b.width, b.y + 0.5f * b.height + y_k * b.width), s_k * b.width)};
          std::vector<cv::Rect> faces{cv::Rect(b)};
          // Debian's OpenCV 4.6 leaves a vector<vector<Point2f>> output
          // untouched (68 zero points come back); a vector<Mat> works.
          std::vector<cv::Mat> found;
          const auto t1 = Clock::now();
          const double c1 = thread_cpu_ms();
          facemark->fitConfig(e.gray, faces, found, conf);
          r.fit_cpu_ms = static_cast<float>(thread_cpu_ms() - c1);
          r.fit_ms = static_cast<float>(ms_since(t1));
          r.iterations = eval.facemark_iterations;
          Landmarks l;
          if (!found.empty() && found[0].total() == e.truth.size() && found[0].type() == CV_32FC2) {
            const cv::Mat pts = found[0].reshape(2, 1);
            for (int i = 0; i < pts.cols; ++i) l.x.push_back(pts.at<cv::Point2f>(i).x), l.y.push_back(pts.at<cv::Point2f>(i).y);
          } else {
            // No landmarks back: score its initial shape (scale·s0 + t).
            r.fit_failed = true;
            for (const auto& p : data.s0) {
              l.x.push_back(s_k * b.width * p.x + b.x + 0.5f * b.width + x_k * b.width);
              l.y.push_back(s_k * b.width * p.y + b.y + 0.5f * b.height + y_k * b.width);
            }
          }
          score(r, l, e.truth);
          fit_ms.push_back(r.fit_ms);
          fit_cpu.push_back(r.fit_cpu_ms);
        }
        subset_images(method, subset).push_back(r);
      });
      ++method.folds_run;
      report(progress, 0.05 + 0.95 * (method_index + (fold + 1.0) / eval.facemark_folds) / method_count, "facemark");
    }
    method.fit_ms_median = median(fit_ms);
    method.fit_cpu_ms_median = median(fit_cpu);
    method.iterations_median = eval.facemark_iterations;
    out.methods.push_back(std::move(method));
  }

  for (auto& m : out.methods) {
    m.spotlight_metrics = subset_metrics(m.spotlight);
    std::vector<AamEvalImage> clean;
    for (const auto& i : m.spotlight)
      if (!is_known_bad_imm_annotation(i.stem)) clean.push_back(i);
    m.spotlight_clean_metrics = subset_metrics(clean);
    m.welllit_metrics = subset_metrics(m.welllit);
    m.rotated_metrics = subset_metrics(m.rotated);
  }
  report(progress, 1.0, "done");
  return out;
}

void write_eval_report_json(const AamEvalReport& report, const std::filesystem::path& file) {
  const auto method_json = [&](const AamMethodResult& m) {
    nlohmann::json j;
    j["spotlight"] = metrics_json(m.spotlight_metrics);
    j["spotlight_without_off_annotations"] = metrics_json(m.spotlight_clean_metrics);
    j["welllit"] = metrics_json(m.welllit_metrics);
    j["rotated"] = metrics_json(m.rotated_metrics);
    j["fit_ms_median"] = m.fit_ms_median;
    j["tracked_fit_ms_median"] = m.tracked_fit_ms_median;
    j["fit_cpu_ms_median"] = m.fit_cpu_ms_median;
    j["tracked_fit_cpu_ms_median"] = m.tracked_fit_cpu_ms_median;
    j["iterations_median"] = m.iterations_median;
    j["train_seconds"] = m.train_seconds;
    j["folds_run"] = m.folds_run;
    j["images"] = {{"spotlight", images_json(m.spotlight)}, {"welllit", images_json(m.welllit)},
                   {"rotated", images_json(m.rotated)}};
    return j;
  };
  const AamEvalConfig& c = report.config;
  nlohmann::json j;
  j["protocol"] = "imm-4fold-subject";
  j["folds"] = c.folds;
  j["train_types"] = c.train_types;
  j["spotlight_types"] = c.spotlight_types;
  j["welllit_types"] = c.welllit_types;
  j["rotated_types"] = c.rotated_types;
  j["test_images"] = report.test_images;
  j["detection_failures"] = report.detection_failures;
  j["off_annotations"] = {"06-5m", "36-5m", "40-5m"};
  j["paper_table1_mean_px"] = {{"original", 7.57}, {"dog", 4.11}, {"canny", 4.30}};
  j["variants"] = nlohmann::json::object();
  for (const auto& m : report.methods) {
    if (m.name == "opencv_facemark_aam") {
      j["opencv_facemark_aam"] = method_json(m);
      j["opencv_facemark_aam"]["params"] = {{"shape_components", c.facemark_shape_components},
                                            {"texture_components", c.facemark_texture_components},
                                            {"iterations", c.facemark_iterations},
                                            {"scales", c.facemark_scales},
                                            {"folds", c.facemark_folds}};
    } else {
      j["variants"][m.name] = method_json(m);
    }
  }
  std::ofstream out(file);
  if (!out) fail(ErrorCode::kIo, "cannot write evaluation report '{}'", file.string());
  out << j.dump(2) << "\n";
  if (!out) fail(ErrorCode::kIo, "writing '{}' failed", file.string());
}

void write_eval_ced_plot(const AamEvalReport& report, const std::filesystem::path& png) {
  // One panel per subset, the methods in each: fifteen curves in one plot
  // needed tints and repeated dash patterns to stay apart. A method keeps its
  // colour (variant_rgb) and its dash pattern in every panel, and one legend
  // panel names them: a method that fails a subset stays low across the whole
  // panel, so no corner is free for a key.
  const AamEvalConfig& c = report.config;
  const std::string subsets[3] = {fmt::format("well-lit (IMM types {})", fmt::join(c.welllit_types, ", ")),
                                  fmt::format("spotlight (IMM types {})", fmt::join(c.spotlight_types, ", ")),
                                  fmt::format("rotated (IMM types {})", fmt::join(c.rotated_types, ", "))};
  std::vector<PlotSpec> panels;
  for (int subset = 0; subset < 3; ++subset) {
    PlotSpec spec;
    spec.title = fmt::format("IMM, {} folds by subject: CED, {}", c.folds, subsets[subset]);
    spec.x_label = "NME: mean landmark error / outer-eye-corner distance (unitless)";
    spec.y_label = "fraction of detected test images (0-1)";
    spec.x_range = std::make_pair(0.0, static_cast<double>(c.ced_max_nme));
    spec.y_range = std::make_pair(0.0, 1.0);
    spec.legend = LegendPlace::kNone;
    for (std::size_t k = 0; k < report.methods.size(); ++k) {
      const AamMethodResult& m = report.methods[k];
      const AamSubsetMetrics& s = subset == 0 ? m.welllit_metrics : subset == 1 ? m.spotlight_metrics : m.rotated_metrics;
      if (s.ced_nme.empty()) continue;
      PlotSeries series;
      series.title = m.name;
      series.variant = m.name;
      series.style = PlotStyle::kSteps;
      series.style_slot = static_cast<int>(k);  // the method's dash pattern, the same in every panel
      series.x.push_back(0.0);
      series.y.push_back(0.0);
      for (std::size_t i = 0; i < s.ced_nme.size(); ++i) {
        series.x.push_back(s.ced_nme[i]);
        series.y.push_back((i + 1.0) / s.ced_nme.size());
      }
      series.x.push_back(c.ced_max_nme);
      series.y.push_back(series.y.back());
      spec.series.push_back(std::move(series));
    }
    if (!spec.series.empty()) panels.push_back(std::move(spec));
  }
  if (panels.empty()) fail(ErrorCode::kIo, "no CED to plot into {}: no method has a fitted test image", png.string());
  PlotSpec legend;
  legend.legend_only = true;
  legend.title = "AAM variants and OpenCV's FacemarkAAM";
  for (std::size_t k = 0; k < report.methods.size(); ++k) {
    PlotSeries entry(report.methods[k].name, {}, {}, PlotStyle::kSteps, report.methods[k].name);
    entry.style_slot = static_cast<int>(k);
    legend.series.push_back(std::move(entry));
  }
  panels.push_back(std::move(legend));
  const int columns = 2;  // well-lit | spotlight over rotated | legend
  const int rows = (static_cast<int>(panels.size()) + columns - 1) / columns;
  write_plot_grid_png(panels, columns, 640 * columns, 480 * rows, png);
}

}  // namespace facestream
