// Expression-and-pose fitting on a synthetic blendshape face with known truth.
//
// The synthetic model: 68 landmarks in the iBUG-68 layout (jaw, brows, nose,
// eyes, lips) on the front of a face-sized ellipsoid (15 × 20 × 18 cm), and
// up to 53 shapes. The first few imitate ARKit shapes (jawOpen moves chin and
// lower lip ~10 mm, eyeBlink moves two eyelid landmarks 4 mm, mouthSmile a
// mouth corner 6 mm, ...); the rest are random local displacement fields
// around a random landmark (2–8 mm, Gaussian fall-off, zero beyond it), so,
// like real ARKit shapes, most of them move only a few landmarks.
#include "facestream/avatar/expression_fitter.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include <glm/geometric.hpp>
#include <glm/matrix.hpp>
#include <opencv2/calib3d.hpp>

#include <gtest/gtest.h>

#include "head_rotation.h"
#include "test_support.h"

namespace facestream {
namespace {

using test::kDeg;
using test::kPi;

using test::axis_angle;
using test::head_rotation;
using test::rotation_error_deg;

// Model frame: x to the face's left (image right), y up, z out of the face.
LandmarkBlendshapeModel synthetic_model(int shape_count, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> jitter(0.0, 0.001);
  std::vector<glm::dvec2> front;  // (x, y) on the face plane, metres
  const auto arc = [&](int n, double cx, double cy, double rx, double ry, double a0, double a1) {
    for (int i = 0; i < n; ++i) {
      const double a = a0 + (a1 - a0) * i / std::max(n - 1, 1);
      front.emplace_back(cx + rx * std::cos(a), cy + ry * std::sin(a));
    }
  };
  const auto ring = [&](int n, double cx, double cy, double rx, double ry) {
    for (int i = 0; i < n; ++i) {
      const double a = kPi + 2 * kPi * i / n;  // start at the outer-left corner, go over the top
      front.emplace_back(cx + rx * std::cos(a), cy - ry * std::sin(a));
    }
  };
  arc(17, 0, 0.01, 0.068, 0.095, kPi, 2 * kPi);   // 0–16 jaw: ear to ear under the chin
  arc(5, -0.037, 0.04, 0.025, 0.008, kPi, 0);     // 17–21 right brow
  arc(5, 0.037, 0.04, 0.025, 0.008, kPi, 0);      // 22–26 left brow
  for (int i = 0; i < 4; ++i) front.emplace_back(0, 0.025 - 0.012 * i);  // 27–30 nose bridge
  for (int i = 0; i < 5; ++i) front.emplace_back(-0.016 + 0.008 * i, -0.02);  // 31–35 nostrils
  ring(6, -0.032, 0.022, 0.013, 0.005);  // 36–41 right eye
  ring(6, 0.032, 0.022, 0.013, 0.005);   // 42–47 left eye
  ring(12, 0, -0.048, 0.026, 0.012);     // 48–59 outer lips
  ring(8, 0, -0.048, 0.018, 0.005);      // 60–67 inner lips
  EXPECT_EQ(front.size(), 68u);

  LandmarkBlendshapeModel m;
  for (std::size_t l = 0; l < front.size(); ++l) {
    const double x = front[l].x + jitter(rng), y = front[l].y + jitter(rng);
    const double u = x / 0.075, v = y / 0.1;
    double z = 0.09 * std::sqrt(std::max(1.0 - u * u - v * v, 0.05));
    if (l >= 27 && l <= 35) z += l == 30 ? 0.025 : 0.012;  // the nose sticks out
    m.neutral.emplace_back(x, y, z);
  }
  const std::size_t L = m.neutral.size();
  const auto add = [&](std::string name, std::vector<std::pair<int, glm::dvec3>> moves) {
    std::vector<glm::dvec3> d(L, glm::dvec3(0.0));
    for (auto [l, offset] : moves) d[l] = offset;
    m.names.push_back(std::move(name));
    m.deltas.push_back(std::move(d));
  };
  const double mm = 0.001;
  std::vector<std::pair<int, glm::dvec3>> jaw;
  for (int l = 3; l <= 13; ++l) jaw.push_back({l, {0, -20 * mm * (1 - std::abs(l - 8) / 6.0), -4 * mm}});
  for (int l : {55, 56, 57, 58, 59, 65, 66, 67}) jaw.push_back({l, {0, -15 * mm, -2 * mm}});
  add("jawOpen", jaw);
  add("eyeBlinkRight", {{37, {0, -8 * mm, 1 * mm}}, {38, {0, -8 * mm, 1 * mm}}, {41, {0, 1 * mm, 0}}, {40, {0, 1 * mm, 0}}});
  add("eyeBlinkLeft", {{43, {0, -8 * mm, 1 * mm}}, {44, {0, -8 * mm, 1 * mm}}, {47, {0, 1 * mm, 0}}, {46, {0, 1 * mm, 0}}});
  add("mouthSmileRight", {{48, {-7 * mm, 7 * mm, -2 * mm}}, {60, {-5 * mm, 5 * mm, -2 * mm}}, {49, {-2 * mm, 3 * mm, 0}}, {59, {-2 * mm, 3 * mm, 0}}});
  add("mouthSmileLeft", {{54, {7 * mm, 7 * mm, -2 * mm}}, {64, {5 * mm, 5 * mm, -2 * mm}}, {53, {2 * mm, 3 * mm, 0}}, {55, {2 * mm, 3 * mm, 0}}});
  add("browInnerUp", {{21, {0, 8 * mm, 0}}, {22, {0, 8 * mm, 0}}, {20, {0, 5 * mm, 0}}, {23, {0, 5 * mm, 0}}});
  add("browOuterUpRight", {{17, {0, 8 * mm, 0}}, {18, {0, 6 * mm, 0}}, {19, {0, 3 * mm, 0}}});
  add("browOuterUpLeft", {{26, {0, 8 * mm, 0}}, {25, {0, 6 * mm, 0}}, {24, {0, 3 * mm, 0}}});
  std::vector<std::pair<int, glm::dvec3>> pucker;
  for (int l = 48; l <= 59; ++l)
    pucker.push_back({l, {-0.3 * (m.neutral[l].x), -0.3 * (m.neutral[l].y + 0.048), 8 * mm}});
  add("mouthPucker", pucker);

  // Random local shapes, each centred on a different landmark (a shuffled
  // order), so no two of them are near-copies of each other.
  std::vector<int> centres(L);
  for (std::size_t l = 0; l < L; ++l) centres[l] = static_cast<int>(l);
  std::shuffle(centres.begin(), centres.end(), rng);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (std::size_t i = 0; static_cast<int>(m.deltas.size()) < shape_count; ++i) {
    const glm::dvec3 c = m.neutral[centres[i % L]];
    const double radius = 0.006 + 0.012 * uniform(rng);
    const double magnitude = (4 + 8 * uniform(rng)) * mm;
    // Mostly in the face plane, as expressions are; a little depth.
    const glm::dvec3 dir = glm::normalize(glm::dvec3(normal(rng), normal(rng), 0.3 * normal(rng)));
    std::vector<std::pair<int, glm::dvec3>> moves;
    for (std::size_t l = 0; l < L; ++l) {
      const double dist = glm::length(m.neutral[l] - c);
      if (dist > 2 * radius) continue;
      const double falloff = std::exp(-0.5 * (dist / radius) * (dist / radius));
      moves.push_back({static_cast<int>(l), magnitude * falloff * dir});
    }
    add("random" + std::to_string(m.deltas.size()), moves);
  }
  return m;
}

/// True weights: about a quarter exactly 0, a tenth exactly 1, the rest uniform.
std::vector<float> random_weights(std::size_t k, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::vector<float> w(k);
  for (auto& x : w) {
    const float pick = u(rng);
    x = pick < 0.25f ? 0.0f : pick < 0.35f ? 1.0f : u(rng);
  }
  return w;
}

struct Pose {
  glm::dmat3 R;
  glm::dvec3 t;
};

Landmarks3d observe_3d(const LandmarkBlendshapeModel& m, const std::vector<float>& w, const Pose& pose,
                       double noise_m, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, noise_m);
  Landmarks3d obs;
  for (const glm::dvec3& x : m.landmarks(w)) {
    const glm::dvec3 n = noise_m > 0 ? glm::dvec3(noise(rng), noise(rng), noise(rng)) : glm::dvec3(0.0);
    obs.points.push_back(pose.R * x + pose.t + n);
  }
  return obs;
}

/// A 1280×720 webcam (f = 1000 px, mild lens distortion) somewhere in the
/// world, and head poses 0.55 m in front of it, facing it, turned by
/// yaw/pitch/roll: the face spans ~270 px, 1 mm on the face ≈ 1.8 px.
struct MonoRig {
  MonoCamera camera;
  MonoRig() {
    camera.K = cv::Matx33d(1000, 0, 642, 0, 1001, 358, 0, 0, 1);
    camera.distortion = {-0.12, 0.06, 0.0008, -0.0005, 0.0};
    camera.R = axis_angle({0.2, 1, 0.1}, 25 * kDeg);
    camera.t = {0.05, -0.1, 0.3};
  }
  Pose head(double yaw, double pitch, double roll, glm::dvec3 in_camera = {0.01, -0.015, 0.55}) const {
    // R_x(π) turns the model's +z (out of the face) to the camera's −z and its +y (up) to image up.
    const glm::dmat3 in_camera_R = axis_angle({1, 0, 0}, kPi) * head_rotation(yaw, pitch, roll);
    return {glm::transpose(camera.R) * in_camera_R, glm::transpose(camera.R) * (in_camera - camera.t)};
  }
};

/// The mean absolute weight error an unbiased estimator without bounds or
/// regularisation cannot beat on average: the Cramér–Rao standard deviation
/// of each w_k (pose unknown too; i.i.d. Gaussian noise `sigma` on every
/// observed coordinate, metres or pixels), averaged over shapes, × sqrt(2/π).
/// Jacobian by central differences. `camera` null: 3D observations.
double cramer_rao_mean_abs_error(const LandmarkBlendshapeModel& m, const std::vector<float>& w, const Pose& pose,
                                 const MonoCamera* camera, double sigma) {
  const int K = static_cast<int>(w.size()), L = static_cast<int>(m.neutral.size()), n = K + 6;
  const auto observe = [&](const std::vector<double>& theta) {
    const glm::dvec3 rv(theta[K], theta[K + 1], theta[K + 2]);
    const glm::dmat3 R = (glm::length(rv) > 0 ? axis_angle(rv, glm::length(rv)) : glm::dmat3(1.0)) * pose.R;
    const glm::dvec3 t = pose.t + glm::dvec3(theta[K + 3], theta[K + 4], theta[K + 5]);
    std::vector<double> out;
    for (int l = 0; l < L; ++l) {
      glm::dvec3 x = m.neutral[l];
      for (int k = 0; k < K; ++k) x += theta[k] * m.deltas[k][l];
      const glm::dvec3 xw = R * x + t;
      if (camera == nullptr) {
        out.insert(out.end(), {xw.x, xw.y, xw.z});
      } else {
        const glm::dvec2 uv = *project(*camera, xw);
        out.insert(out.end(), {uv.x, uv.y});
      }
    }
    return out;
  };
  std::vector<double> theta(n, 0.0);
  for (int k = 0; k < K; ++k) theta[k] = w[k];
  const double h = 1e-6;
  std::vector<std::vector<double>> columns;
  for (int j = 0; j < n; ++j) {
    std::vector<double> plus = theta, minus = theta;
    plus[j] += h;
    minus[j] -= h;
    const auto a = observe(plus), b = observe(minus);
    std::vector<double> col(a.size());
    for (std::size_t i = 0; i < a.size(); ++i) col[i] = (a[i] - b[i]) / (2 * h);
    columns.push_back(std::move(col));
  }
  cv::Mat fisher(n, n, CV_64F);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double s = 0;
      for (std::size_t r = 0; r < columns[i].size(); ++r) s += columns[i][r] * columns[j][r];
      fisher.at<double>(i, j) = s / (sigma * sigma);
    }
  const cv::Mat covariance = fisher.inv(cv::DECOMP_SVD);
  double mean_sd = 0;
  for (int k = 0; k < K; ++k) mean_sd += std::sqrt(covariance.at<double>(k, k)) / K;
  return mean_sd * std::sqrt(2 / kPi);
}

