// DeformableFaceModel: the rig's expressive face with all its expression
// shapes, as a point model the avatar drives (deformable_face.h).
#include "facestream/avatar/deformable_face.h"

#include <cmath>
#include <numeric>

#include <fmt/format.h>
#include <glm/geometric.hpp>

#include "facestream/core/error.h"
#include "facestream/gpu/splat_renderer.h"
#include "facestream/avatar/expressive_face.h"

namespace facestream {

struct DeformableFaceModel::Impl {
  // One expression shape, sparse: only the vertices it moves (a non-zero
  // delta), so deforming costs what the used shapes touch. Adding the
  // skipped zero deltas would change no bit (weights are finite).
  struct SparseShape {
    std::vector<std::uint32_t> vertices;
    std::vector<glm::vec3> deltas;
  };

  face_mesh::ExpressiveFace face;  // its dense `deltas` are dropped once the sparse shapes are built
  std::vector<SparseShape> shapes;                     // K
  std::vector<std::vector<glm::vec3>> landmark_deltas;  // K × 68
  Surfels neutral;
  std::string description;

  void check_weights(std::span<const float> weights, const char* what) const {
    if (weights.size() != shapes.size())
      fail(ErrorCode::kInput, "DeformableFaceModel::{}: {} weights given, the model has {} shapes ({})", what,
           weights.size(), shapes.size(), description);
    for (std::size_t k = 0; k < weights.size(); ++k)
      if (!std::isfinite(weights[k]))
        fail(ErrorCode::kInput, "DeformableFaceModel::{}: weight {} ('{}') is not finite", what, k,
             face.expression_names[k]);
  }

  // Mesh vertices v(w) = n + Σ_k w_k·Δ_k, shapes in order k = 0 … K−1 (the
  // same order and arithmetic as landmarks(), so the two agree bit for bit).
  void deform_vertices(std::span<const float> weights, std::vector<glm::vec3>& vertices) const {
    vertices = face.neutral;
    for (std::size_t k = 0; k < shapes.size(); ++k) {
      const float w = weights[k];
      if (w == 0.0f) continue;
      const SparseShape& s = shapes[k];
      for (std::size_t i = 0; i < s.vertices.size(); ++i) vertices[s.vertices[i]] += w * s.deltas[i];
    }
  }

  // Positions and normals of `samples` under `weights` (checked by the caller).
  void evaluate(std::span<const float> weights, std::span<const std::uint32_t> samples, std::vector<glm::vec3>& positions,
                std::vector<glm::vec3>& normals) const {
    std::vector<glm::vec3> vertices, vertex_normals;
    deform_vertices(weights, vertices);
    face.vertex_normals(vertices, vertex_normals);
    positions.resize(samples.size());
    normals.resize(samples.size());
    for (std::size_t i = 0; i < samples.size(); ++i) {
      const std::uint32_t s = samples[i];
      const glm::uvec3 t = face.triangles[face.sample_triangle[s]];
      const glm::vec3 b = face.sample_barycentric[s];
      positions[i] = b.x * vertices[t.x] + b.y * vertices[t.y] + b.z * vertices[t.z];
      normals[i] = glm::normalize(b.x * vertex_normals[t.x] + b.y * vertex_normals[t.y] + b.z * vertex_normals[t.z]);
    }
  }
};

DeformableFaceModel::DeformableFaceModel(const FaceModelConfig& face, std::uint64_t seed,
                                         const std::optional<Identity>& identity, const DataRoot& data,
                                         const ProgressFn& progress)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  // Two ways to name the identity (the argument, face.identity) must not
  // disagree; either one alone is the face's.
  FaceModelConfig config = face;
  if (identity) {
    if (face.identity >= 0 && (face.identity != identity->index || face.identity_weight != identity->weight))
      fail(ErrorCode::kConfig, "DeformableFaceModel: identity {} (weight {:g}) given twice, and the face config says {} (weight {:g})",
           identity->index, identity->weight, face.identity, face.identity_weight);
    if (identity->index < 0 || identity->index > 9 || !std::isfinite(identity->weight))
      fail(ErrorCode::kInput, "DeformableFaceModel: ICT identity {} (weight {}): the index must be 0 … 9 and the weight finite",
           identity->index, identity->weight);
    config.identity = identity->index;
    config.identity_weight = identity->weight;
  }
  const bool has_identity = config.identity >= 0;
  const bool have_data = has_dataset(data, "ict-facekit") && has_dataset(data, "imm");
  // An identity asks for the ICT face: with face.model auto and no datasets,
  // require_dataset then names what is missing.
  const bool ict = config.model == FaceModelConfig::Model::kIct ||
                   (config.model == FaceModelConfig::Model::kAuto && (have_data || has_identity));
  if (ict) {
    const auto ict_dir = require_dataset(data, "ict-facekit", {"generic_neutral_mesh.obj", "vertex_indices.json"});
    const auto imm_dir = require_dataset(data, "imm");
    // Names first (cheap), so the loader reads every shape: the procedural
    // fallback aside, expression_names() is always ICT's full list.
    m.face = face_mesh::load_ict_face(ict_dir, imm_dir, config, face_mesh::ict_expression_names(ict_dir), seed, progress);
    m.description = m.face.description;
  } else {
    if (has_identity)
      fail(ErrorCode::kInput, "DeformableFaceModel: identity {} needs the ICT FaceKit face; face.model is procedural",
           config.identity);
    m.face = face_mesh::make_procedural_face(config.points, seed);
    m.description = m.face.description;
  }

