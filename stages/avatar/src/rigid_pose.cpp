#include "facestream/avatar/rigid_pose.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>

namespace facestream {

std::optional<RigidPose> weighted_kabsch(std::span<const glm::dvec3> from, std::span<const glm::dvec3> to,
                                         std::span<const double> c) {
  double total = 0.0;
  glm::dvec3 mean_from{0.0}, mean_to{0.0};
  for (std::size_t i = 0; i < from.size(); ++i) {
    if (c[i] <= 0.0) continue;
    total += c[i];
    mean_from += c[i] * from[i];
    mean_to += c[i] * to[i];
  }
  mean_from /= total;
  mean_to /= total;
  // S = Σ c·(from − μ_from)(to − μ_to)ᵀ; the optimal R = V·diag(1, 1, ±1)·Uᵀ for S = U·Σ·Vᵀ.
  cv::Matx33d s = cv::Matx33d::zeros();
  for (std::size_t i = 0; i < from.size(); ++i) {
    if (c[i] <= 0.0) continue;
    const glm::dvec3 a = from[i] - mean_from, b = to[i] - mean_to;
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) s(r, k) += c[i] * a[r] * b[k];
  }
  cv::Matx31d sigma;
  cv::Matx33d u, vt;
  cv::SVD::compute(s, sigma, u, vt);
  // Rank < 2 leaves a free rotation about the points' line. Relative to the
  // largest singular value: 1e-12 is far below any real face's spread.
  if (!(sigma(0) > 0.0) || sigma(1) <= 1e-12 * sigma(0)) return std::nullopt;
  const cv::Matx33d v = vt.t();
  cv::Matx33d d = cv::Matx33d::eye();
  d(2, 2) = cv::determinant(v * u.t()) < 0.0 ? -1.0 : 1.0;
  const cv::Matx33d r = v * d * u.t();
  RigidPose pose;
  for (int row = 0; row < 3; ++row)
    for (int col = 0; col < 3; ++col) pose.R[col][row] = r(row, col);  // glm is column-major
  pose.t = mean_to - pose.R * mean_from;
  return pose;
}

glm::dmat3 rotation_exp(const glm::dvec3& v) {
  const double theta2 = v.x * v.x + v.y * v.y + v.z * v.z;
  const double theta = std::sqrt(theta2);
  // sin θ/θ and (1 − cos θ)/θ²; Taylor series below 1e-4 rad, where the
  // closed forms lose digits to cancellation.
  const double a = theta < 1e-4 ? 1.0 - theta2 / 6.0 : std::sin(theta) / theta;
  const double b = theta < 1e-4 ? 0.5 - theta2 / 24.0 : (1.0 - std::cos(theta)) / theta2;
  glm::dmat3 k(0.0);  // [v]×, column-major: k[col][row]
  k[1][0] = -v.z;
  k[2][0] = v.y;
  k[0][1] = v.z;
  k[2][1] = -v.x;
  k[0][2] = -v.y;
  k[1][2] = v.x;
  return glm::dmat3(1.0) + a * k + b * (k * k);
}

double rotation_angle(const glm::dmat3& R) {
  const double cos_angle = std::clamp((R[0][0] + R[1][1] + R[2][2] - 1.0) / 2.0, -1.0, 1.0);
  // acos loses precision near 0; the skew part gives sin θ accurately there.
  const double sin_angle = 0.5 * std::sqrt((R[1][2] - R[2][1]) * (R[1][2] - R[2][1]) +
                                           (R[2][0] - R[0][2]) * (R[2][0] - R[0][2]) +
                                           (R[0][1] - R[1][0]) * (R[0][1] - R[1][0]));
  return std::atan2(sin_angle, cos_angle);
}

}  // namespace facestream
