// Rigid motions of landmark sets: weighted Kabsch/Umeyama alignment without
// scale, the rotation exponential map and a rotation's angle. The expression
// fitter aligns its model with them; the multi-view tracker predicts poses
// and keeps its neutral calibration free of a rigid motion.
//
// Umeyama, "Least-squares estimation of transformation parameters between
// two point patterns", IEEE TPAMI 13(4), 1991 (with the scale fixed at 1).
#pragma once

#include <optional>
#include <span>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

namespace facestream {

struct RigidPose {
  glm::dmat3 R{1.0};  ///< x_to = R·x_from + t
  glm::dvec3 t{0.0};
};

/// The rotation and translation minimising Σ_i c_i‖R·from_i + t − to_i‖²
/// (Kabsch with weights; a proper rotation, det +1, never a reflection).
/// Returns nullopt if the weighted cross-covariance has rank < 2 (points
/// collinear or coincident: the rotation is undetermined).
/// from, to, c: equally long; c_i ≥ 0 with at least one c_i > 0.
std::optional<RigidPose> weighted_kabsch(std::span<const glm::dvec3> from, std::span<const glm::dvec3> to,
                                         std::span<const double> c);

/// exp([v]×): the rotation by |v| radians about v (Rodrigues' formula).
glm::dmat3 rotation_exp(const glm::dvec3& v);

/// The angle of a rotation matrix in radians, in [0, π].
double rotation_angle(const glm::dmat3& R);

}  // namespace facestream
