// LandmarkFusion on synthetic data: a known head pose and 58 known model
// points projected into calibrated, distorted cameras must come back.
#include "facestream/track/landmark_fusion.h"

#include <cmath>
#include <random>

#include <glm/gtc/matrix_transform.hpp>
#include <gtest/gtest.h>

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;

glm::dmat3 rotation(double yaw_deg, double pitch_deg, double roll_deg) {
  const glm::dmat4 m = glm::rotate(glm::dmat4(1.0), yaw_deg * kPi / 180, glm::dvec3(0, 1, 0)) *
                       glm::rotate(glm::dmat4(1.0), pitch_deg * kPi / 180, glm::dvec3(1, 0, 0)) *
                       glm::rotate(glm::dmat4(1.0), roll_deg * kPi / 180, glm::dvec3(0, 0, 1));
  return glm::dmat3(m);
}

double angle_deg(const glm::dmat3& a, const glm::dmat3& b) {
  const glm::dmat3 d = glm::transpose(a) * b;
  const double c = std::clamp((d[0][0] + d[1][1] + d[2][2] - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / kPi;
}

// 58 face-like model points (metres, +z towards the viewer), and anchors:
// every point is its own anchor; the first 20 are rigid.
struct Scene {
  std::vector<glm::dvec3> model;
  std::vector<PoseAnchor> anchors;
  std::vector<PinholeCamera> cameras;
  glm::dmat3 R;
  glm::dvec3 t;
};

Scene make_scene() {
  Scene s;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 58; ++i) {
    const double x = 0.06 * u(rng), y = 0.08 * u(rng);
    s.model.emplace_back(x, y, 0.09 - 4.0 * (x * x + 0.5 * y * y));
    s.anchors.push_back({{i}, s.model.back(), i < 20});
  }
  for (int c = 0; c < 2; ++c) {
    PinholeCamera cam = PinholeCamera::look_at({c == 0 ? -0.06 : 0.06, 0.03, 0.55}, {0, 0, 0}, {0, 1, 0}, 36.0, 640, 480,
                                               c == 0 ? "cam0" : "cam1");
    cam.distortion = {-0.08, 0.02, 0, 0, 0};
    s.cameras.push_back(cam);
  }
  s.R = rotation(18, -7, 4);
  s.t = {0.01, -0.015, 0.02};
  return s;
}

ViewLandmarks project(const Scene& s, std::size_t camera, double noise_px = 0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, noise_px);
  ViewLandmarks v;
  v.tracked = true;
  for (const glm::dvec3& p : s.model) {
    const auto px = s.cameras[camera].project(s.R * p + s.t);
    v.points.x.push_back(static_cast<float>(px->x + (noise_px > 0 ? n(rng) : 0)));
    v.points.y.push_back(static_cast<float>(px->y + (noise_px > 0 ? n(rng) : 0)));
  }
  return v;
}

TEST(RigidFit, RecoversAKnownMotion) {
  const Scene s = make_scene();
  std::vector<glm::dvec3> moved;
  for (const auto& p : s.model) moved.push_back(s.R * p + s.t);
  const RigidTransform r = fit_rigid_transform(s.model, moved);
  EXPECT_LT(angle_deg(r.R, s.R), 1e-6);
  EXPECT_LT(glm::length(r.t - s.t), 1e-9);
  EXPECT_THROW(fit_rigid_transform(std::vector<glm::dvec3>(2), std::vector<glm::dvec3>(2)), std::invalid_argument);
}

TEST(LandmarkFusion, TwoCamerasTriangulateExactly) {
  const Scene s = make_scene();
  const LandmarkFusion fusion(s.cameras, s.anchors, {});
  const std::vector<ViewLandmarks> views{project(s, 0), project(s, 1)};
  const FusedLandmarks f = fusion.fuse(views);
  ASSERT_EQ(f.source, FusedLandmarks::Source::kTriangulated);
  EXPECT_EQ(f.triangulated, 58u);
  EXPECT_LT(angle_deg(f.head_R, s.R), 0.05);
  EXPECT_LT(glm::length(f.head_t - s.t), 1e-4);
  for (std::size_t i = 0; i < 58; ++i) EXPECT_LT(glm::length(f.model_points[i] - s.model[i]), 1e-4) << i;
  EXPECT_LT(f.reprojection_rms_px, 0.05);
}

TEST(LandmarkFusion, OneCameraSolvesThePoseByPnp) {
  const Scene s = make_scene();
  const LandmarkFusion fusion(s.cameras, s.anchors, {});
  ViewLandmarks lost;
  const std::vector<ViewLandmarks> views{project(s, 0, 0.5), lost};
  const FusedLandmarks f = fusion.fuse(views);
  ASSERT_EQ(f.source, FusedLandmarks::Source::kMono);
  EXPECT_EQ(f.views, 1);
  EXPECT_LT(angle_deg(f.head_R, s.R), 2.0);
  EXPECT_LT(glm::length(f.head_t - s.t), 0.005);
  // Anchored landmarks are cut at their own depth: exact up to the pixel noise.
  double worst = 0;
  for (std::size_t i = 0; i < 58; ++i) worst = std::max(worst, glm::length(f.model_points[i] - s.model[i]));
  EXPECT_LT(worst, 0.004);
}

TEST(LandmarkFusion, NoTrackedViewIsLostAndBadInputIsRejected) {
  const Scene s = make_scene();
  const LandmarkFusion fusion(s.cameras, s.anchors, {});
  const std::vector<ViewLandmarks> none(2);
  EXPECT_EQ(fusion.fuse(none).source, FusedLandmarks::Source::kLost);
  EXPECT_THROW(fusion.fuse(std::vector<ViewLandmarks>(1)), std::invalid_argument);
  std::vector<PoseAnchor> few(s.anchors.begin(), s.anchors.begin() + 3);
  EXPECT_THROW(LandmarkFusion(s.cameras, few, {}), std::invalid_argument);
  std::vector<PoseAnchor> bad = s.anchors;
  bad[0].imm = {58};
  EXPECT_THROW(LandmarkFusion(s.cameras, bad, {}), std::invalid_argument);
}

}  // namespace
}  // namespace facestream
