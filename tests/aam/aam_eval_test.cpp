// Small-subset train/test per variant, the evaluation metrics, and tracking.
#include "facestream/aam/aam_eval.h"

#include <cstdio>

#include <gtest/gtest.h>

#include "facestream/aam/aam_settings.h"
#include "facestream/aam/aam_tracker.h"
#include "facestream/core/data_root.h"
#include "imm_subset.h"
#include "test_support.h"

namespace facestream {
namespace {

TEST(SubsetMetrics, MatchesAHandComputedExample) {
  // NMEs 0.02, 0.04, 0.09 and one detection failure:
  // mean 0.05; AUC08 = mean(max(0, 1 − e/0.08)) = (0.75 + 0.5 + 0) / 3;
  // fail08 = 1/3 (0.09 > 0.08), fail10 = 0.
  std::vector<AamEvalImage> images(4);
  const float nme[3] = {0.02f, 0.04f, 0.09f};
  for (int i = 0; i < 3; ++i) {
    images[i].detected = true;
    images[i].nme = nme[i];
    images[i].mean_px = 100.0f * nme[i];
  }
  const AamSubsetMetrics m = subset_metrics(images);
  EXPECT_EQ(m.images, 4);
  EXPECT_EQ(m.detection_failures, 1);
  EXPECT_NEAR(m.nme, 0.05, 1e-6);
  EXPECT_NEAR(m.mean_px, 5.0, 1e-4);
  EXPECT_NEAR(m.auc08, 1.25 / 3.0, 1e-6);
  EXPECT_NEAR(m.fail08, 1.0 / 3.0, 1e-6);
  EXPECT_NEAR(m.fail10, 0.0, 1e-6);
  ASSERT_EQ(m.ced_nme.size(), 3u);
  EXPECT_FLOAT_EQ(static_cast<float>(m.ced_nme.front()), 0.02f);
}

// Trains each variant on subjects 1–12 (types 1, 2, 3, 4, 6) and tests on
// subjects 13–20 from a box around the truth: the welllit (1, 2, 6) and
// spotlight (5) mean errors must stay under the bounds measured with margin.
TEST(AamSmallSubset, EveryVariantStaysUnderItsErrorBound) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto train = test::load_imm(imm, 1, 12, {1, 2, 3, 4, 6});
  const auto test_images = test::load_imm(imm, 13, 20, {1, 2, 5, 6});
  const auto training = test::as_training(train);
  const auto boxes = test::as_training(test_images);
  struct Bound {
    FeatureVariant variant;
    float welllit_px, spotlight_px;
  };
  std::map<FeatureVariant, float> spot;
  for (const Bound b : {Bound{FeatureVariant::kIntensity, 7.5f, 6.5f}, Bound{FeatureVariant::kDog, 10.0f, 6.5f},
                        Bound{FeatureVariant::kCanny, 13.0f, 8.5f}, Bound{FeatureVariant::kIgo, 7.0f, 6.0f}}) {
    AamTrainingConfig c;
    c.variant = b.variant;
    auto model = std::make_shared<const AamModel>(train_aam(training, c));
    const IcAamFitter fitter(model, IcAamFitter::Config{});
    double well = 0, spotlight = 0;
    int nw = 0, ns = 0;
    for (std::size_t i = 0; i < test_images.size(); ++i) {
      const AamFitResult r = fitter.fit_from_box(test_images[i].gray, *boxes[i].detection);
      ASSERT_FALSE(r.landmarks.empty()) << test_images[i].sample.stem();
      const float e = test::mean_error_px(r.landmarks, test_images[i].truth);
      if (test_images[i].sample.type == 5) spotlight += e, ++ns;
      else well += e, ++nw;
    }
    well /= nw;
    spotlight /= ns;
    spot[b.variant] = static_cast<float>(spotlight);
    std::printf("[ figures ] %-9s welllit %.2f px, spotlight %.2f px\n", std::string(to_string(b.variant)).c_str(), well,
                spotlight);
    EXPECT_LT(well, b.welllit_px) << to_string(b.variant);
    EXPECT_LT(spotlight, b.spotlight_px) << to_string(b.variant);
  }
  // Illumination robustness on the 8 spot-light images (measured: intensity
  // 4.91 px, DoG 4.83 px, IGO 4.61 px). DoG's margin is small: IMM's spot
  // light is mild and each appearance is normalised, which already removes
  // gain and bias; on the full 4-fold protocol DoG does not beat intensity
  // (see the evaluation report).
  EXPECT_LT(spot[FeatureVariant::kDog], spot[FeatureVariant::kIntensity]);
  EXPECT_LT(spot[FeatureVariant::kIgo], spot[FeatureVariant::kIntensity]);
}

// The per-image seam (AamEvalMethod) on the whole protocol, with a method
// that needs no fitting: the training shapes' mean, relative to their
// detection boxes, placed in each test box. (1) Each fold trains on the other
// 30 subjects' photos of train_types (150) and every detected test image is
// fitted once; (2) the three subsets hold the held-out subjects' photos
// (welllit 3 × 40, spotlight 40, rotated 2 × 40); (3) a frontal mean shape
// fits the turned faces worse than the well-lit frontal ones.
TEST(AamEvalSeam, ExtraMethodIsScoredOnEverySubset) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const AamSettings settings = AamSettings::load(project_config_dir() / "aam.yaml");
  AamEvalConfig eval = settings.eval;
  eval.variants.clear();
  eval.facemark_enabled = false;
  int fits = 0;
  std::vector<std::size_t> train_sizes;
  AamEvalMethod mean_shape{"mean_shape_in_box", [&](const std::vector<AamTrainingSample>& train) {
    train_sizes.push_back(train.size());
    Landmarks mean;  // in box units: (x − box.x) / box.width
    int n = 0;
    for (const AamTrainingSample& t : train) {
      if (!t.detection) continue;
      if (mean.empty()) mean.x.assign(t.landmarks.size(), 0.0f), mean.y.assign(t.landmarks.size(), 0.0f);
      for (std::size_t i = 0; i < t.landmarks.size(); ++i) {
        mean.x[i] += (t.landmarks.x[i] - t.detection->x) / t.detection->width;
        mean.y[i] += (t.landmarks.y[i] - t.detection->y) / t.detection->width;
      }
      ++n;
    }
    for (std::size_t i = 0; i < mean.size(); ++i) mean.x[i] /= static_cast<float>(n), mean.y[i] /= static_cast<float>(n);
    return AamEvalImageFit([&fits, mean](const cv::Mat&, const cv::Rect2f& box) {
      ++fits;
      AamEvalFit f;
      f.initial = mean;
      for (std::size_t i = 0; i < mean.size(); ++i) {
        f.initial.x[i] = box.x + mean.x[i] * box.width;
        f.initial.y[i] = box.y + mean.y[i] * box.width;
      }
      return f;  // no fit: the initial shape is scored
    });
  }};
  const AamEvalReport report = evaluate_imm(imm, eval, settings.training, settings.fit, settings.detect, {}, {mean_shape});
  ASSERT_EQ(report.methods.size(), 1u);
  const AamMethodResult& m = report.methods.front();
  EXPECT_EQ(m.name, "mean_shape_in_box");
  EXPECT_EQ(train_sizes, std::vector<std::size_t>(4, 150));
  EXPECT_EQ(m.welllit_metrics.images, 120);
  EXPECT_EQ(m.spotlight_metrics.images, 40);
  EXPECT_EQ(m.rotated_metrics.images, 80);
  EXPECT_EQ(fits, report.test_images - report.detection_failures);
  EXPECT_DOUBLE_EQ(m.rotated_metrics.nme, m.rotated_metrics.initial_nme);  // nothing fitted: the initial shape's error
  std::printf("[ figures ] mean shape in the detection box: NME welllit %.4f, spotlight %.4f, rotated %.4f\n",
              m.welllit_metrics.nme, m.spotlight_metrics.nme, m.rotated_metrics.nme);
  EXPECT_GT(m.rotated_metrics.nme, m.welllit_metrics.nme);
}

