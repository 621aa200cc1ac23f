// The paper's chain end to end on a 50k-point sample of the Lee Perry-Smith
// scan, with a DoG AAM trained on the frontal IMM images (types 1, 2, 6 of all
// 40 subjects; needs both datasets and
// a headless GL context; llvmpipe on CPU-only machines).
#include "facestream/runtime/feature_adaptive_chain.h"

#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>

#include "facestream/aam/aam_training.h"
#include "facestream/geometry/scan.h"
#include "facestream/gpu/egl_context.h"
#include "test_support.h"

namespace facestream {
namespace {

struct ChainFixture {
  Surfels cloud;
  std::shared_ptr<const AamModel> model;
  FeatureAdaptiveChainConfig chain;
  IcAamFitter::Config fit;
  FaceDetector::Config detect;
  std::unique_ptr<EglContext> context;
  std::unique_ptr<SplatRenderer> renderer;
};

// Built once for the whole suite: training and sampling dominate its time.
ChainFixture& fixture() {
  static ChainFixture f = [] {
    ChainFixture x;
    const DataRoot root = test::data_root();
    const ScanConfig scan = ScanConfig::load(project_config_dir() / "scans" / "lee-perry-smith.yaml");
    x.cloud = sample_scan(scan, root, 50000, 1);
    const ConfigNode aam_root = ConfigNode::load_file(project_config_dir() / "aam.yaml");
    x.detect = FaceDetector::Config::from_config(aam_root.child("detect"));
    AamTrainingConfig training = AamTrainingConfig::from_config(aam_root.child("aam"));
    training.variant = FeatureVariant::kDog;
    x.fit = IcAamFitter::Config::from_config(aam_root.child("aam").child("fit"));
    FaceDetector detector(x.detect);
    std::vector<AamTrainingSample> samples;
    for (const ImmSample& s : list_imm(root.path / "imm")) {
      if (s.type == 5 || s.type == 3 || s.type == 4) continue;
      samples.push_back(load_training_sample(s.image, s.annotation, detector));
    }
    x.model = std::make_shared<const AamModel>(train_aam(samples, training));
    x.chain = FeatureAdaptiveChainConfig::load(project_config_dir() / "feature-adaptive.yaml");
    x.fit.failure_residual_rms = x.chain.fit_failure_residual_rms;
    // This model sees 120 frontal images instead of the 200 of `aam train`,
    // and the 50k-point render is softer than the 1M one: its front fit lands
    // as well (checked below by where the labels fall) but with a residual
    // of ~0.82 (confidence 0.18) instead of 0.76.
    x.chain.min_fit_confidence = 0.1f;
    x.context = std::make_unique<EglContext>();
    x.renderer = std::make_unique<SplatRenderer>(RenderConfig::load(project_config_dir() / "render.yaml"), x.context->info());
    return x;
  }();
  return f;
}

#define REQUIRE_CHAIN_DATA()                                   \
  do {                                                         \
    __extension__ FACESTREAM_REQUIRE_DATASET("imm");           \
    __extension__ FACESTREAM_REQUIRE_DATASET("lee-perry-smith"); \
  } while (0)

// Mean position of the points carrying `label`.
glm::dvec3 centroid(const Surfels& cloud, FeatureLabel label) {
  glm::dvec3 sum(0.0);
  std::size_t n = 0;
  for (std::size_t i = 0; i < cloud.size(); ++i)
    if (cloud.labels[i] == static_cast<std::uint8_t>(label)) {
      sum += glm::dvec3(cloud.positions[i]);
      ++n;
    }
  return n ? sum / static_cast<double>(n) : glm::dvec3(std::nan(""));
}

TEST(FeatureAdaptiveChain, LabelsLandOnTheScansFeatures) {
  REQUIRE_CHAIN_DATA();
  ChainFixture& f = fixture();
  FaceDetector detector(f.detect);
  const IcAamFitter fitter(f.model, f.fit);
  const FeatureLabelling l = label_features(f.cloud, f.chain, *f.renderer, fitter, detector);
  ASSERT_TRUE(l.views.front().used) << "the front view's fit must be used";
  EXPECT_GT(l.stats.points_per_label[static_cast<int>(FeatureLabel::kEyes)], 50u);
  EXPECT_GT(l.stats.points_per_label[static_cast<int>(FeatureLabel::kBrows)], 50u);
  EXPECT_GT(l.stats.points_per_label[static_cast<int>(FeatureLabel::kLips)], 50u);
  // +y is up on the bust: lips below the eyes, brows above them; eyes
  // straddle the face's midline (x ≈ 0).
  const glm::dvec3 eyes = centroid(l.cloud, FeatureLabel::kEyes);
  const glm::dvec3 brows = centroid(l.cloud, FeatureLabel::kBrows);
  const glm::dvec3 lips = centroid(l.cloud, FeatureLabel::kLips);
  EXPECT_LT(lips.y, eyes.y - 0.03);   // ~7 cm on a real face
  EXPECT_GT(brows.y, eyes.y + 0.005);
  EXPECT_NEAR(eyes.x, 0.0, 0.02);
  EXPECT_NEAR(lips.x, 0.0, 0.02);
  // Weights follow labels: 0.5 on features, 1 elsewhere.
  for (std::size_t i = 0; i < l.cloud.size(); ++i)
    ASSERT_FLOAT_EQ(l.cloud.weights[i], l.cloud.labels[i] >= 2 ? 0.5f : 1.0f);
}

TEST(FeatureAdaptiveChain, FeatureRegionsGetSeveralTimesTheDensityOfSkin) {
  REQUIRE_CHAIN_DATA();
  ChainFixture& f = fixture();
  FaceDetector detector(f.detect);
  const IcAamFitter fitter(f.model, f.fit);
  const FeatureLabelling l = label_features(f.cloud, f.chain, *f.renderer, fitter, detector);
  const ResampleConfig resample = ResampleConfig::load(project_config_dir() / "resample.yaml");
  const Surfels out = simplify_with_weights(l.cloud, {.count = 0, .ratio = 0.2}, resample);
  EXPECT_EQ(out.size(), 10000u);
  ASSERT_TRUE(out.has_labels() && out.has_weights());
  // Density = kept samples / input points of the same label (same area).
  std::array<double, 5> in{}, kept{};
  for (std::uint8_t label : l.cloud.labels) in[label] += 1;
  for (std::uint8_t label : out.labels) kept[label] += 1;
  const double feature_density = (kept[2] + kept[3] + kept[4]) / (in[2] + in[3] + in[4]);
  const double skin_density = kept[1] / in[1];
  // w = 0.5 halves the bandwidth: ~4x the areal density; the regions are thin
  // (a few bandwidths wide), so their borders pull the ratio down.
  EXPECT_GT(feature_density / skin_density, 2.5) << "feature " << feature_density << " skin " << skin_density;
}

TEST(FeatureAdaptiveChain, NoFaceInAnyViewIsADetectionError) {
  REQUIRE_CHAIN_DATA();
  ChainFixture& f = fixture();
  FaceDetector detector(f.detect);
  const IcAamFitter fitter(f.model, f.fit);
  FeatureAdaptiveChainConfig back = f.chain;
  back.front_axis = "-z";  // every camera looks at the back of the head
  EXPECT_FACESTREAM_ERROR(label_features(f.cloud, back, *f.renderer, fitter, detector), ErrorCode::kDetection,
                          "no face detected in any of the 3 rendered views");
}

TEST(FeatureAdaptiveChain, NoConvergedFitIsAFitError) {
  REQUIRE_CHAIN_DATA();
  ChainFixture& f = fixture();
  FaceDetector detector(f.detect);
  IcAamFitter::Config strict = f.fit;
  strict.failure_residual_rms = 0.01f;  // no real fit gets this close
  const IcAamFitter fitter(f.model, strict);
  EXPECT_FACESTREAM_ERROR(label_features(f.cloud, f.chain, *f.renderer, fitter, detector), ErrorCode::kFit,
                          "the AAM fit did not converge");
}

TEST(FeatureAdaptiveChain, ConfigErrorsNameTheKey) {
  const ConfigNode root = ConfigNode::parse(
      "chain:\n  front_axis: up\nfeatures: {}\n", "chain.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureAdaptiveChainConfig::from_config(root), ErrorCode::kConfig,
                          "chain.yaml:2: chain.front_axis: unknown axis 'up'");
}

}  // namespace
}  // namespace facestream