Landmarks2d observe_2d(const LandmarkBlendshapeModel& m, const std::vector<float>& w, const Pose& pose,
                       const MonoCamera& camera, double noise_px, std::mt19937& rng) {
  std::normal_distribution<double> noise(0.0, noise_px);
  Landmarks2d obs;
  for (const glm::dvec3& x : m.landmarks(w)) {
    const auto uv = project(camera, pose.R * x + pose.t);
    EXPECT_TRUE(uv.has_value());
    obs.pixels.push_back(*uv + (noise_px > 0 ? glm::dvec2(noise(rng), noise(rng)) : glm::dvec2(0.0)));
  }
  return obs;
}

/// Largest image motion (pixels) of any landmark when shape k goes 0 → 1 at
/// `pose` with the other weights at `w`: a shape is observable in one view
/// when this is well above the pixel noise.
double shape_image_motion(const LandmarkBlendshapeModel& m, std::size_t k, const std::vector<float>& w, const Pose& pose,
                          const MonoCamera& camera) {
  std::vector<float> w0 = w, w1 = w;
  w0[k] = 0;
  w1[k] = 1;
  const auto x0 = m.landmarks(w0), x1 = m.landmarks(w1);
  double motion = 0;
  for (std::size_t l = 0; l < x0.size(); ++l)
    motion = std::max(motion, glm::length(*project(camera, pose.R * x1[l] + pose.t) - *project(camera, pose.R * x0[l] + pose.t)));
  return motion;
}

ExpressionFitter::Config exact_config() {
  ExpressionFitter::Config c;
  c.regularization = 0;
  c.temporal_smoothing = 0;
  c.iterations = 200;
  c.tolerance = 1e-9;
  return c;
}