TEST(AamTracker, TracksAStaticFaceAndReDetectsOnSchedule) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto images = test::load_imm(imm, 1, 6, {1, 2, 3, 4, 6});
  AamTrainingConfig c;
  c.variant = FeatureVariant::kIgo;
  FaceDetector detector{FaceDetector::Config{}};
  auto model = std::make_shared<const AamModel>(train_aam(test::as_training_detected(images, detector), c));
  AamTracker::Config tc;
  tc.redetect_every_n_frames = 4;
  AamTracker tracker(model, IcAamFitter::Config{}, FaceDetector{FaceDetector::Config{}}, tc);
  const cv::Mat frame = images[0].gray;
  std::vector<AamTracker::Source> sources;
  std::vector<bool> detector_ran;
  for (int f = 0; f < 6; ++f) {
    const AamTracker::Frame r = tracker.track(frame);
    sources.push_back(r.source);
    detector_ran.push_back(r.detector_ran);
    ASSERT_NE(r.source, AamTracker::Source::kLost) << "frame " << f;
    EXPECT_LT(test::mean_error_px(r.fit.landmarks, images[0].truth), 6.0f) << "frame " << f;
  }
  // Frame 0 detects; 1–3 track; frame 4 is the 4th since the detection: the
  // detector runs again, and its fit is kept only if it explains the frame
  // better than the track (on a static face either may win).
  EXPECT_EQ(sources[0], AamTracker::Source::kDetected);
  for (int f : {1, 2, 3, 5}) EXPECT_EQ(sources[static_cast<std::size_t>(f)], AamTracker::Source::kTracked) << "frame " << f;
  EXPECT_EQ(detector_ran, (std::vector<bool>{true, false, false, false, true, false}));
  // A blank frame: lost, and the next real frame is detected again.
  EXPECT_EQ(tracker.track(cv::Mat(480, 640, CV_8UC1, cv::Scalar(90))).source, AamTracker::Source::kLost);
  EXPECT_EQ(tracker.track(frame).source, AamTracker::Source::kDetected);
}

}  // namespace
}  // namespace facestream
