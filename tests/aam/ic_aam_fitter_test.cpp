// IcAamFitter: project-out inverse compositional fitting on IMM.
#include "facestream/aam/ic_aam_fitter.h"

#include <algorithm>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <random>

#include <gtest/gtest.h>

#include "imm_subset.h"
#include "test_support.h"

namespace facestream {
namespace {

TEST(IcAamFitter, RecoversAKnownShapeOnATrainingImage) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto images = test::load_imm(imm, 1, 8, {1, 2, 3, 4, 6});
  AamTrainingConfig c;
  c.variant = FeatureVariant::kIgo;
  // Keep every shape mode of the 40 training shapes, so the ground truth
  // is representable and the test measures the fitter, not the PCA.
  c.shape.retained_variance = 1.0;
  c.shape.max_components = 39;
  c.appearance_retained_variance = 1.0;
  // Plain project-out (no shape prior): on an image whose shape and
  // appearance the model spans, M&B's algorithm itself must converge; the
  // prior only helps unseen faces. (With 95% of the appearance variance kept,
  // the unmodelled 5% biases the fixed point by ~2 px even here.)
  c.appearance_residual_variance = 0.0;
  auto model = std::make_shared<const AamModel>(train_aam(test::as_training(images), c));
  IcAamFitter::Config fc;
  fc.convergence_px = 0.01f;
  fc.max_iterations_per_level = 100;
  // With every mode kept, the last modes have near-zero variance, so any
  // real shape is far out by Mahalanobis distance: judge by residual here.
  fc.failure_shape_mahalanobis = 1e4f;
  const IcAamFitter fitter(model, fc);
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  for (int idx : {0, 12, 31}) {
    const auto& im = images[idx];
    // Perturb: 4% scale, 0.04 rad, (5, -4) px, plus 1.5 px shape noise per point.
    std::vector<float> xy = im.truth.interleaved();
    float cx = 0, cy = 0;
    for (std::size_t i = 0; i < xy.size(); i += 2) cx += xy[i], cy += xy[i + 1];
    cx /= 58, cy /= 58;
    const Similarity t{1.04f * std::cos(0.04f), 1.04f * std::sin(0.04f), 0, 0};
    for (std::size_t i = 0; i < xy.size(); i += 2) {
      float p[2] = {xy[i] - cx, xy[i + 1] - cy};
      t.apply(p);
      xy[i] = p[0] + cx + 5.0f + 1.5f * noise(rng);
      xy[i + 1] = p[1] + cy - 4.0f + 1.5f * noise(rng);
    }
    const Landmarks start = Landmarks::from_interleaved(xy);
    const float before = test::mean_error_px(start, im.truth);
    const AamFitResult r = fitter.fit(im.gray, start);
    ASSERT_FALSE(r.landmarks.empty());
    const float after = test::mean_error_px(r.landmarks, im.truth);
    EXPECT_LT(after, 1.0f) << im.sample.stem() << ": " << before << " px -> " << after << " px";
    EXPECT_GT(r.iterations, 0);
    EXPECT_EQ(r.shape_params.size(), model->shape.component_count());
    EXPECT_EQ(r.appearance_params.size(), model->levels[0].appearance_components());
    EXPECT_FALSE(r.failed);
    EXPECT_GT(r.confidence, 0.0f);
  }
}

// The shape prior's centre (AamShapeConstraint::prior_at_start). Started at
// the true shape of unseen faces far from the mean, a fit under a passive
// constraint (every K 0) with the prior at the mean shape is drawn towards
// the mean, so its shape parameters shrink and it leaves the truth; with the
// prior at the start it stays closer to the truth and keeps more of the
// shape's distance from the mean. This is what lets the 2D+3D tracker's
// AAMs follow an expression instead of shrinking it towards neutral.
TEST(IcAamFitter, APriorAtTheStartKeepsAShapeThatThePriorAtTheMeanShrinks) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto training = test::load_imm(imm, 1, 10, {1, 3, 4, 5});
  const auto images = test::load_imm(imm, 11, 20, {1, 3, 4, 5});  // faces the model has not seen
  AamTrainingConfig c;
  c.variant = FeatureVariant::kIntensity;
  auto model = std::make_shared<const AamModel>(train_aam(test::as_training(training), c));
  const IcAamFitter fitter(model, IcAamFitter::Config{});
  // The four faces furthest from the mean shape.
  std::vector<std::pair<float, std::size_t>> far;
  for (std::size_t i = 0; i < images.size(); ++i) {
    Similarity pose;
    std::vector<float> p(model->shape.component_count());
    model->shape.decompose(images[i].truth.interleaved(), pose, p);
    far.emplace_back(model->shape.mahalanobis(p), i);
  }
  std::sort(far.rbegin(), far.rend());
  float error_mean = 0, error_start = 0, distance_mean = 0, distance_start = 0, distance_truth = 0;
  for (int k = 0; k < 4; ++k) {
    const test::ImmImage& im = images[far[static_cast<std::size_t>(k)].second];
    AamShapeConstraint passive{im.truth, std::vector<float>(im.truth.size(), 0.0f)};
    const AamFitResult at_mean = fitter.fit(im.gray, im.truth, -1, &passive);
    passive.prior_at_start = true;
    const AamFitResult at_start = fitter.fit(im.gray, im.truth, -1, &passive);
    ASSERT_FALSE(at_mean.landmarks.empty());
    ASSERT_FALSE(at_start.landmarks.empty());
    error_mean += test::mean_error_px(at_mean.landmarks, im.truth) / 4;
    error_start += test::mean_error_px(at_start.landmarks, im.truth) / 4;
    distance_mean += model->shape.mahalanobis(at_mean.shape_params) / 4;
    distance_start += model->shape.mahalanobis(at_start.shape_params) / 4;
    distance_truth += far[static_cast<std::size_t>(k)].first / 4;
  }
  std::printf("started at the truth, mean of 4 faces: prior at the mean %.2f px, %.2f sigma from the mean shape; "
              "at the start %.2f px, %.2f sigma (truth %.2f sigma)\n",
              error_mean, distance_mean, error_start, distance_start, distance_truth);
  EXPECT_LT(error_start, error_mean);
  EXPECT_GT(distance_start, distance_mean);
}

