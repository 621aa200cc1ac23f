// MonocularFaceFitter: the single-photo 2D+3D AAM on IMM's turned faces.
#include "facestream/track/monocular_face_fitter.h"

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "../aam/imm_subset.h"
#include "facestream/aam/aam_settings.h"
#include "facestream/avatar/deformable_face.h"
#include "test_support.h"

namespace facestream {
namespace {

double nme(const Landmarks& fit, const Landmarks& truth) {
  double sum = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) sum += std::hypot(fit.x[i] - truth.x[i], fit.y[i] - truth.y[i]);
  return sum / static_cast<double>(truth.size()) /
         std::hypot(truth.x[imm::kLeftEyeOuterCorner] - truth.x[imm::kRightEyeOuterCorner],
                    truth.y[imm::kLeftEyeOuterCorner] - truth.y[imm::kRightEyeOuterCorner]);
}

// The shape the model synthesises is the one it passes through: the
// similarity and parameters are recovered from 8 of the vertices alone.
TEST(AamShapeThrough, RecoversASynthesisedShapeFromSomeVertices) {
  // Ten ellipse-like 12-point shapes whose two axes vary: a model with modes.
  std::vector<Landmarks> shapes;
  for (int s = 0; s < 10; ++s) {
    Landmarks l;
    for (int i = 0; i < 12; ++i) {
      const double a = 2 * M_PI * i / 12.0;
      l.x.push_back(static_cast<float>((1.0 + 0.05 * (s % 3)) * std::cos(a)));
      l.y.push_back(static_cast<float>((0.7 + 0.04 * (s % 4)) * std::sin(a)));
    }
    shapes.push_back(l);
  }
  const ShapeModel model = ShapeModel::train(shapes, ShapeModelConfig{1.0, 4, 20});
  ASSERT_GE(model.component_count(), 1u);
  std::vector<float> p(model.component_count(), 0.0f);
  p[0] = 0.5f * std::sqrt(model.eigenvalues()[0]);
  const Landmarks truth = Landmarks::from_interleaved(model.synthesize(Similarity{80.0f, 10.0f, 320.0f, 240.0f}, p));
  std::vector<glm::dvec2> targets(12, glm::dvec2(std::nan("")));
  for (int i = 0; i < 8; ++i) targets[static_cast<std::size_t>(i)] = {truth.x[static_cast<std::size_t>(i)], truth.y[static_cast<std::size_t>(i)]};
  Landmarks out;
  ASSERT_TRUE(aam_shape_through(model, targets, 3.0f, out));
  // The 4 free vertices too; the ridge on the parameters pulls the shape
  // towards the mean by a fraction of a pixel at this 80 px scale.
  for (std::size_t i = 0; i < 12; ++i) {
    EXPECT_NEAR(out.x[i], truth.x[i], 0.5) << i;
    EXPECT_NEAR(out.y[i], truth.y[i], 0.5) << i;
  }
  targets[7] = glm::dvec2(std::nan(""));  // 7 targets: too few
  EXPECT_FALSE(aam_shape_through(model, targets, 3.0f, out));
}

TEST(MonocularFitConfig, RejectsBadValuesNamingTheKey) {
  const ConfigNode a = ConfigNode::parse("monocular:\n  restart_yaws_deg: [0, 95]\n", "aam-monocular.yaml");
  EXPECT_FACESTREAM_ERROR(MonocularFitConfig::from_config(a.child("monocular")), ErrorCode::kConfig, "restart_yaws_deg");
  const ConfigNode b = ConfigNode::parse("monocular:\n  passes: 5\n", "aam-monocular.yaml");
  EXPECT_FACESTREAM_ERROR(MonocularFitConfig::from_config(b.child("monocular")), ErrorCode::kConfig, "passes");
  const ConfigNode c = ConfigNode::parse("monocular:\n  constraint_weigth: 1\n", "aam-monocular.yaml");
  EXPECT_FACESTREAM_ERROR(MonocularFitConfig::from_config(c.child("monocular")), ErrorCode::kConfig, "constraint_weigth");
}

// IMM's real turned faces (types 3 and 4, about 30° of yaw) of four people
// the AAM never saw, fitted by the 2D AAM from the Viola–Jones box and by
// the monocular 2D+3D fit (configs/aam-monocular.yaml). (1) The 3D fit turns
// the head the way the photo does: type 3 to the image's left (yaw < 0),
// type 4 to its right. (2) The 2D+3D shape is closer to the truth than the
// 2D AAM's on average (on one photo either may win: a start is chosen by its
// appearance residual, not its error). (3) The winning start's 3D face
// projects onto its AAM shape (the constraint held them together).
TEST(MonocularFaceFitter, TurnsTheHeadAndFitsImmRotatedFacesBetterThanThe2dAam) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  (void)FACESTREAM_REQUIRE_DATASET("ict-facekit");
  const AamSettings settings = AamSettings::load(project_config_dir() / "aam.yaml");
  FaceDetector detector(settings.detect);
  // A DoG model of subjects 11-30 (every training type; 100 photos).
  AamTrainingConfig training = settings.training;
  training.variant = FeatureVariant::kDog;
  auto aam = std::make_shared<const AamModel>(
      train_aam(test::as_training_detected(test::load_imm(imm, 11, 30, {1, 2, 3, 4, 6}), detector), training));
  FaceModelConfig face_config;
  face_config.model = FaceModelConfig::Model::kIct;
  face_config.points = 1000;
  face_config.texture_px = 128;
  const DeformableFaceModel face(face_config, 1, std::nullopt, test::data_root());
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "aam-monocular.yaml");
  const MonocularFaceFitter fitter(aam, settings.fit, face.landmark_model(),
                                   ExpressionFitter::Config::from_config(root.child("fit")),
                                   MonocularFitConfig::from_config(root.child("monocular")));

  double sum_2d = 0, sum_3d = 0;
  int n = 0;
  for (const test::ImmImage& im : test::load_imm(imm, 31, 34, {3, 4})) {
    std::optional<cv::Rect2f> box;
    for (const cv::Rect2f& b : detector.detect(im.gray))
      if (detection_matches_shape(b, im.truth)) box = b;
    ASSERT_TRUE(box) << im.sample.stem();
    const MonocularFit m = fitter.fit(im.gray, *box);
    ASSERT_TRUE(m.fitted_3d) << im.sample.stem();
    ASSERT_EQ(m.aam.landmarks.size(), im.truth.size());
    const double e2 = nme(m.first.landmarks, im.truth), e3 = nme(m.aam.landmarks, im.truth);
    std::printf("[ figures ] %s: NME 2D %.4f, 2D+3D %.4f (start %d of %zu), yaw %.1f deg\n", im.sample.stem().c_str(), e2,
                e3, m.hypothesis, m.starts.size(), m.yaw_deg);
    // The sign only: the fitted yaw is 5-18° where IMM says about 30°.
    if (im.sample.type == 3) {
      EXPECT_LT(m.yaw_deg, 0.0) << im.sample.stem();
    } else {
      EXPECT_GT(m.yaw_deg, 0.0) << im.sample.stem();
    }
    // (3): RMS over the tied vertices, relative to the projected outer-eye-corner distance.
    double sq = 0;
    int tied = 0;
    for (std::size_t i = 0; i < m.aam.landmarks.size(); ++i)
      if (const int l = fitter.links().vertex_landmark[i]; l >= 0) {
        const glm::dvec2 d = glm::dvec2(m.aam.landmarks.x[i], m.aam.landmarks.y[i]) - m.model_px[static_cast<std::size_t>(l)];
        sq += glm::dot(d, d);
        ++tied;
      }
    const double disagreement = std::sqrt(sq / tied) / glm::length(m.model_px[36] - m.model_px[45]);
    std::printf("[ figures ] %s: AAM - 3D projection %.3f of the eye-corner distance\n", im.sample.stem().c_str(), disagreement);
    EXPECT_LT(disagreement, 0.12) << im.sample.stem();
    sum_2d += e2;
    sum_3d += e3;
    ++n;
  }
  ASSERT_EQ(n, 8);
  std::printf("[ figures ] IMM 31-34 rotated: mean NME 2D AAM %.4f, 2D+3D %.4f\n", sum_2d / n, sum_3d / n);
  EXPECT_LT(sum_3d, sum_2d);
}

}  // namespace
}  // namespace facestream
