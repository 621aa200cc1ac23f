// ExpressiveFace: a triangle mesh with blend shapes, densely sampled into
// surfels that stay bound (triangle + barycentric coordinates) to the mesh,
// so any expression moves the points with the skin: what DeformableFaceModel
// (the avatar) and the virtual rig (replay/) are built on.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/gtc/type_precision.hpp>
#include <opencv2/core/mat.hpp>

#include "facestream/core/progress.h"
#include "facestream/avatar/face_model_config.h"

namespace facestream::face_mesh {

struct ExpressiveFace {
  std::string description;                       ///< "ict-facekit + imm/01-1m.jpg", "procedural"
  std::vector<glm::vec3> neutral;                ///< per mesh vertex, metres, model frame (+y up, face looks down +z)
  std::vector<std::uint32_t> smooth_group;       ///< per mesh vertex: seam copies share a group (normals accumulate per group)
  std::vector<glm::uvec3> triangles;             ///< the rendered triangles
  std::vector<std::string> expression_names;     ///< every shape the model has (the ground-truth schema)
  /// Per expression name: per mesh vertex offset (metres) at weight 1; empty
  /// for shapes the animation does not use (not loaded).
  std::vector<std::vector<glm::vec3>> deltas;
  std::vector<std::uint32_t> landmark_vertices;  ///< 68 mesh vertices in Multi-PIE/iBUG order
  glm::vec3 pivot{0.0f};                         ///< rotation centre of the head, model frame, metres

  // The bound surfels.
  std::vector<std::uint32_t> sample_triangle;    ///< index into `triangles`
  std::vector<glm::vec3> sample_barycentric;
  std::vector<glm::u8vec3> sample_albedo;        ///< sRGB

  cv::Mat texture;                               ///< the albedo texture (BGR), empty if none

  /// Vertex positions for `weights` (one per expression_names entry).
  void deform(const std::vector<float>& weights, std::vector<glm::vec3>& vertices) const;
  /// Area-weighted vertex normals of `vertices` over `triangles`, smooth across seams.
  void vertex_normals(const std::vector<glm::vec3>& vertices, std::vector<glm::vec3>& normals) const;
};

/// The ICT FaceKit face coloured from IMM photo `config.imm_image`
/// (see replay/RIG.md). Loads only the expression shapes in `used_shapes`.
/// With config.identity ≥ 0, the neutral (mesh, texture warp, samples) is
/// generic + config.identity_weight · (identity − generic) of that ICT
/// identity shape; expression deltas stay those of the generic face (ICT's
/// linear model adds both), and the description ends in
/// " + identity003 (weight 1)". Throws Error(kData) naming the missing files,
/// Error(kConfig) for an expression name the model does not have,
/// Error(kInput) for an identity index outside −1 … 9 or a non-finite weight.
ExpressiveFace load_ict_face(const std::filesystem::path& ict_dir, const std::filesystem::path& imm_dir,
                             const FaceModelConfig& config, const std::vector<std::string>& used_shapes,
                             std::uint64_t seed, const ProgressFn& progress);

/// The ICT FaceKit expression names (vertex_indices.json `expressions`, the
/// order of ExpressiveFace::expression_names). Throws Error(kData) if the
/// file cannot be opened.
std::vector<std::string> ict_expression_names(const std::filesystem::path& ict_dir);

/// A procedural head (an ellipsoid with painted brows, eyes, nose shading
/// and mouth, with jawOpen and eyeBlink shapes) that the stock Viola–Jones
/// frontal cascade detects; for machines without the datasets.
ExpressiveFace make_procedural_face(std::size_t points, std::uint64_t seed);

/// Binds samples produced by sample_mesh (grouped by triangle in mesh
/// order) to their triangles: fills sample_triangle and sample_barycentric.
void bind_samples(const std::vector<glm::vec3>& positions, ExpressiveFace& face);

}  // namespace facestream::face_mesh