// A one-level model with a 40-px mean shape: trains in milliseconds, for
// tests of the fitter's contract rather than its accuracy.
std::shared_ptr<const AamModel> small_model(const std::vector<test::ImmImage>& images) {
  AamTrainingConfig c;
  c.levels = 1;
  c.mean_shape_width_px = 40;
  return std::make_shared<const AamModel>(train_aam(test::as_training(images), c));
}

// AamShapeConstraint::prior_scale: 1 is the trained prior exactly, and a
// negative or NaN scale is a precondition error. (What a weaker prior does
// is measured where it is used: on IMM's own unseen faces, with no 3D face
// to tie them, a tenth of the prior lets the generic model drift, 6.8 ->
// 8.3 px from a half-expressed start; MultiViewTracker's joint passes keep
// their AAMs on the 3D face.)
TEST(IcAamFitter, ThePriorScaleIsOneAsTrainedAndMustBeNonNegative) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto images = test::load_imm(imm, 1, 3, {1, 2, 6});
  const IcAamFitter fitter(small_model(images), IcAamFitter::Config{});
  const test::ImmImage& im = images[0];
  AamShapeConstraint constraint{im.truth, std::vector<float>(im.truth.size(), 0.2f)};
  constraint.prior_at_start = true;
  const AamFitResult trained = fitter.fit(im.gray, im.truth, -1, &constraint);
  constraint.prior_scale = 1.0f;
  const AamFitResult one = fitter.fit(im.gray, im.truth, -1, &constraint);
  ASSERT_FALSE(trained.landmarks.empty());
  EXPECT_EQ(trained.landmarks.x, one.landmarks.x);
  EXPECT_EQ(trained.landmarks.y, one.landmarks.y);
  constraint.prior_scale = -0.5f;
  EXPECT_THROW(fitter.fit(im.gray, im.truth, -1, &constraint), std::invalid_argument);
  constraint.prior_scale = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(fitter.fit(im.gray, im.truth, -1, &constraint), std::invalid_argument);
}

TEST(IcAamFitter, EmptyOrGreyImageIsAFailedFitNotACrash) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const auto images = test::load_imm(imm, 1, 3, {1, 2, 6});
  const IcAamFitter fitter(small_model(images), IcAamFitter::Config{});
  const AamFitResult empty = fitter.fit(cv::Mat(), images[0].truth);
  EXPECT_EQ(empty.status, AamFitStatus::kFailed);
  EXPECT_TRUE(empty.failed);
  const cv::Mat grey(480, 640, CV_8UC1, cv::Scalar(128));
  const AamFitResult flat = fitter.fit(grey, images[0].truth);
  EXPECT_EQ(flat.status, AamFitStatus::kFailed);
  EXPECT_TRUE(flat.failed);
  EXPECT_TRUE(fitter.fit_from_box(grey, cv::Rect2f(200, 150, 200, 200)).failed);
  // A shape far outside the image: nothing to sample, still no crash.
  Landmarks away = images[0].truth;
  for (auto& x : away.x) x += 5000;
  EXPECT_TRUE(fitter.fit(images[0].gray, away).failed);
  EXPECT_THROW(fitter.fit(images[0].gray, Landmarks{}), std::invalid_argument);
}

TEST(IcAamFitterConfig, RejectsBadValuesNamingTheKey) {
  const ConfigNode n = ConfigNode::parse("fit:\n  init_hypotheses: 2\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(IcAamFitter::Config::from_config(n.child("fit")), ErrorCode::kConfig, "init_hypotheses");
}

}  // namespace
}  // namespace facestream
