// DeformableFaceModel: the rig's expressive face with all its expression
// shapes, as a point model the avatar drives (deformable_face.h).
#include "facestream/avatar/deformable_face.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

#include <fmt/format.h>
#include <glm/common.hpp>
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

  // Sample s on triangle t of the deformed mesh: the one formula deform()
  // and deform_within() share, so their points agree bit for bit.
  static glm::vec3 sample_position(const glm::vec3& b, const glm::uvec3& t, const std::vector<glm::vec3>& vertices) {
    return b.x * vertices[t.x] + b.y * vertices[t.y] + b.z * vertices[t.z];
  }
  static glm::vec3 sample_normal(const glm::vec3& b, const glm::uvec3& t, const std::vector<glm::vec3>& vertex_normals) {
    return glm::normalize(b.x * vertex_normals[t.x] + b.y * vertex_normals[t.y] + b.z * vertex_normals[t.z]);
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
      positions[i] = sample_position(face.sample_barycentric[s], t, vertices);
      normals[i] = sample_normal(face.sample_barycentric[s], t, vertex_normals);
    }
  }

  // The triangles in clusters by where their neutral centroid lies (cubes
  // of kClusterM), for deform_within(): cluster c holds the triangles
  // cluster_triangles[cluster_start[c] … cluster_start[c + 1]) (their
  // vertices, the triangles ascending) and uses the vertices
  // cluster_vertices[vertex_start[c] … vertex_start[c + 1]), whose deformed
  // bounds decide whether any of its triangles can meet a region. The
  // samples of the j-th triangle in that order are packed_samples[
  // packed_start[j] … packed_start[j + 1]) with their barycentric
  // coordinates beside them: what a cluster reads is contiguous.
  static constexpr float kClusterM = 0.01f;
  std::vector<std::uint32_t> cluster_start;
  std::vector<glm::uvec3> cluster_triangles;
  std::vector<std::uint32_t> vertex_start;
  std::vector<std::uint32_t> cluster_vertices;
  std::vector<std::uint32_t> packed_start;
  std::vector<std::uint32_t> packed_samples;
  std::vector<glm::vec3> packed_barycentric;

  void index_triangle_clusters() {
    const std::size_t T = face.triangles.size();
    std::vector<std::array<int, 3>> cell(T);
    for (std::size_t t = 0; t < T; ++t) {
      const glm::vec3 c = (face.neutral[face.triangles[t].x] + face.neutral[face.triangles[t].y] +
                           face.neutral[face.triangles[t].z]) / 3.0f;
      for (int a = 0; a < 3; ++a) cell[t][static_cast<std::size_t>(a)] = static_cast<int>(std::floor(c[a] / kClusterM));
    }
    std::vector<std::uint32_t> order(T);
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return cell[a] < cell[b]; });
    cluster_start.clear();
    cluster_triangles.clear();
    for (std::size_t k = 0; k < T; ++k) {
      if (k == 0 || cell[order[k]] != cell[order[k - 1]]) cluster_start.push_back(static_cast<std::uint32_t>(k));
      cluster_triangles.push_back(face.triangles[order[k]]);
    }
    const std::size_t C = cluster_start.size();
    cluster_start.push_back(static_cast<std::uint32_t>(T));
    vertex_start.assign(1, 0);
    cluster_vertices.clear();
    for (std::size_t c = 0; c < C; ++c) {
      const std::size_t from = cluster_vertices.size();
      for (std::uint32_t j = cluster_start[c]; j < cluster_start[c + 1]; ++j)
        for (const std::uint32_t v : {cluster_triangles[j].x, cluster_triangles[j].y, cluster_triangles[j].z})
          cluster_vertices.push_back(v);
      std::sort(cluster_vertices.begin() + static_cast<std::ptrdiff_t>(from), cluster_vertices.end());
      cluster_vertices.erase(std::unique(cluster_vertices.begin() + static_cast<std::ptrdiff_t>(from), cluster_vertices.end()),
                             cluster_vertices.end());
      vertex_start.push_back(static_cast<std::uint32_t>(cluster_vertices.size()));
    }
    // Samples by triangle (counting sort, ascending within a triangle), then
    // packed in cluster order.
    std::vector<std::uint32_t> first(T + 1, 0);
    for (const std::uint32_t t : face.sample_triangle) ++first[t + 1];
    for (std::size_t t = 1; t <= T; ++t) first[t] += first[t - 1];
    std::vector<std::uint32_t> by_triangle(face.sample_triangle.size());
    std::vector<std::uint32_t> fill(first.begin(), first.end() - 1);
    for (std::uint32_t s = 0; s < face.sample_triangle.size(); ++s) by_triangle[fill[face.sample_triangle[s]]++] = s;
    packed_start.assign(1, 0);
    packed_samples.clear();
    packed_barycentric.clear();
    for (const std::uint32_t t : order) {
      for (std::uint32_t k = first[t]; k < first[t + 1]; ++k) {
        packed_samples.push_back(by_triangle[k]);
        packed_barycentric.push_back(face.sample_barycentric[by_triangle[k]]);
      }
      packed_start.push_back(static_cast<std::uint32_t>(packed_samples.size()));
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
  m.index_triangle_clusters();
  m.face.deltas.clear();
  m.face.deltas.shrink_to_fit();

  // The neutral points: the deform path itself at w = 0, so they agree exactly.
  const std::vector<float> zero(K, 0.0f);
  std::vector<std::uint32_t> all(m.face.sample_triangle.size());
  std::iota(all.begin(), all.end(), 0u);
  m.evaluate(zero, all, m.neutral.positions, m.neutral.normals);
  m.neutral.colors = m.face.sample_albedo;
  RenderConfig::Radius radius = RenderConfig{}.radius;
  radius.h_l_min = RenderConfig::Radius::kUniformSamplesHlMin;  // the face's samples are uniform
  m.neutral.radii = splat_radii(m.neutral.positions, radius);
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

void DeformableFaceModel::deform_within(std::span<const float> weights, std::span<const Bounds> regions,
                                        float min_normal_z, std::vector<std::uint32_t>& indices, Surfels& out) const {
  const Impl& m = *impl_;
  m.check_weights(weights, "deform_within");
  std::vector<glm::vec3> vertices, vertex_normals;
  m.deform_vertices(weights, vertices);
  m.face.vertex_normals(vertices, vertex_normals);
  indices.clear();
  out.positions.clear();
  out.normals.clear();
  out.colors.clear();
  out.weights.clear();
  out.labels.clear();
  out.radii.clear();
  const auto inside = [&](const glm::vec3& p) {
    for (const Bounds& b : regions)
      if (p.x >= b.min.x && p.x <= b.max.x && p.y >= b.min.y && p.y <= b.max.y && p.z >= b.min.z && p.z <= b.max.z)
        return true;
    return false;
  };
  const auto meets = [&](const glm::vec3& lo, const glm::vec3& hi) {
    for (const Bounds& b : regions)
      if (!(hi.x < b.min.x || lo.x > b.max.x || hi.y < b.min.y || lo.y > b.max.y || hi.z < b.min.z || lo.z > b.max.z))
        return true;
    return false;
  };
  // The samples of the j-th triangle in cluster order that lie inside a
  // region and face far enough towards +z.
  constexpr float kSlackM = 1e-5f;
  const auto visit_triangle = [&](std::uint32_t j) {
    const std::uint32_t first = m.packed_start[j], end = m.packed_start[j + 1];
    if (first == end) return;
    const glm::uvec3 t = m.cluster_triangles[j];
    const glm::vec3 a = vertices[t.x], b = vertices[t.y], c = vertices[t.z];
    // A point is a convex combination of the three vertices (bind_samples
    // clamps and normalises its coordinates), up to float rounding, which
    // for coordinates under a metre is below 0.1 µm: the triangle's bounds
    // widened by kSlackM (10 µm) hold it.
    if (!meets(glm::min(a, glm::min(b, c)) - kSlackM, glm::max(a, glm::max(b, c)) + kSlackM)) return;
    // A point's normal interpolates its vertices' normals: with none of them
    // facing +z its z is ≤ 0 (the interpolation is convex).
    if (min_normal_z > 0 && vertex_normals[t.x].z <= 0 && vertex_normals[t.y].z <= 0 && vertex_normals[t.z].z <= 0) return;
    for (std::uint32_t k = first; k < end; ++k) {
      const glm::vec3& bary = m.packed_barycentric[k];
      const glm::vec3 p = Impl::sample_position(bary, t, vertices);
      if (!inside(p)) continue;
      const glm::vec3 n = Impl::sample_normal(bary, t, vertex_normals);
      if (n.z < min_normal_z) continue;
      indices.push_back(m.packed_samples[k]);
      out.positions.push_back(p);
      out.normals.push_back(n);
    }
  };
  // Whole clusters first: their deformed vertices' bounds hold their
  // triangles' (and so their points, within the same slack).
  for (std::size_t c = 0; c + 1 < m.cluster_start.size(); ++c) {
    glm::vec3 lo(std::numeric_limits<float>::infinity()), hi(-std::numeric_limits<float>::infinity());
    for (std::uint32_t k = m.vertex_start[c]; k < m.vertex_start[c + 1]; ++k) {
      lo = glm::min(lo, vertices[m.cluster_vertices[k]]);
      hi = glm::max(hi, vertices[m.cluster_vertices[k]]);
    }
    if (!meets(lo - kSlackM, hi + kSlackM)) continue;
    for (std::uint32_t j = m.cluster_start[c]; j < m.cluster_start[c + 1]; ++j) visit_triangle(j);
  }
}

}  // namespace facestream