double max_abs_error(const std::vector<float>& a, const std::vector<float>& b) {
  double e = 0;
  for (std::size_t i = 0; i < a.size(); ++i) e = std::max(e, std::abs(static_cast<double>(a[i]) - b[i]));
  return e;
}

double mean_abs_error(const std::vector<float>& a, const std::vector<float>& b) {
  double e = 0;
  for (std::size_t i = 0; i < a.size(); ++i) e += std::abs(static_cast<double>(a[i]) - b[i]);
  return e / static_cast<double>(a.size());
}

void expect_in_bounds(const ExpressionFit& fit) {
  for (float w : fit.weights) {
    EXPECT_GE(w, 0.0f);
    EXPECT_LE(w, 1.0f);
  }
}

// (1) Noise-free 3D landmarks with λ = λ_t = 0 determine the weights and the
// pose exactly, including weights sitting on the bounds 0 and 1.
TEST(ExpressionFitter, Fit3dRecoversKnownWeightsAndPoseExactly) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  std::mt19937 rng(2);
  const std::vector<float> truth = random_weights(53, rng);
  ASSERT_GT(std::count(truth.begin(), truth.end(), 0.0f), 0);
  ASSERT_GT(std::count(truth.begin(), truth.end(), 1.0f), 0);
  const Pose pose{head_rotation(25, -12, 8), {0.1, 1.6, -0.4}};
  ExpressionFitter fitter(model, exact_config());
  const ExpressionFit fit = fitter.fit_3d(observe_3d(model, truth, pose, 0, rng));
  const double w_err = max_abs_error(fit.weights, truth), r_err = rotation_error_deg(fit.head_R, pose.R);
  std::printf("3D exact: max |w error| %.2e, rotation error %.2e deg, translation error %.2e m, rms %.2e m, %d alternations\n",
              w_err, r_err, glm::length(fit.head_t - pose.t), fit.rms_residual, fit.iterations);
  EXPECT_TRUE(fit.converged);
  EXPECT_LT(w_err, 1e-3);
  EXPECT_LT(r_err, 0.01);
  EXPECT_LT(glm::length(fit.head_t - pose.t), 1e-5);
  EXPECT_LT(fit.rms_residual, 1e-6);
  for (std::size_t k = 0; k < truth.size(); ++k)
    if (truth[k] == 0.0f || truth[k] == 1.0f) {
      EXPECT_NEAR(fit.weights[k], truth[k], 1e-3) << model.names[k];
    }
  expect_in_bounds(fit);
}

// (2) One camera, noise-free pixels, λ = λ_t = 0, cold start (SQPnP on the
// neutral face): the pose comes back within 0.5°, and every shape that moves
// some landmark by ≥ 3 px comes back within 0.02.
TEST(ExpressionFitter, Fit2dRecoversPoseAndObservableWeights) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  const MonoRig rig;
  std::mt19937 rng(3);
  for (const auto& [yaw, pitch, roll] : {std::tuple{0.0, 0.0, 0.0}, std::tuple{20.0, -10.0, 5.0}, std::tuple{-30.0, 12.0, -8.0}}) {
    const std::vector<float> truth = random_weights(53, rng);
    const Pose pose = rig.head(yaw, pitch, roll);
    ExpressionFitter fitter(model, exact_config());
    const ExpressionFit fit = fitter.fit_2d(observe_2d(model, truth, pose, rig.camera, 0, rng), rig.camera);
    double w_err = 0;
    int observable = 0;
    for (std::size_t k = 0; k < truth.size(); ++k) {
      if (shape_image_motion(model, k, truth, pose, rig.camera) < 3.0) continue;
      ++observable;
      w_err = std::max(w_err, std::abs(static_cast<double>(fit.weights[k]) - truth[k]));
      EXPECT_NEAR(fit.weights[k], truth[k], 0.02) << model.names[k] << " at yaw " << yaw;
    }
    const double r_err = rotation_error_deg(fit.head_R, pose.R);
    std::printf("2D exact, yaw %+.0f: %d/53 observable shapes, max |w error| %.2e, rotation error %.2e deg, "
                "translation error %.2e m, rms %.2e px, %d LM iterations\n",
                yaw, observable, w_err, r_err, glm::length(fit.head_t - pose.t), fit.rms_residual, fit.iterations);
    EXPECT_GT(observable, 40);
    EXPECT_TRUE(fit.converged);
    EXPECT_LT(r_err, 0.5);
    EXPECT_LT(fit.rms_residual, 1e-3);
    expect_in_bounds(fit);
  }
}

// (2b) Two calibrated, distorted cameras 12 cm apart, noise-free pixels,
// cold start: one pose and one set of weights explain both views, and the
// second view makes every shape observable that either view sees: the pose
// comes back within 0.05°, 0.1 mm, and the weights within 0.01.
TEST(ExpressionFitter, FitViewsRecoversPoseAndWeightsFromTwoDistortedCameras) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  const MonoRig rig;
  MonoCamera second = rig.camera;
  second.distortion = {-0.08, 0.02, -0.0004, 0.0006, 0.0};
  // 12 cm to the first camera's right, turned 12° back towards the head.
  second.R = axis_angle({0, 1, 0}, -12 * kDeg) * rig.camera.R;
  second.t = axis_angle({0, 1, 0}, -12 * kDeg) * (rig.camera.t - glm::dvec3(0.12, 0, 0));
  const std::vector<MonoCamera> cameras{rig.camera, second};
  std::mt19937 rng(5);
  for (const double yaw : {0.0, 25.0, -40.0}) {
    const std::vector<float> truth = random_weights(53, rng);
    const Pose pose = rig.head(yaw, 8, -4);
    std::vector<Landmarks2d> observed;
    for (const MonoCamera& c : cameras) observed.push_back(observe_2d(model, truth, pose, c, 0, rng));
    ExpressionFitter fitter(model, exact_config());
    const ExpressionFit fit = fitter.fit_views(observed, cameras);
    double w_err = 0;
    int observable = 0;
    for (std::size_t k = 0; k < truth.size(); ++k) {
      if (std::max(shape_image_motion(model, k, truth, pose, cameras[0]), shape_image_motion(model, k, truth, pose, cameras[1])) < 3.0)
        continue;
      ++observable;
      w_err = std::max(w_err, std::abs(static_cast<double>(fit.weights[k]) - truth[k]));
      EXPECT_NEAR(fit.weights[k], truth[k], 0.01) << model.names[k] << " at yaw " << yaw;
    }
    const double r_err = rotation_error_deg(fit.head_R, pose.R);
    std::printf("2 views exact, yaw %+.0f: %d/53 observable shapes, max |w error| %.2e, rotation error %.2e deg, "
                "translation error %.2e m, rms %.2e px, %d LM iterations\n",
                yaw, observable, w_err, r_err, glm::length(fit.head_t - pose.t), fit.rms_residual, fit.iterations);
    EXPECT_GT(observable, 40);
    EXPECT_LT(r_err, 0.05);
    EXPECT_LT(glm::length(fit.head_t - pose.t), 1e-4);
    EXPECT_LT(fit.rms_residual, 1e-3);
    expect_in_bounds(fit);
  }
}

