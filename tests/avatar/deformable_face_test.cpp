// Tests of DeformableFaceModel: the deformed points agree with the neutral
// model and with the landmarks, the landmark model is what the expression
// fitter needs (it recovers known weights and pose from the real ICT
// landmarks), identities change the face, errors name the fault. Tests that
// need the ICT FaceKit and IMM datasets skip without them; the procedural
// head is tested without data.
#include "facestream/avatar/deformable_face.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <memory>
#include <numeric>
#include <random>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>
#include <gtest/gtest.h>

#include "facestream/avatar/expression_fitter.h"
#include "facestream/replay/virtual_rig.h"
#include "head_rotation.h"
#include "test_support.h"

namespace facestream {
namespace {

using test::kDeg;
using test::kPi;
constexpr std::size_t kChin = 8;  // iBUG 8: the chin (ICT vertex 966)

RigConfig::Face ict_face(std::size_t points, int texture_px = 256) {
  RigConfig::Face f;
  f.model = RigConfig::Face::Model::kIct;
  f.points = points;
  f.texture_px = texture_px;  // the colour is not under test: a small texture loads faster
  return f;
}

// One model per configuration and process (loading all 53 shapes takes seconds).
const DeformableFaceModel& cached_model(std::size_t points, std::optional<DeformableFaceModel::Identity> identity = {}) {
  static std::map<std::pair<std::size_t, int>, std::unique_ptr<DeformableFaceModel>> cache;
  const std::pair key{points, identity ? identity->index : -1};
  auto& slot = cache[key];
  if (!slot) slot = std::make_unique<DeformableFaceModel>(ict_face(points), 7, identity, test::data_root());
  return *slot;
}

#define REQUIRE_ICT()                         \
  do {                                        \
    (void)FACESTREAM_REQUIRE_DATASET("ict-facekit"); \
    (void)FACESTREAM_REQUIRE_DATASET("imm");  \
  } while (0)

std::size_t shape_index(const DeformableFaceModel& m, const std::string& name) {
  const auto& names = m.expression_names();
  const auto it = std::find(names.begin(), names.end(), name);
  EXPECT_NE(it, names.end()) << name;
  return static_cast<std::size_t>(it - names.begin());
}

using test::axis_angle;
using test::head_rotation;
using test::rotation_error_deg;

// The known expression of the fitting tests: eight shapes at weights in (0, 1).
std::vector<float> known_weights(const DeformableFaceModel& m) {
  std::vector<float> w(m.expression_names().size(), 0.0f);
  const std::vector<std::pair<std::string, float>> set = {
      {"jawOpen", 0.45f},       {"mouthSmile_L", 0.6f}, {"browInnerUp_L", 0.35f}, {"eyeBlink_L", 0.7f},
      {"mouthFunnel", 0.25f},   {"browDown_R", 0.4f},   {"eyeSquint_R", 0.3f},    {"mouthLowerDown_R", 0.5f}};
  for (const auto& [name, value] : set) w[shape_index(m, name)] = value;
  return w;
}

// Largest landmark displacement of each shape at weight 1, metres.
std::vector<double> landmark_motion(const LandmarkBlendshapeModel& lm) {
  std::vector<double> motion;
  for (const auto& d : lm.deltas) {
    double worst = 0;
    for (const glm::dvec3& x : d) worst = std::max(worst, glm::length(x));
    motion.push_back(worst);
  }
  return motion;
}

constexpr double kObservableM = 0.001;  // shapes that move no landmark by 1 mm are not judged

// Prints per-shape errors; returns the mean absolute error over observable shapes.
double report_weights(const char* what, const LandmarkBlendshapeModel& lm, const std::vector<float>& truth,
                      const std::vector<float>& fit, double tolerance) {
  const std::vector<double> motion = landmark_motion(lm);
  double sum = 0;
  int observable = 0;
  std::string skipped;
  std::printf("%s: per-shape |fit - truth| (landmark motion at weight 1)\n", what);
  for (std::size_t k = 0; k < truth.size(); ++k) {
    const double e = std::abs(fit[k] - truth[k]);
    if (motion[k] < kObservableM) {
      skipped += " " + lm.names[k];
      continue;
    }
    ++observable;
    sum += e;
    if (truth[k] != 0.0f || e > tolerance)
      std::printf("  %-18s truth %.3f fit %.4f error %.2e (%.1f mm)\n", lm.names[k].c_str(), truth[k], fit[k], e,
                  1000 * motion[k]);
  }
  const auto least = std::min_element(motion.begin(), motion.end()) - motion.begin();
  std::printf("  not judged (no landmark moves 1 mm):%s (least-seen shape: %s, %.2f mm)\n",
              skipped.empty() ? " none" : skipped.c_str(), lm.names[static_cast<std::size_t>(least)].c_str(),
              1000 * motion[static_cast<std::size_t>(least)]);
  std::printf("  mean |error| over %d observable shapes: %.2e\n", observable, sum / observable);
  return sum / observable;
}

// (1) the schema is ICT's 53 ARKit names in vertex_indices.json's order
// (the rig's ground truth); (2) all-zero weights reproduce neutral_points()
// bit for bit, colours and radii included, for every point.
TEST(DeformableFace, ZeroWeightsGiveTheNeutralPoints) {
  REQUIRE_ICT();
  const DeformableFaceModel& m = cached_model(40000);
  ASSERT_EQ(m.expression_names().size(), 53u);
  EXPECT_EQ(m.expression_names().front(), "browDown_L");
  EXPECT_EQ(m.expression_names()[26], "jawOpen");
  EXPECT_EQ(m.expression_names().back(), "noseSneer_R");
  EXPECT_EQ(m.point_count(), 40000u);
  EXPECT_NE(m.description().find("ict-facekit"), std::string::npos) << m.description();
  const Surfels& n = m.neutral_points();
  ASSERT_EQ(n.size(), 40000u);
  ASSERT_TRUE(n.has_normals() && n.has_colors() && n.has_radii());

  std::vector<std::uint32_t> all(m.point_count());
  std::iota(all.begin(), all.end(), 0u);
  Surfels out;
  m.deform(std::vector<float>(53, 0.0f), all, out);
  EXPECT_EQ(out.positions, n.positions);
  EXPECT_EQ(out.normals, n.normals);
  EXPECT_EQ(out.colors, n.colors);
  EXPECT_EQ(out.radii, n.radii);
  EXPECT_NO_THROW(out.validate());
}

// jawOpen = 1 lowers the chin landmark by a jaw's opening (1–4 cm, mostly
// down, little sideways), landmarks() agrees with landmark_model(), and the
// dense points move with it: the point nearest the neutral chin follows
// within 1 mm (it is up to ~1 mm from the vertex, on the same skin).
TEST(DeformableFace, JawOpenLowersTheChin) {
  REQUIRE_ICT();
  const DeformableFaceModel& m = cached_model(40000);
  std::vector<float> w(53, 0.0f);
  w[shape_index(m, "jawOpen")] = 1.0f;
  const auto neutral = m.landmarks(std::vector<float>(53, 0.0f));
  const auto open = m.landmarks(w);
  const glm::vec3 move = open[kChin] - neutral[kChin];
  std::printf("jawOpen = 1 moves the chin (iBUG 8) by (%.1f, %.1f, %.1f) mm, |d| = %.1f mm\n", 1000 * move.x,
              1000 * move.y, 1000 * move.z, 1000 * glm::length(move));
  EXPECT_LT(move.y, -0.010f);
  EXPECT_GT(move.y, -0.040f);
  EXPECT_LT(std::abs(move.x), 0.002f);

  const auto model = m.landmark_model().landmarks(w);
  for (std::size_t l = 0; l < 68; ++l) EXPECT_LT(glm::length(glm::dvec3(open[l]) - model[l]), 1e-6) << l;

  const Surfels& n = m.neutral_points();
  std::uint32_t nearest = 0;
  for (std::uint32_t i = 0; i < n.size(); ++i)
    if (glm::length(n.positions[i] - neutral[kChin]) < glm::length(n.positions[nearest] - neutral[kChin])) nearest = i;
  const std::uint32_t sample[] = {nearest};
  Surfels out;
  m.deform(w, sample, out);
  const glm::vec3 point_move = out.positions[0] - n.positions[nearest];
  std::printf("the nearest point (%.2f mm from the vertex) moves by |d| = %.1f mm\n",
              1000 * glm::length(n.positions[nearest] - neutral[kChin]), 1000 * glm::length(point_move));
  EXPECT_LT(glm::length(point_move - move), 0.001f);
}

// The model is linear at its landmarks: for random weights (also outside
// [0, 1], which landmarks() does not clamp) landmarks() equals
// LandmarkBlendshapeModel::landmarks to 1e-6 m.
TEST(DeformableFace, LandmarkModelAgreesWithLandmarks) {
  REQUIRE_ICT();
  const DeformableFaceModel& m = cached_model(40000);
  const LandmarkBlendshapeModel lm = m.landmark_model();
  ASSERT_EQ(lm.landmark_count(), 68u);
  ASSERT_EQ(lm.shape_count(), 53u);
  EXPECT_EQ(lm.names, m.expression_names());
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.5f, 1.5f);
  double worst = 0;
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<float> w(53);
    for (float& x : w) x = u(rng);
    const auto a = m.landmarks(w);
    const auto b = lm.landmarks(w);
    for (std::size_t l = 0; l < 68; ++l) worst = std::max(worst, glm::length(glm::dvec3(a[l]) - b[l]));
  }
  std::printf("worst landmark disagreement over 20 random weight vectors: %.2e m\n", worst);
  EXPECT_LT(worst, 1e-6);
}

