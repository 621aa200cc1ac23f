// Where the error on IMM's turned faces comes from: per `aam eval` fold
// (subjects 10f+1 … 10f+10 held out; a DoG or IGO AAM on the other 30
// subjects' types 1, 2, 3, 4, 6, with detector boxes), the mean NME on the
// held-out `rotated` photos (types 3, 4) of
//   nme_box:        the 2D AAM from the Viola–Jones box (the eval's 2D row),
//   nme_2d3d:       the monocular 2D+3D fit (configs/aam-monocular.yaml),
//   nme_from_truth: the 2D AAM started at the ground-truth shape (its own
//                   fixed point near the truth: a floor for any start),
//   nme_2d3d_from_truth: the 2D+3D fit's rounds from there (fit_from_shape:
//                   what the constraint does at that fixed point),
// and the 2D+3D fit's error over the 13 jaw points and the 45 others.
// BM_ModelFileFold3 does the same for a trained model file named by
// $FACESTREAM_BENCH_AAM (e.g. the render-trained 68-point model, whose
// renders never show persons 31-40: fold 3 is its only clean fold), its
// 68 points scored as IMM-58 through imm58_from_ibug68, on rotated and on
// welllit (types 1, 2, 6).
// Run: build/bench/monocular_fit_bench (needs IMM and ICT FaceKit; prints
// figures only; one iteration per fold and variant).
#include <cmath>
#include <cstdlib>
#include <memory>

#include <benchmark/benchmark.h>
#include <opencv2/core.hpp>

#include "facestream/aam/aam_settings.h"
#include "facestream/avatar/deformable_face.h"
#include "facestream/core/data_root.h"
#include "facestream/track/monocular_face_fitter.h"
#include "../aam/imm_subset.h"