// (2c) The staged fit's parts: pose_only keeps the weights where they
// start, weights_only keeps the pose, a shape that is not free stays 0, and
// a view without landmarks adds nothing.
TEST(ExpressionFitter, FitViewsOptionsHoldWhatTheySay) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  const MonoRig rig;
  std::mt19937 rng(6);
  const std::vector<float> truth = random_weights(53, rng);
  const Pose pose = rig.head(10, -5, 3);
  const std::vector<Landmarks2d> observed{observe_2d(model, truth, pose, rig.camera, 0, rng)};
  const std::vector<MonoCamera> cameras{rig.camera};

  ExpressionFitter fitter(model, exact_config());
  ExpressionFitter::PoseGuess off{pose.R * axis_angle({0, 1, 0}, 3 * kDeg), pose.t + glm::dvec3(0.004, 0, 0)};
  ExpressionFit remembered;
  remembered.weights = truth;
  fitter.set_previous(remembered);  // the rigid pass starts at the right weights and must keep them
  ExpressionFitter::ViewFitOptions rigid;
  rigid.start = &off;
  rigid.pose_only = true;
  const ExpressionFit r = fitter.fit_views(observed, cameras, rigid);
  EXPECT_EQ(r.weights, truth) << "pose_only moved a weight";
  EXPECT_LT(rotation_error_deg(r.head_R, pose.R), 0.01) << "with the right weights the rigid fit finds the pose";
  EXPECT_LT(glm::length(r.head_t - pose.t), 1e-5);

  ExpressionFitter::ViewFitOptions weights;
  weights.start = &off;
  weights.weights_only = true;
  std::vector<std::uint8_t> free(53, 1);
  free[0] = 0;
  weights.free_shapes = free;
  fitter.reset();
  const ExpressionFit w = fitter.fit_views(observed, cameras, weights);
  EXPECT_LT(rotation_error_deg(w.head_R, off.R), 1e-4) << "weights_only moved the pose";  // acos's floor near 1: ~2e-6°
  EXPECT_LT(glm::length(w.head_t - off.t), 1e-12);
  EXPECT_EQ(w.weights[0], 0.0f) << "a shape that is not free stays 0";

  // A second camera that sees nothing changes nothing.
  Landmarks2d empty;
  empty.pixels.assign(model.landmark_count(), glm::dvec2(std::numeric_limits<double>::quiet_NaN()));
  empty.weights.assign(model.landmark_count(), 0.0f);
  ExpressionFitter one(model, exact_config()), two(model, exact_config());
  const ExpressionFit a = one.fit_views(observed, cameras);
  const std::vector<Landmarks2d> observed2{observed[0], empty};
  const std::vector<MonoCamera> cameras2{rig.camera, rig.camera};
  const ExpressionFit b = two.fit_views(observed2, cameras2);
  EXPECT_LT(rotation_error_deg(a.head_R, b.head_R), 1e-4);
  EXPECT_LT(max_abs_error(a.weights, b.weights), 1e-6);

  EXPECT_FACESTREAM_ERROR(fitter.fit_views(observed, cameras2), ErrorCode::kInput, "1 landmark sets for 2 cameras");
  const std::vector<Landmarks2d> none{empty};
  EXPECT_FACESTREAM_ERROR(fitter.fit_views(none, cameras), ErrorCode::kInput, "landmarks have weight > 0");
}

// (3) 0.5 mm Gaussian noise on every 3D coordinate: mean absolute weight
// error ≤ 0.05 over 20 independent frames (the default, light regularisation).
TEST(ExpressionFitter, Fit3dWithNoiseStaysAccurate) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  std::mt19937 rng(4);
  ExpressionFitter::Config config;
  config.temporal_smoothing = 0;
  ExpressionFitter fitter(model, config);
  double mean_err = 0, max_rot = 0, bound = 0;
  const int frames = 20;
  for (int f = 0; f < frames; ++f) {
    const std::vector<float> truth = random_weights(53, rng);
    const Pose pose{head_rotation(-20 + 2.0 * f, 5, 0), {0, 0, 0.5}};
    fitter.reset();
    const ExpressionFit fit = fitter.fit_3d(observe_3d(model, truth, pose, 0.0005, rng));
    mean_err += mean_abs_error(fit.weights, truth) / frames;
    bound += cramer_rao_mean_abs_error(model, truth, pose, nullptr, 0.0005) / frames;
    max_rot = std::max(max_rot, rotation_error_deg(fit.head_R, pose.R));
    expect_in_bounds(fit);
  }
  std::printf("3D, 0.5 mm noise: mean |w error| %.4f (Cramér–Rao, unbounded: %.4f), max rotation error %.3f deg\n",
              mean_err, bound, max_rot);
  EXPECT_LE(mean_err, 0.05);
  EXPECT_LT(max_rot, 1.0);
}

// (4) 0.5 px Gaussian noise in one camera: mean absolute weight error ≤ 0.05
// over all 53 shapes, pose within 1°.
TEST(ExpressionFitter, Fit2dWithNoiseStaysAccurate) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  const MonoRig rig;
  std::mt19937 rng(5);
  ExpressionFitter::Config config;
  config.temporal_smoothing = 0;
  ExpressionFitter fitter(model, config);
  double mean_err = 0, max_rot = 0, bound = 0;
  const int frames = 20;
  for (int f = 0; f < frames; ++f) {
    const std::vector<float> truth = random_weights(53, rng);
    const Pose pose = rig.head(-20 + 2.0 * f, 5, 3);
    fitter.reset();
    const ExpressionFit fit = fitter.fit_2d(observe_2d(model, truth, pose, rig.camera, 0.5, rng), rig.camera);
    mean_err += mean_abs_error(fit.weights, truth) / frames;
    bound += cramer_rao_mean_abs_error(model, truth, pose, &rig.camera, 0.5) / frames;
    max_rot = std::max(max_rot, rotation_error_deg(fit.head_R, pose.R));
    expect_in_bounds(fit);
  }
  std::printf("2D, 0.5 px noise: mean |w error| %.4f (Cramér–Rao, unbounded: %.4f), max rotation error %.3f deg\n",
              mean_err, bound, max_rot);
  EXPECT_LE(mean_err, 0.05);
  EXPECT_LT(max_rot, 1.0);
}