// Timing at the rig's density: 150k points, 40k requested samples, for
// one, eight and all 53 shapes non-zero. Printed, not asserted (a shared
// 2-core machine). Also: the deformed normals stay unit length.
TEST(DeformableFace, DeformTiming) {
  REQUIRE_ICT();
  const auto t0 = std::chrono::steady_clock::now();
  const DeformableFaceModel& m = cached_model(150000);
  std::printf("loading 53 shapes + 150k points: %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  std::vector<std::uint32_t> samples(40000);
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::uint32_t> pick(0, static_cast<std::uint32_t>(m.point_count() - 1));
  for (auto& s : samples) s = pick(rng);
  std::sort(samples.begin(), samples.end());  // as a simplifier's selection would be

  std::vector<float> one(53, 0.0f), eight = known_weights(m), all(53);
  one[shape_index(m, "jawOpen")] = 0.5f;
  std::uniform_real_distribution<float> u(0.05f, 0.95f);
  for (float& x : all) x = u(rng);
  Surfels out;
  for (const auto& [label, w] : {std::pair{"1 shape", &one}, std::pair{"8 shapes", &eight}, std::pair{"53 shapes", &all}}) {
    m.deform(*w, samples, out);  // warm-up, sizes out
    constexpr int kRuns = 10;
    const auto start = std::chrono::steady_clock::now();
    for (int r = 0; r < kRuns; ++r) m.deform(*w, samples, out);
    const double ms = 1000 * std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / kRuns;
    std::printf("deform, 150k-point model, 40k samples, %s non-zero: %.2f ms\n", label, ms);
    ::testing::Test::RecordProperty(std::string("deform_ms_") + label, std::to_string(ms));
    ASSERT_EQ(out.size(), samples.size());
    for (const glm::vec3& n : out.normals) ASSERT_NEAR(glm::length(n), 1.0f, 1e-5f);
  }
}

// The expression fitter on the real ICT landmarks, 3D: from exact world
// landmarks of a known expression (eight shapes, weights in (0, 1)) and
// head pose (yaw 15°, pitch −8°, roll 5°, shifted 2 cm), with λ = λ_t = 0
// it recovers the weights within 1e-3 on every shape the 68 landmarks see
// and the rotation within 0.01°. Shapes that move no landmark by 1 mm at
// weight 1 would be printed and not judged; on ICT FaceKit there are none
// (the least-seen, eyeSquint and eyeLook*, still move an eyelid
// landmark by 2.3 mm; cheekPuff_L moves a mouth corner by 14 mm).
TEST(DeformableFace, FitterRecoversKnownExpression3d) {
  REQUIRE_ICT();
  const DeformableFaceModel& m = cached_model(40000);
  const LandmarkBlendshapeModel lm = m.landmark_model();
  const std::vector<float> truth = known_weights(m);
  const glm::dmat3 R = head_rotation(15, -8, 5);
  const glm::dvec3 t(0.01, -0.02, 0.015);
  Landmarks3d obs;
  for (const glm::dvec3& x : lm.landmarks(truth)) obs.points.push_back(R * x + t);

  ExpressionFitter::Config config;
  config.regularization = 0;
  config.temporal_smoothing = 0;
  config.iterations = 100;
  config.tolerance = 1e-9;
  ExpressionFitter fitter(lm, config);
  const ExpressionFit fit = fitter.fit_3d(obs);
  const double rot = rotation_error_deg(fit.head_R, R);
  std::printf("fit_3d: %d iterations, converged %d, rms %.2e m, rotation error %.2e deg, translation error %.2e m\n",
              fit.iterations, fit.converged, fit.rms_residual, rot, glm::length(fit.head_t - t));
  report_weights("fit_3d", lm, truth, fit.weights, 1e-3);
  const std::vector<double> motion = landmark_motion(lm);
  for (std::size_t k = 0; k < truth.size(); ++k)
    if (motion[k] >= kObservableM) {
      EXPECT_NEAR(fit.weights[k], truth[k], 1e-3) << lm.names[k];
    }
  EXPECT_LT(rot, 0.01);
  EXPECT_LT(glm::length(fit.head_t - t), 1e-4);
}

// The same expression seen by camera 0 of the shipped stereo rig
// (configs/rig-2cam.yaml: 640×480, 36° vertical field of view, 0.55 m, lens
// distortion) with 0.5 px Gaussian noise on every landmark: fit_2d with the
// default regularisation gets the observable weights within 0.1 on average
// and the head rotation within 1°, on each of five noise draws.
TEST(DeformableFace, FitterRecoversKnownExpression2d) {
  REQUIRE_ICT();
  const DeformableFaceModel& m = cached_model(40000);
  const LandmarkBlendshapeModel lm = m.landmark_model();
  const std::vector<float> truth = known_weights(m);
  const PinholeCamera pc = rig_cameras(RigConfig::load(project_config_dir() / "rig-2cam.yaml")).at(0);
  MonoCamera cam;
  cam.K = cv::Matx33d(pc.fx, 0, pc.cx, 0, pc.fy, pc.cy, 0, 0, 1);
  cam.distortion.assign(pc.distortion.begin(), pc.distortion.end());
  cam.R = pc.R;
  cam.t = pc.t;
  // The rig's world: the head pivot at the origin, the face looking down +z towards the cameras.
  const glm::dmat3 R = head_rotation(15, -8, 5);
  const glm::dvec3 t = glm::dvec3(m.pivot()) + glm::dvec3(0.01, -0.01, 0.02);
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.5);
  for (int draw = 0; draw < 5; ++draw) {
    Landmarks2d obs;
    for (const glm::dvec3& x : lm.landmarks(truth)) {
      const auto uv = project(cam, R * x + t);
      ASSERT_TRUE(uv.has_value());
      obs.pixels.push_back(*uv + glm::dvec2(noise(rng), noise(rng)));
    }
    ExpressionFitter fitter(lm);  // default config: λ = 1e-3
    const ExpressionFit fit = fitter.fit_2d(obs, cam);
    const double rot = rotation_error_deg(fit.head_R, R);
    std::printf("fit_2d draw %d: %d iterations, rms %.2f px, rotation error %.3f deg, translation error %.1f mm\n", draw,
                fit.iterations, fit.rms_residual, rot, 1000 * glm::length(fit.head_t - t));
    const double mean = report_weights("fit_2d", lm, truth, fit.weights, 0.1);
    EXPECT_LE(mean, 0.1) << "draw " << draw;
    EXPECT_LT(rot, 1.0) << "draw " << draw;
  }
}