  // Sparse shapes and the landmark basis, then drop the dense deltas.
  const std::size_t K = m.face.expression_names.size();
  m.shapes.resize(K);
  m.landmark_deltas.assign(K, std::vector<glm::vec3>(m.face.landmark_vertices.size(), glm::vec3(0.0f)));
  for (std::size_t k = 0; k < K; ++k) {
    if (k >= m.face.deltas.size() || m.face.deltas[k].empty())
      throw std::logic_error(fmt::format("DeformableFaceModel: shape '{}' was not loaded", m.face.expression_names[k]));
    const std::vector<glm::vec3>& d = m.face.deltas[k];
    for (std::size_t v = 0; v < d.size(); ++v)
      if (d[v] != glm::vec3(0.0f)) {
        m.shapes[k].vertices.push_back(static_cast<std::uint32_t>(v));
        m.shapes[k].deltas.push_back(d[v]);
      }
    for (std::size_t l = 0; l < m.face.landmark_vertices.size(); ++l) m.landmark_deltas[k][l] = d[m.face.landmark_vertices[l]];
  }
  m.face.deltas.clear();
  m.face.deltas.shrink_to_fit();

  // The neutral points: the deform path itself at w = 0, so they agree exactly.
  const std::vector<float> zero(K, 0.0f);
  std::vector<std::uint32_t> all(m.face.sample_triangle.size());
  std::iota(all.begin(), all.end(), 0u);
  m.evaluate(zero, all, m.neutral.positions, m.neutral.normals);
  m.neutral.colors = m.face.sample_albedo;
  m.neutral.radii = splat_radii(m.neutral.positions, RenderConfig{}.radius);
}

DeformableFaceModel::~DeformableFaceModel() = default;
DeformableFaceModel::DeformableFaceModel(DeformableFaceModel&&) noexcept = default;
DeformableFaceModel& DeformableFaceModel::operator=(DeformableFaceModel&&) noexcept = default;

const std::string& DeformableFaceModel::description() const noexcept { return impl_->description; }

const std::vector<std::string>& DeformableFaceModel::expression_names() const noexcept {
  return impl_->face.expression_names;
}

std::size_t DeformableFaceModel::point_count() const noexcept { return impl_->neutral.size(); }

const Surfels& DeformableFaceModel::neutral_points() const noexcept { return impl_->neutral; }

glm::vec3 DeformableFaceModel::pivot() const noexcept { return impl_->face.pivot; }

LandmarkBlendshapeModel DeformableFaceModel::landmark_model() const {
  const Impl& m = *impl_;
  LandmarkBlendshapeModel model;
  for (const std::uint32_t v : m.face.landmark_vertices) model.neutral.emplace_back(m.face.neutral[v]);
  model.names = m.face.expression_names;
  for (const auto& shape : m.landmark_deltas) {
    std::vector<glm::dvec3>& d = model.deltas.emplace_back();
    for (const glm::vec3& x : shape) d.emplace_back(x);
  }
  return model;
}

std::vector<glm::vec3> DeformableFaceModel::landmarks(std::span<const float> weights) const {
  const Impl& m = *impl_;
  m.check_weights(weights, "landmarks");
  std::vector<glm::vec3> out;
  for (const std::uint32_t v : m.face.landmark_vertices) out.push_back(m.face.neutral[v]);
  for (std::size_t k = 0; k < m.shapes.size(); ++k) {
    const float w = weights[k];
    if (w == 0.0f) continue;
    for (std::size_t l = 0; l < out.size(); ++l) out[l] += w * m.landmark_deltas[k][l];
  }
  return out;
}

void DeformableFaceModel::deform(std::span<const float> weights, std::span<const std::uint32_t> samples,
                                 Surfels& out) const {
  const Impl& m = *impl_;
  m.check_weights(weights, "deform");
  const std::size_t n = m.neutral.size();
  for (std::size_t i = 0; i < samples.size(); ++i)
    if (samples[i] >= n)
      fail(ErrorCode::kInput, "DeformableFaceModel::deform: sample {} is index {}, the model has {} points", i,
           samples[i], n);
  m.evaluate(weights, samples, out.positions, out.normals);
  out.colors.resize(samples.size());
  out.radii.resize(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    out.colors[i] = m.neutral.colors[samples[i]];
    out.radii[i] = m.neutral.radii[samples[i]];
  }
  out.weights.clear();
  out.labels.clear();
}

}  // namespace facestream