// (5) Missing landmarks (weight 0, coordinates NaN as a triangulator would
// leave them) are ignored: the jaw line is lost, the rest still determines
// the pose and the shapes that move the remaining landmarks.
TEST(ExpressionFitter, MissingLandmarksAreIgnored) {
  const LandmarkBlendshapeModel model = synthetic_model(30, 1);
  std::mt19937 rng(6);
  const std::vector<float> truth = random_weights(30, rng);
  std::vector<float> valid(68, 1.0f);
  for (int l = 0; l <= 16; l += 1) valid[l] = 0.0f;  // whole jaw contour
  valid[30] = valid[40] = valid[50] = 0.0f;
  const auto observed_by_valid = [&](std::size_t k) {
    for (std::size_t l = 0; l < 68; ++l)
      if (valid[l] > 0 && glm::length(model.deltas[k][l]) > 0.0005) return true;
    return false;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();

  const Pose pose3{head_rotation(10, 20, -5), {0.2, 0.1, 0.7}};
  Landmarks3d obs3 = observe_3d(model, truth, pose3, 0, rng);
  obs3.weights = valid;
  for (std::size_t l = 0; l < 68; ++l)
    if (valid[l] == 0) obs3.points[l] = glm::dvec3(nan);
  ExpressionFitter fitter3(model, exact_config());
  const ExpressionFit fit3 = fitter3.fit_3d(obs3);
  EXPECT_LT(rotation_error_deg(fit3.head_R, pose3.R), 0.01);

  const MonoRig rig;
  const Pose pose2 = rig.head(15, -5, 0);
  Landmarks2d obs2 = observe_2d(model, truth, pose2, rig.camera, 0, rng);
  obs2.weights = valid;
  for (std::size_t l = 0; l < 68; ++l)
    if (valid[l] == 0) obs2.pixels[l] = glm::dvec2(nan);
  ExpressionFitter fitter2(model, exact_config());
  const ExpressionFit fit2 = fitter2.fit_2d(obs2, rig.camera);
  EXPECT_LT(rotation_error_deg(fit2.head_R, pose2.R), 0.5);

  int checked = 0;
  for (std::size_t k = 0; k < 30; ++k) {
    if (!observed_by_valid(k)) continue;
    ++checked;
    EXPECT_NEAR(fit3.weights[k], truth[k], 1e-3) << model.names[k];
    if (shape_image_motion(model, k, truth, pose2, rig.camera) >= 3.0) {
      EXPECT_NEAR(fit2.weights[k], truth[k], 0.02) << model.names[k];
    }
  }
  std::printf("missing landmarks: %d of 30 shapes still observed; rms 3D %.2e m, 2D %.2e px\n", checked,
              fit3.rms_residual, fit2.rms_residual);
  EXPECT_GT(checked, 20);
  expect_in_bounds(fit3);
  expect_in_bounds(fit2);
}

/// Mean over frames and shapes of |w_f − w_{f−1}| for a constant face with noisy landmarks.
double jitter(const std::vector<ExpressionFit>& fits) {
  double sum = 0;
  for (std::size_t f = 1; f < fits.size(); ++f) sum += mean_abs_error(fits[f].weights, fits[f - 1].weights);
  return sum / static_cast<double>(fits.size() - 1);
}

// (6) A constant expression seen through noisy landmarks: temporal smoothing
// cuts the frame-to-frame jitter of the weights.
TEST(ExpressionFitter, TemporalSmoothingReducesJitter) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  std::mt19937 rng(7);
  const std::vector<float> truth = random_weights(53, rng);
  const Pose pose{head_rotation(5, 0, 0), {0, 0, 0.5}};
  const MonoRig rig;
  const Pose pose2 = rig.head(5, 0, 0);
  ExpressionFitter::Config raw, smooth;
  raw.temporal_smoothing = 0;
  smooth.temporal_smoothing = 2.0;
  ExpressionFitter raw3(model, raw), smooth3(model, smooth), raw2(model, raw), smooth2(model, smooth);
  std::vector<ExpressionFit> r3, s3, r2, s2;
  for (int f = 0; f < 30; ++f) {
    const Landmarks3d obs3 = observe_3d(model, truth, pose, 0.0005, rng);
    r3.push_back(raw3.fit_3d(obs3));
    s3.push_back(smooth3.fit_3d(obs3));
    const Landmarks2d obs2 = observe_2d(model, truth, pose2, rig.camera, 0.5, rng);
    r2.push_back(raw2.fit_2d(obs2, rig.camera));
    s2.push_back(smooth2.fit_2d(obs2, rig.camera));
  }
  const double j_r3 = jitter(r3), j_s3 = jitter(s3), j_r2 = jitter(r2), j_s2 = jitter(s2);
  std::printf("jitter (mean |Δw| per frame): 3D %.4f → %.4f, 2D %.4f → %.4f with temporal_smoothing 2\n", j_r3, j_s3,
              j_r2, j_s2);
  EXPECT_LT(j_s3, 0.6 * j_r3);
  EXPECT_LT(j_s2, 0.6 * j_r2);
}

// (6b) The sparsity prior is a dead zone in weight units. Exactly: one free
// shape at the true pose, noise-free, λ = λ_t = 0, ends λ₁/2 below its true
// weight (up to the projection's curvature). Statistically: on a still,
// neutral face seen through noisy landmarks, most weights stay at exactly 0
// and the largest one is smaller than without the prior.
TEST(ExpressionFitter, SparsityIsADeadZoneInWeightUnits) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  const MonoRig rig;
  const Pose pose = rig.head(10, -5, 2);
  ExpressionFitter::Config config = exact_config();
  config.sparsity = 0.2;
  for (std::size_t k : {0u, 7u, 30u}) {
    std::vector<float> truth(53, 0.0f);
    truth[k] = 0.6f;
    std::vector<std::uint8_t> free(53, 0);
    free[k] = 1;
    std::mt19937 rng(11);
    const Landmarks2d obs = observe_2d(model, truth, pose, rig.camera, 0.0, rng);
    ExpressionFitter fitter(model, config);
    const ExpressionFitter::PoseGuess start{pose.R, pose.t};
    ExpressionFitter::ViewFitOptions options;
    options.start = &start;
    options.weights_only = true;
    options.free_shapes = free;
    const ExpressionFit fit = fitter.fit_views(std::span(&obs, 1), std::span(&rig.camera, 1), options);
    EXPECT_NEAR(fit.weights[k], 0.6 - 0.1, 2e-3) << "shape " << k;
  }

  std::mt19937 rng(12);
  const std::vector<float> neutral(53, 0.0f);
  ExpressionFitter::Config plain;
  plain.temporal_smoothing = 0;
  ExpressionFitter::Config sparse = plain;
  sparse.sparsity = 0.2;
  ExpressionFitter plain3(model, plain), sparse3(model, sparse), plain2(model, plain), sparse2(model, sparse);
  double max_plain3 = 0, max_sparse3 = 0, max_plain2 = 0, max_sparse2 = 0;
  int zero_plain = 0, zero_sparse = 0;
  const Pose pose3{head_rotation(5, 0, 0), {0, 0, 0.5}};
  for (int f = 0; f < 20; ++f) {
    const Landmarks3d obs3 = observe_3d(model, neutral, pose3, 0.0005, rng);
    const Landmarks2d obs2 = observe_2d(model, neutral, pose, rig.camera, 0.5, rng);
    const ExpressionFit fits[4] = {plain3.fit_3d(obs3), sparse3.fit_3d(obs3), plain2.fit_2d(obs2, rig.camera),
                                   sparse2.fit_2d(obs2, rig.camera)};
    double* maxima[4] = {&max_plain3, &max_sparse3, &max_plain2, &max_sparse2};
    for (int i = 0; i < 4; ++i) {
      expect_in_bounds(fits[i]);
      for (float w : fits[i].weights) *maxima[i] = std::max(*maxima[i], static_cast<double>(w));
    }
    for (int i : {0, 2})
      for (float w : fits[i].weights) zero_plain += w == 0.0f;
    for (int i : {1, 3})
      for (float w : fits[i].weights) zero_sparse += w == 0.0f;
  }
  std::printf("neutral face, noisy: largest weight 3D %.3f -> %.3f, 2D %.3f -> %.3f; weights at 0: %d -> %d of %d\n",
              max_plain3, max_sparse3, max_plain2, max_sparse2, zero_plain, zero_sparse, 2 * 20 * 53);
  EXPECT_LT(max_sparse3, 0.7 * max_plain3);
  EXPECT_LT(max_sparse2, 0.7 * max_plain2);
  EXPECT_GT(zero_sparse, 0.9 * 2 * 20 * 53);  // without: about half
}

