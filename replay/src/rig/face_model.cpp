#include "facestream/replay/face_model.h"

#include <glm/geometric.hpp>

#include "facestream/gpu/splat_renderer.h"
#include "expressive_face.h"

namespace facestream {

FacePointModel load_face_point_model(const RigConfig::Face& face, std::uint64_t seed, const DataRoot& data,
                                     const ProgressFn& progress) {
  const bool have_data = has_dataset(data, "ict-facekit") && has_dataset(data, "imm");
  rig::ExpressiveFace ef;
  if (face.model == RigConfig::Face::Model::kIct || (face.model == RigConfig::Face::Model::kAuto && have_data)) {
    const auto ict = require_dataset(data, "ict-facekit", {"generic_neutral_mesh.obj", "vertex_indices.json"});
    const auto imm = require_dataset(data, "imm");
    ef = rig::load_ict_face(ict, imm, face, {}, seed, progress);
  } else {
    ef = rig::make_procedural_face(face.points, seed);
  }
  std::vector<glm::vec3> vertices, normals;
  ef.deform(std::vector<float>(ef.expression_names.size(), 0.0f), vertices);
  ef.vertex_normals(vertices, normals);
  FacePointModel model;
  model.description = ef.description;
  model.pivot = ef.pivot;
  const std::size_t n = ef.sample_triangle.size();
  Surfels& s = model.points;
  s.positions.resize(n);
  s.normals.resize(n);
  s.colors = ef.sample_albedo;
  for (std::size_t i = 0; i < n; ++i) {
    const glm::uvec3 t = ef.triangles[ef.sample_triangle[i]];
    const glm::vec3 b = ef.sample_barycentric[i];
    s.positions[i] = b.x * vertices[t.x] + b.y * vertices[t.y] + b.z * vertices[t.z];
    s.normals[i] = glm::normalize(b.x * normals[t.x] + b.y * normals[t.y] + b.z * normals[t.z]);
  }
  s.radii = splat_radii(s.positions, RenderConfig{}.radius);
  for (const std::uint32_t v : ef.landmark_vertices) model.landmarks_ibug68.push_back(vertices[v]);
  return model;
}

}  // namespace facestream