// An identity shape changes the neutral face (some landmark moves > 1 mm),
// and expressions still apply on top of it (same deltas: jawOpen moves the
// chin landmark by the same vector).
TEST(DeformableFace, IdentityChangesTheNeutral) {
  REQUIRE_ICT();
  const DeformableFaceModel& generic = cached_model(40000);
  const DeformableFaceModel& other = cached_model(40000, DeformableFaceModel::Identity{0, 1.0f});
  EXPECT_NE(other.description().find("identity000"), std::string::npos) << other.description();
  const std::vector<float> zero(53, 0.0f);
  const auto a = generic.landmarks(zero), b = other.landmarks(zero);
  double worst = 0;
  for (std::size_t l = 0; l < 68; ++l) worst = std::max(worst, double(glm::length(a[l] - b[l])));
  std::printf("identity000 moves the neutral landmarks by up to %.2f mm\n", 1000 * worst);
  EXPECT_GT(worst, 0.001);
  std::vector<float> w = zero;
  w[shape_index(generic, "jawOpen")] = 1.0f;
  const glm::vec3 da = generic.landmarks(w)[kChin] - a[kChin], db = other.landmarks(w)[kChin] - b[kChin];
  EXPECT_LT(glm::length(da - db), 1e-6f);
}

// The identity named in the face config (pipeline.model.identity, as
// rig.face.identity) gives the same face as the argument; naming two
// different ones is Error(kConfig), before any file is read.
TEST(DeformableFace, IdentityFromTheFaceConfig) {
  REQUIRE_ICT();
  RigConfig::Face face = ict_face(5000);
  face.identity = 0;
  const DeformableFaceModel from_config(face, 7, std::nullopt, test::data_root());
  // The landmarks are mesh vertices: the sampling density does not change them.
  const DeformableFaceModel& from_argument = cached_model(40000, DeformableFaceModel::Identity{0, 1.0f});
  EXPECT_EQ(from_config.description(), from_argument.description());
  const std::vector<float> zero(53, 0.0f);
  const auto a = from_config.landmarks(zero), b = from_argument.landmarks(zero);
  for (std::size_t l = 0; l < 68; ++l) EXPECT_EQ(a[l], b[l]) << "landmark " << l;
  EXPECT_FACESTREAM_ERROR(DeformableFaceModel(face, 7, DeformableFaceModel::Identity{3, 1.0f}, test::data_root()),
                          ErrorCode::kConfig, "given twice");
}