// The relaxed and output refits' case: one camera, a turned head, two free
// shapes, kOn at a true 0.6 and kHeld at 0, the other 51 held at 0.
struct TwoFreeShapes {
  static constexpr std::size_t kOn = 7, kHeld = 30;
  LandmarkBlendshapeModel model = synthetic_model(53, 1);
  MonoRig rig;
  Pose pose = rig.head(10, -5, 2);
  std::vector<float> truth = [] {
    std::vector<float> t(53, 0.0f);
    t[kOn] = 0.6f;
    return t;
  }();
  std::vector<std::uint8_t> free = [] {
    std::vector<std::uint8_t> f(53, 0);
    f[kOn] = f[kHeld] = 1;
    return f;
  }();
  std::mt19937 rng{13};
};

// (6c) The relaxed refit: with strong penalties a shape seen noise-free is
// shrunk well below its true weight (and the pose takes up some of it);
// refitting the shapes at or above relaxed_min_weight with the penalties off
// gives the true weight and pose back, while a free shape below the
// threshold keeps exactly its penalised weight. At scale 1 the refit changes nothing.
TEST(ExpressionFitter, RelaxedRefitUndoesThePenaltiesShrinkageOnTheShapesItKeeps) {
  TwoFreeShapes f;
  const Landmarks2d obs = observe_2d(f.model, f.truth, f.pose, f.rig.camera, 0.0, f.rng);
  ExpressionFitter::Config penalised = exact_config();
  penalised.regularization = 0.3;
  penalised.sparsity = 0.1;
  const auto fit_with = [&](double min_weight, double scale) {
    ExpressionFitter::Config config = penalised;
    config.relaxed_min_weight = min_weight;
    config.relaxed_penalty_scale = scale;
    ExpressionFitter fitter(f.model, config);
    const ExpressionFitter::PoseGuess start{f.pose.R, f.pose.t};
    ExpressionFitter::ViewFitOptions options;
    options.start = &start;
    options.free_shapes = f.free;
    return fitter.fit_views(std::span(&obs, 1), std::span(&f.rig.camera, 1), options);
  };
  const ExpressionFit plain = fit_with(0.0, 1.0), relaxed = fit_with(0.2, 0.0), unchanged = fit_with(0.2, 1.0);
  std::printf("true weight 0.6: penalised %.4f, relaxed %.4f\n", plain.weights[TwoFreeShapes::kOn], relaxed.weights[TwoFreeShapes::kOn]);
  ASSERT_LT(plain.weights[TwoFreeShapes::kOn], 0.5);  // the premise: the penalties shrink it
  EXPECT_NEAR(relaxed.weights[TwoFreeShapes::kOn], 0.6, 5e-3);
  EXPECT_EQ(relaxed.weights[TwoFreeShapes::kHeld], plain.weights[TwoFreeShapes::kHeld]);
  EXPECT_LT(rotation_error_deg(relaxed.head_R, f.pose.R), 0.01);
  EXPECT_LT(glm::length(relaxed.head_t - f.pose.t), 1e-5);
  for (std::size_t k = 0; k < 53; ++k) EXPECT_NEAR(unchanged.weights[k], plain.weights[k], 1e-6) << "shape " << k;
}

// (6d) The output refit: with the relaxed refit keeping a quarter of the
// penalties and a temporal prior towards a previous frame at 0, the fit
// stays shrunk; output_weights, the support refitted with no priors at the
// same (held) pose, gives the true weight back, while the fit and what the fitter
// remembers (previous()) are exactly the fit without the output refit.
// A frame in which no shape reaches relaxed_min_weight shows its weights.
TEST(ExpressionFitter, OutputRefitShowsTheSupportUnshrunkAndRemembersTheShrunkFit) {
  TwoFreeShapes f;
  const Landmarks2d neutral_obs = observe_2d(f.model, std::vector<float>(53, 0.0f), f.pose, f.rig.camera, 0.0, f.rng);
  const Landmarks2d obs = observe_2d(f.model, f.truth, f.pose, f.rig.camera, 0.0, f.rng);
  ExpressionFitter::Config config = exact_config();
  config.regularization = 0.3;
  config.sparsity = 0.1;
  config.temporal_smoothing = 0.5;
  config.relaxed_min_weight = 0.1;
  config.relaxed_penalty_scale = 0.25;
  const auto two_frames = [&](double output_scale, ExpressionFit* first) {
    ExpressionFitter::Config c = config;
    c.output_prior_scale = output_scale;
    ExpressionFitter fitter(f.model, c);
    const ExpressionFitter::PoseGuess start{f.pose.R, f.pose.t};
    ExpressionFitter::ViewFitOptions options;
    options.start = &start;
    options.weights_only = true;  // as the tracker's joint passes: the pose held at the start
    options.free_shapes = f.free;
    *first = fitter.fit_views(std::span(&neutral_obs, 1), std::span(&f.rig.camera, 1), options);
    ExpressionFit second = fitter.fit_views(std::span(&obs, 1), std::span(&f.rig.camera, 1), options);
    EXPECT_EQ(fitter.previous()->weights, second.weights);
    return second;
  };
  ExpressionFit first_off, first_on;
  const ExpressionFit off = two_frames(1.0, &first_off), on = two_frames(0.0, &first_on);
  std::printf("true weight 0.6: fit %.4f, shown %.4f\n", on.weights[TwoFreeShapes::kOn], on.output_weights[TwoFreeShapes::kOn]);
  ASSERT_LT(off.weights[TwoFreeShapes::kOn], 0.5);  // the premise: the priors shrink it
  EXPECT_EQ(off.output_weights, off.weights);
  EXPECT_EQ(on.weights, off.weights);  // the fit itself is untouched
  EXPECT_EQ(on.head_R, off.head_R);
  EXPECT_EQ(on.head_t, off.head_t);
  EXPECT_NEAR(on.output_weights[TwoFreeShapes::kOn], 0.6, 5e-3);
  EXPECT_EQ(on.output_weights[TwoFreeShapes::kHeld], on.weights[TwoFreeShapes::kHeld]);
  EXPECT_EQ(first_on.output_weights, first_on.weights);  // the neutral frame: nothing reached the support
}