namespace facestream {
namespace {

// Mean error of points [first, last) over the outer-eye-corner distance.
double nme(const Landmarks& fit, const Landmarks& truth, std::size_t first = 0, std::size_t last = imm::kPointCount) {
  double sum = 0;
  for (std::size_t i = first; i < last; ++i) sum += std::hypot(fit.x[i] - truth.x[i], fit.y[i] - truth.y[i]);
  return sum / static_cast<double>(last - first) /
         std::hypot(truth.x[imm::kLeftEyeOuterCorner] - truth.x[imm::kRightEyeOuterCorner],
                    truth.y[imm::kLeftEyeOuterCorner] - truth.y[imm::kRightEyeOuterCorner]);
}

// The fitter of configs/aam-monocular.yaml for `aam`.
std::unique_ptr<MonocularFaceFitter> make_fitter(std::shared_ptr<const AamModel> aam, const AamSettings& settings,
                                                 const DataRoot& root) {
  FaceModelConfig face_config;
  face_config.model = FaceModelConfig::Model::kIct;
  face_config.points = 1000;
  face_config.texture_px = 128;
  const DeformableFaceModel face(face_config, 1, std::nullopt, root);
  const ConfigNode mono = ConfigNode::load_file(project_config_dir() / "aam-monocular.yaml");
  MonocularFitConfig config = MonocularFitConfig::from_config(mono.child("monocular"));
  return std::make_unique<MonocularFaceFitter>(aam, settings.fit, face.landmark_model(),
                                               ExpressionFitter::Config::from_config(mono.child("fit")), config);
}

void BM_ImmRotatedFold(benchmark::State& state) {
  cv::setNumThreads(1);
  const DataRoot root = resolve_data_root();
  if (!has_dataset(root, "imm") || !has_dataset(root, "ict-facekit")) {
    state.SkipWithError("needs the IMM and ICT FaceKit datasets");
    return;
  }
  const int fold = static_cast<int>(state.range(0));
  const AamSettings settings = AamSettings::load(project_config_dir() / "aam.yaml");
  FaceDetector detector(settings.detect);
  std::vector<test::ImmImage> train;
  for (int f = 0; f < 4; ++f)
    if (f != fold)
      for (test::ImmImage& i : test::load_imm(root.path / "imm", 10 * f + 1, 10 * f + 10, {1, 2, 3, 4, 6}))
        train.push_back(std::move(i));
  AamTrainingConfig training = settings.training;
  training.variant = static_cast<FeatureVariant>(state.range(1));
  auto aam = std::make_shared<const AamModel>(train_aam(test::as_training_detected(train, detector), training));
  const std::unique_ptr<MonocularFaceFitter> fitter = make_fitter(aam, settings, root);
  const std::vector<test::ImmImage> tests = test::load_imm(root.path / "imm", 10 * fold + 1, 10 * fold + 10, {3, 4});
  double box = 0, both = 0, truth = 0, both_truth = 0, jaw = 0, rest = 0;
  int n = 0;
  for (auto _ : state) {
    for (const test::ImmImage& im : tests) {
      std::optional<cv::Rect2f> detection;
      for (const cv::Rect2f& b : detector.detect(im.gray))
        if (!detection && detection_matches_shape(b, im.truth)) detection = b;
      if (!detection) continue;
      const MonocularFit m = fitter->fit(im.gray, *detection);
      box += nme(m.first.landmarks, im.truth);
      both += nme(m.aam.landmarks, im.truth);
      jaw += nme(m.aam.landmarks, im.truth, imm::kJaw.begin, imm::kJaw.begin + imm::kJaw.count);
      rest += nme(m.aam.landmarks, im.truth, imm::kJaw.begin + imm::kJaw.count, imm::kPointCount);
      truth += nme(fitter->fitter().fit(im.gray, im.truth).landmarks, im.truth);
      both_truth += nme(fitter->fit_from_shape(im.gray, im.truth).aam.landmarks, im.truth);
      ++n;
    }
  }
  state.SetLabel(std::string(to_string(training.variant)));
  state.counters["images"] = n;
  state.counters["nme_box"] = box / n;
  state.counters["nme_2d3d"] = both / n;
  state.counters["nme_from_truth"] = truth / n;
  state.counters["nme_2d3d_from_truth"] = both_truth / n;
  state.counters["nme_2d3d_jaw"] = jaw / n;
  state.counters["nme_2d3d_not_jaw"] = rest / n;
}
void BM_ModelFileFold3(benchmark::State& state) {
  cv::setNumThreads(1);
  const DataRoot root = resolve_data_root();
  const char* file = std::getenv("FACESTREAM_BENCH_AAM");
  if (!file || !has_dataset(root, "imm") || !has_dataset(root, "ict-facekit")) {
    state.SkipWithError("needs $FACESTREAM_BENCH_AAM (a model file) and the IMM and ICT FaceKit datasets");
    return;
  }
  const AamSettings settings = AamSettings::load(project_config_dir() / "aam.yaml");
  FaceDetector detector(settings.detect);
  auto aam = std::make_shared<const AamModel>(AamModel::load(file));
  const auto fitter = make_fitter(aam, settings, root);
  const auto as_imm = [&](const Landmarks& l) {
    if (l.size() == imm::kPointCount) return l;
    const auto p = imm58_from_ibug68([&](std::size_t i) { return glm::dvec2(l.x[i], l.y[i]); });
    Landmarks out;
    for (const glm::dvec2& q : p) out.x.push_back(static_cast<float>(q.x)), out.y.push_back(static_cast<float>(q.y));
    return out;
  };
  const bool rotated = state.range(0) == 1;
  double box = 0, both = 0;
  int n = 0;
  for (auto _ : state) {
    for (const test::ImmImage& im :
         test::load_imm(root.path / "imm", 31, 40, rotated ? std::vector<int>{3, 4} : std::vector<int>{1, 2, 6})) {
      std::optional<cv::Rect2f> detection;
      for (const cv::Rect2f& b : detector.detect(im.gray))
        if (!detection && detection_matches_shape(b, im.truth)) detection = b;
      if (!detection) continue;
      const MonocularFit m = fitter->fit(im.gray, *detection);
      box += nme(as_imm(m.first.landmarks), im.truth);
      both += nme(as_imm(m.aam.landmarks), im.truth);
      ++n;
    }
  }
  state.SetLabel(rotated ? "rotated" : "welllit");
  state.counters["images"] = n;
  state.counters["nme_box"] = box / n;
  state.counters["nme_2d3d"] = both / n;
}
BENCHMARK(BM_ModelFileFold3)->DenseRange(0, 1)->Iterations(1)->Unit(benchmark::kSecond);

BENCHMARK(BM_ImmRotatedFold)
    ->ArgsProduct({{0, 1, 2, 3}, {static_cast<int>(FeatureVariant::kDog), static_cast<int>(FeatureVariant::kIgo)}})
    ->Iterations(1)
    ->Unit(benchmark::kSecond);

}  // namespace
}  // namespace facestream

BENCHMARK_MAIN();