// Identity indices outside 0 … 9 and non-finite weights are Error(kInput),
// before any file is read; an identity with the procedural head as well.
TEST(DeformableFace, InvalidIdentityIsAnError) {
  REQUIRE_ICT();
  EXPECT_FACESTREAM_ERROR(DeformableFaceModel(ict_face(5000), 1, DeformableFaceModel::Identity{10, 1.0f}, test::data_root()),
                          ErrorCode::kInput, "0 … 9");
  EXPECT_FACESTREAM_ERROR(DeformableFaceModel(ict_face(5000), 1, DeformableFaceModel::Identity{-1, 1.0f}, test::data_root()),
                          ErrorCode::kInput, "0 … 9");
  EXPECT_FACESTREAM_ERROR(
      DeformableFaceModel(ict_face(5000), 1, DeformableFaceModel::Identity{0, std::nanf("")}, test::data_root()),
      ErrorCode::kInput, "finite");
  RigConfig::Face procedural = ict_face(5000);
  procedural.model = RigConfig::Face::Model::kProcedural;
  EXPECT_FACESTREAM_ERROR(DeformableFaceModel(procedural, 1, DeformableFaceModel::Identity{0, 1.0f}, test::data_root()),
                          ErrorCode::kInput, "procedural");
}

// face.model ict with a data root that lacks the datasets: Error(kData)
// naming the dataset.
TEST(DeformableFace, MissingDatasetIsADataError) {
  const DataRoot empty{test::temp_dir("no-data"), "test"};
  EXPECT_FACESTREAM_ERROR(DeformableFaceModel(ict_face(5000), 1, std::nullopt, empty), ErrorCode::kData, "ict-facekit");
}