// (7) Observations no weight in [0, 1] can explain (true weights from −0.5 to
// 1.5, heavy noise): every returned weight still lies in [0, 1].
TEST(ExpressionFitter, BoundsAreNeverViolated) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  std::mt19937 rng(8);
  std::uniform_real_distribution<float> wide(-0.5f, 1.5f);
  const MonoRig rig;
  ExpressionFitter fitter3(model), fitter2(model);
  for (int f = 0; f < 10; ++f) {
    std::vector<float> truth(53);
    for (auto& w : truth) w = wide(rng);
    expect_in_bounds(fitter3.fit_3d(observe_3d(model, truth, {head_rotation(f, 0, 0), {0, 0, 1}}, 0.002, rng)));
    expect_in_bounds(fitter2.fit_2d(observe_2d(model, truth, rig.head(f, 0, 0), rig.camera, 2.0, rng), rig.camera));
  }
}

// (8) A moving, changing face tracked frame to frame (warm starts), with the
// per-frame fit time printed for the full-size problem (68 landmarks, 53 shapes).
TEST(ExpressionFitter, TracksASequenceAndReportsFitTime) {
  const LandmarkBlendshapeModel model = synthetic_model(53, 1);
  std::mt19937 rng(9);
  const std::vector<float> a = random_weights(53, rng), b = random_weights(53, rng);
  const MonoRig rig;
  ExpressionFitter fitter3(model), fitter2(model);
  const int frames = 60;
  double t3 = 0, t2 = 0, err3 = 0, err2 = 0;
  int it3 = 0, it2 = 0;
  for (int f = 0; f < frames; ++f) {
    const float s = static_cast<float>(f) / (frames - 1);
    std::vector<float> truth(53);
    for (std::size_t k = 0; k < 53; ++k) truth[k] = (1 - s) * a[k] + s * b[k];
    const double yaw = -20 + 40.0 * s;
    const Landmarks3d obs3 = observe_3d(model, truth, {head_rotation(yaw, 5, 0), {0.01 * f, 0, 0.5}}, 0.0005, rng);
    const Landmarks2d obs2 = observe_2d(model, truth, rig.head(yaw, 5, 0), rig.camera, 0.5, rng);
    const auto start = std::chrono::steady_clock::now();
    const ExpressionFit fit3 = fitter3.fit_3d(obs3);
    const auto mid = std::chrono::steady_clock::now();
    const ExpressionFit fit2 = fitter2.fit_2d(obs2, rig.camera);
    const auto end = std::chrono::steady_clock::now();
    t3 += std::chrono::duration<double, std::micro>(mid - start).count() / frames;
    t2 += std::chrono::duration<double, std::micro>(end - mid).count() / frames;
    err3 += mean_abs_error(fit3.weights, truth) / frames;
    err2 += mean_abs_error(fit2.weights, truth) / frames;
    it3 += fit3.iterations;
    it2 += fit2.iterations;
    EXPECT_LT(rotation_error_deg(fit2.head_R, rig.head(yaw, 5, 0).R), 1.0) << "frame " << f;
  }
  std::printf("tracking 60 frames (defaults): fit_3d %.0f us/frame, %.1f alternations, mean |w error| %.4f; "
              "fit_2d %.0f us/frame, %.1f LM iterations, mean |w error| %.4f\n",
              t3, static_cast<double>(it3) / frames, err3, t2, static_cast<double>(it2) / frames, err2);
  EXPECT_LE(err3, 0.05);
  EXPECT_LE(err2, 0.05);
}

// (9) reset() forgets the previous frame.
TEST(ExpressionFitter, ResetForgetsThePreviousFrame) {
  const LandmarkBlendshapeModel model = synthetic_model(10, 1);
  std::mt19937 rng(10);
  ExpressionFitter fitter(model);
  EXPECT_FALSE(fitter.has_previous());
  fitter.fit_3d(observe_3d(model, random_weights(10, rng), {glm::dmat3(1.0), {0, 0, 0.5}}, 0, rng));
  EXPECT_TRUE(fitter.has_previous());
  fitter.reset();
  EXPECT_FALSE(fitter.has_previous());
}

// set_neutral moves the face the fit explains: landmarks observed on a face
// whose neutral differs from the model's (a tracker's calibrated face) are
// fitted exactly once the model takes that neutral, and not before; the
// expression shapes stay the model's. A wrong landmark count is refused.
TEST(ExpressionFitter, SetNeutralFitsTheFaceItIsGiven) {
  LandmarkBlendshapeModel model = synthetic_model(53, 1);
  std::mt19937 rng(11);
  const std::vector<float> truth = random_weights(53, rng);
  LandmarkBlendshapeModel personal = model;
  std::uniform_real_distribution<double> offset(-0.002, 0.002);
  for (glm::dvec3& p : personal.neutral) p += glm::dvec3(offset(rng), offset(rng), offset(rng));
  const Pose pose{head_rotation(10, 5, -3), {0.0, 0.1, 0.6}};
  const Landmarks3d seen = observe_3d(personal, truth, pose, 0, rng);
  ExpressionFitter fitter(model, exact_config());
  const double before = fitter.fit_3d(seen).rms_residual;
  fitter.reset();
  fitter.set_neutral(personal.neutral);
  const ExpressionFit fit = fitter.fit_3d(seen);
  std::printf("personal neutral (2 mm offsets): rms %.2e m with it, %.2e m with the model's; max |w error| %.2e\n",
              fit.rms_residual, before, max_abs_error(fit.weights, truth));
  EXPECT_LT(fit.rms_residual, 1e-6);
  EXPECT_GT(before, 1e-4);
  EXPECT_LT(max_abs_error(fit.weights, truth), 1e-3);
  EXPECT_THROW(fitter.set_neutral(std::vector<glm::dvec3>(67)), std::invalid_argument);
}

// (10) project() is cv::projectPoints for every supported distortion model.
TEST(ExpressionFitter, ProjectMatchesOpenCv) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (std::size_t nd : {0u, 4u, 5u, 8u, 12u}) {
    MonoCamera cam;
    cam.K = cv::Matx33d(700, 0, 330, 0, 690, 250, 0, 0, 1);
    for (std::size_t i = 0; i < nd; ++i) cam.distortion.push_back(0.05 * u(rng));
    cam.R = axis_angle({u(rng), u(rng), 1}, 0.3);
    cam.t = {0.1, 0.0, 0.2};
    std::vector<cv::Point3d> world;
    for (int i = 0; i < 20; ++i) world.emplace_back(0.2 * u(rng), 0.2 * u(rng), 0.8 + 0.2 * u(rng));
    cv::Matx33d r;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r(i, j) = cam.R[j][i];
    cv::Vec3d rvec;
    cv::Rodrigues(r, rvec);
    std::vector<cv::Point2d> expected;
    cv::projectPoints(world, rvec, cv::Vec3d(cam.t.x, cam.t.y, cam.t.z), cv::Mat(cam.K), cam.distortion, expected);
    for (std::size_t i = 0; i < world.size(); ++i) {
      const auto uv = project(cam, {world[i].x, world[i].y, world[i].z});
      ASSERT_TRUE(uv.has_value());
      EXPECT_NEAR(uv->x, expected[i].x, 1e-9) << nd << " coefficients";
      EXPECT_NEAR(uv->y, expected[i].y, 1e-9) << nd << " coefficients";
    }
  }
  EXPECT_FALSE(project(MonoCamera{}, {0, 0, -1}).has_value());
}

