// Where the error on IMM's turned faces comes from: per `aam eval` fold
// (subjects 10f+1 … 10f+10 held out; a DoG or IGO AAM on the other 30
// subjects' types 1, 2, 3, 4, 6, with detector boxes), the mean NME on the
// held-out `rotated` photos (types 3, 4) of
//   nme_box:        the 2D AAM from the Viola–Jones box (the eval's 2D row),
//   nme_2d3d:       the monocular 2D+3D fit (configs/aam-monocular.yaml),
//   nme_from_truth: the 2D AAM started at the ground-truth shape (its own
//                   fixed point: what no initialisation can beat),
// and the 2D+3D fit's error over the 13 jaw points and the 45 others.
// Run: build/bench/monocular_fit_bench (needs IMM and ICT FaceKit; prints
// figures only; one iteration per fold and variant).
#include <cmath>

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
  FaceModelConfig face_config;
  face_config.model = FaceModelConfig::Model::kIct;
  face_config.points = 1000;
  face_config.texture_px = 128;
  const DeformableFaceModel face(face_config, 1, std::nullopt, root);
  const ConfigNode mono = ConfigNode::load_file(project_config_dir() / "aam-monocular.yaml");
  const MonocularFaceFitter fitter(aam, settings.fit, face.landmark_model(),
                                   ExpressionFitter::Config::from_config(mono.child("fit")),
                                   MonocularFitConfig::from_config(mono.child("monocular")));
  const std::vector<test::ImmImage> tests = test::load_imm(root.path / "imm", 10 * fold + 1, 10 * fold + 10, {3, 4});
  double box = 0, both = 0, truth = 0, jaw = 0, rest = 0;
  int n = 0;
  for (auto _ : state) {
    for (const test::ImmImage& im : tests) {
      std::optional<cv::Rect2f> detection;
      for (const cv::Rect2f& b : detector.detect(im.gray))
        if (!detection && detection_matches_shape(b, im.truth)) detection = b;
      if (!detection) continue;
      const MonocularFit m = fitter.fit(im.gray, *detection);
      box += nme(m.first.landmarks, im.truth);
      both += nme(m.aam.landmarks, im.truth);
      jaw += nme(m.aam.landmarks, im.truth, imm::kJaw.begin, imm::kJaw.begin + imm::kJaw.count);
      rest += nme(m.aam.landmarks, im.truth, imm::kJaw.begin + imm::kJaw.count, imm::kPointCount);
      truth += nme(fitter.fitter().fit(im.gray, im.truth).landmarks, im.truth);
      ++n;
    }
  }
  state.SetLabel(std::string(to_string(training.variant)));
  state.counters["images"] = n;
  state.counters["nme_box"] = box / n;
  state.counters["nme_2d3d"] = both / n;
  state.counters["nme_from_truth"] = truth / n;
  state.counters["nme_2d3d_jaw"] = jaw / n;
  state.counters["nme_2d3d_not_jaw"] = rest / n;
}
BENCHMARK(BM_ImmRotatedFold)
    ->ArgsProduct({{0, 1, 2, 3}, {static_cast<int>(FeatureVariant::kDog), static_cast<int>(FeatureVariant::kIgo)}})
    ->Iterations(1)
    ->Unit(benchmark::kSecond);

}  // namespace
}  // namespace facestream

BENCHMARK_MAIN();