// The procedural head (no data needed): its one shape, jawOpen, lowers the
// chin; zero weights give the neutral points; a wrong weight count, a
// non-finite weight and an out-of-range sample are Error(kInput) and leave
// the output alone.
TEST(DeformableFace, ProceduralHeadDeformsAndChecksItsInput) {
  RigConfig::Face f;
  f.model = RigConfig::Face::Model::kProcedural;
  f.points = 20000;
  const DeformableFaceModel m(f, 2, std::nullopt, test::data_root());
  EXPECT_EQ(m.description(), "procedural");
  ASSERT_EQ(m.expression_names(), std::vector<std::string>{"jawOpen"});
  ASSERT_EQ(m.point_count(), 20000u);
  EXPECT_EQ(m.landmark_model().shape_count(), 1u);

  std::vector<std::uint32_t> all(m.point_count());
  std::iota(all.begin(), all.end(), 0u);
  Surfels out;
  m.deform(std::vector<float>{0.0f}, all, out);
  EXPECT_EQ(out.positions, m.neutral_points().positions);
  EXPECT_EQ(out.normals, m.neutral_points().normals);
  const float open[] = {1.0f};
  EXPECT_LT(m.landmarks(open)[kChin].y, m.landmarks(std::vector<float>{0.0f})[kChin].y - 0.005f);

  const Surfels before = out;
  EXPECT_FACESTREAM_ERROR(m.deform(std::vector<float>{0.0f, 0.0f}, all, out), ErrorCode::kInput, "2 weights");
  EXPECT_FACESTREAM_ERROR(m.deform(std::vector<float>{INFINITY}, all, out), ErrorCode::kInput, "not finite");
  const std::uint32_t bad[] = {0, 20000};
  EXPECT_FACESTREAM_ERROR(m.deform(std::vector<float>{0.0f}, bad, out), ErrorCode::kInput, "index 20000");
  EXPECT_EQ(out.positions, before.positions);
  EXPECT_FACESTREAM_ERROR(m.landmarks(std::vector<float>{}), ErrorCode::kInput, "0 weights");
}

}  // namespace
}  // namespace facestream