template <typename F>
void expect_error(ErrorCode code, F&& f, const std::string& needle) {
  try {
    f();
    ADD_FAILURE() << "no error; expected one mentioning '" << needle << "'";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), code) << e.what();
    EXPECT_NE(e.message().find(needle), std::string::npos) << e.what();
  }
}

// (11) Bad input is an Error naming what is wrong, and leaves the fitter as it was.
TEST(ExpressionFitter, RejectsBadInput) {
  const LandmarkBlendshapeModel model = synthetic_model(10, 1);
  std::mt19937 rng(12);
  const std::vector<float> w(10, 0.2f);
  const Pose pose{glm::dmat3(1.0), {0, 0, 0.5}};
  const Landmarks3d good3 = observe_3d(model, w, pose, 0, rng);
  const MonoRig rig;
  const Landmarks2d good2 = observe_2d(model, w, rig.head(0, 0, 0), rig.camera, 0, rng);
  ExpressionFitter fitter(model);
  const double nan = std::numeric_limits<double>::quiet_NaN();

  Landmarks3d short3 = good3;
  short3.points.pop_back();
  expect_error(ErrorCode::kInput, [&] { fitter.fit_3d(short3); }, "67 observed landmarks");
  Landmarks3d bad_weights = good3;
  bad_weights.weights.assign(60, 1.0f);
  expect_error(ErrorCode::kInput, [&] { fitter.fit_3d(bad_weights); }, "60 landmark weights");
  bad_weights.weights.assign(68, 1.0f);
  bad_weights.weights[7] = -1.0f;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_3d(bad_weights); }, "weight of landmark 7");
  Landmarks3d with_nan = good3;
  with_nan.points[5].y = nan;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_3d(with_nan); }, "landmark 5");
  with_nan.weights.assign(68, 1.0f);
  with_nan.weights[5] = 0.0f;
  EXPECT_NO_THROW(fitter.fit_3d(with_nan));  // a missing landmark may be NaN
  fitter.reset();
  Landmarks3d few = good3;
  few.weights.assign(68, 0.0f);
  few.weights[1] = few.weights[20] = few.weights[40] = 1.0f;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_3d(few); }, "need at least 4");
  Landmarks3d collinear = good3;
  for (std::size_t l = 0; l < 68; ++l) collinear.points[l] = {0.001 * l, 0, 0};
  expect_error(ErrorCode::kInput, [&] { fitter.fit_3d(collinear); }, "collinear");
  EXPECT_FALSE(fitter.has_previous());  // failed fits leave no trace

  Landmarks2d short2 = good2;
  short2.pixels.resize(10);
  expect_error(ErrorCode::kInput, [&] { fitter.fit_2d(short2, rig.camera); }, "10 observed landmarks");
  Landmarks2d nan2 = good2;
  nan2.pixels[3].x = nan;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_2d(nan2, rig.camera); }, "landmark 3");
  MonoCamera cam = rig.camera;
  cam.distortion.resize(14, 0.0);
  expect_error(ErrorCode::kInput, [&] { fitter.fit_2d(good2, cam); }, "14 distortion coefficients");
  cam = rig.camera;
  cam.K(0, 0) = -1;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_2d(good2, cam); }, "focal lengths");
  cam = rig.camera;
  cam.R[0][0] = 2;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_2d(good2, cam); }, "not a rotation");
  cam = rig.camera;
  cam.t.z = nan;
  expect_error(ErrorCode::kInput, [&] { fitter.fit_2d(good2, cam); }, "t is not finite");

  LandmarkBlendshapeModel broken = model;
  broken.deltas[3].pop_back();
  expect_error(ErrorCode::kModel, [&] { ExpressionFitter f(broken); }, "shape 3");
  broken = model;
  broken.names.pop_back();
  expect_error(ErrorCode::kModel, [&] { ExpressionFitter f(broken); }, "9 shape names");
  ExpressionFitter::Config bad;
  bad.iterations = 0;
  EXPECT_THROW(ExpressionFitter(model, bad), std::invalid_argument);
}

// (12) Config::from_config reads every key of an avatar.fit mapping, keeps
// defaults for absent keys, and rejects unknown keys and bad values.
TEST(ExpressionFitter, ConfigFromYaml) {
  const ConfigNode root = ConfigNode::parse(
      "avatar:\n  fit:\n    regularization: 0.5\n    temporal_smoothing: 0.25\n    iterations: 7\n    tolerance: 1.0e-3\n",
      "avatar.yaml");
  const auto c = ExpressionFitter::Config::from_config(root.child("avatar").child("fit"));
  EXPECT_EQ(c.regularization, 0.5);
  EXPECT_EQ(c.temporal_smoothing, 0.25);
  EXPECT_EQ(c.iterations, 7);
  EXPECT_EQ(c.tolerance, 1e-3);
  EXPECT_EQ(c.sparsity, 0.0);
  EXPECT_EQ(ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  sparsity: 0.25\n", "s.yaml").child("fit")).sparsity,
            0.25);

  const ConfigNode empty = ConfigNode::parse("fit:\n  {}\n", "empty.yaml");
  const auto d = ExpressionFitter::Config::from_config(empty.child("fit"));
  EXPECT_EQ(d.iterations, ExpressionFitter::Config{}.iterations);

  expect_error(ErrorCode::kConfig,
               [] { ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  iteratons: 3\n", "typo.yaml").child("fit")); },
               "typo.yaml:2: fit.iteratons: unknown key");
  expect_error(ErrorCode::kConfig,
               [] { ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  regularization: -1\n", "neg.yaml").child("fit")); },
               "fit.regularization: must be");
  expect_error(ErrorCode::kConfig,
               [] { ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  sparsity: 1.5\n", "sp.yaml").child("fit")); },
               "fit.sparsity: must be in [0, 1]");
  expect_error(ErrorCode::kConfig,
               [] { ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  tolerance: 0\n", "tol.yaml").child("fit")); },
               "fit.tolerance");
  const auto relaxed = ExpressionFitter::Config::from_config(
      ConfigNode::parse("fit:\n  relaxed_min_weight: 0.3\n  relaxed_penalty_scale: 0.25\n", "rx.yaml").child("fit"));
  EXPECT_EQ(relaxed.relaxed_min_weight, 0.3);
  EXPECT_EQ(relaxed.relaxed_penalty_scale, 0.25);
  EXPECT_EQ(d.relaxed_min_weight, 0.0);  // off unless asked for
  expect_error(ErrorCode::kConfig,
               [] { ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  relaxed_penalty_scale: 2\n", "rs.yaml").child("fit")); },
               "fit.relaxed_penalty_scale: must be in [0, 1]");
  EXPECT_EQ(d.output_prior_scale, 1.0);  // off unless asked for
  EXPECT_EQ(ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  output_prior_scale: 0\n", "op.yaml").child("fit"))
                .output_prior_scale,
            0.0);
  expect_error(ErrorCode::kConfig,
               [] { ExpressionFitter::Config::from_config(ConfigNode::parse("fit:\n  output_prior_scale: -0.5\n", "on.yaml").child("fit")); },
               "fit.output_prior_scale: must be in [0, 1]");
}

}  // namespace
}  // namespace facestream
