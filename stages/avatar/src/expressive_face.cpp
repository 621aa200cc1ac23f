// The rig's expressive face: ICT FaceKit geometry and blend shapes, coloured
// from an IMM photograph by a piecewise-affine warp through corresponding
// landmarks into the ICT UV layout (replay/RIG.md), or a procedural head.
//
// References: ICT FaceKit (Li et al., "Learning Formation of Physically-Based
// Face Attributes", CVPR 2020; github.com/ICT-VGL/ICT-FaceKit); IMM face
// database (Stegmann, Ersbøll, Larsen, "FAME – a flexible appearance
// modelling environment", IEEE TMI 22(10), 2003); piecewise-affine warps as
// in Cootes, Edwards, Taylor, "Active Appearance Models", PAMI 23(6), 2001.
#include "facestream/avatar/expressive_face.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/aam/landmarks.h"
#include "facestream/core/error.h"
#include "facestream/geometry/mesh.h"
#include "facestream/geometry/mesh_sampling.h"

namespace facestream {

namespace face_mesh {
namespace {

constexpr double kIctUnitsToMetres = 0.01;  // ICT FaceKit OBJs are in centimetres

// ICT FaceKit vertex ranges (its README, "Face Model Topology"), by what the
// rig does with them.
enum class IctRegion { kSkin, kMouthSocket, kEyeSocket, kGums, kTeeth, kSclera, kIris, kDropped };

IctRegion ict_region(std::uint32_t v) {
  if (v <= 11247) return IctRegion::kSkin;          // face + head and neck
  if (v <= 13293) return IctRegion::kMouthSocket;
  if (v <= 14061) return IctRegion::kEyeSocket;
  if (v <= 17038) return IctRegion::kGums;          // gums and tongue
  if (v <= 21450) return IctRegion::kTeeth;
  if (v <= 22220) return IctRegion::kSclera;        // left eye
  if (v <= 23020) return IctRegion::kIris;
  if (v <= 23790) return IctRegion::kSclera;        // right eye
  if (v <= 24590) return IctRegion::kIris;
  return IctRegion::kDropped;  // lacrimal fluid, eye blend/occlusion shells, eyelash strips: thin shader geometry
}

// Fixed albedo (sRGB) of the parts a frontal photo cannot colour.
glm::u8vec3 region_albedo(IctRegion r) {
  switch (r) {
    case IctRegion::kMouthSocket: return {70, 28, 30};
    case IctRegion::kEyeSocket: return {40, 25, 25};
    case IctRegion::kGums: return {160, 70, 72};
    case IctRegion::kTeeth: return {222, 212, 190};
    case IctRegion::kSclera: return {228, 222, 214};
    case IctRegion::kIris: return {62, 42, 30};
    default: return {0, 0, 0};
  }
}

// The OBJ's `v` lines only (blend shapes share the neutral's topology, so
// positions are all that is needed), in file units.
std::vector<glm::vec3> read_obj_positions(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) fail(ErrorCode::kData, "cannot open ICT shape '{}'", file.string());
  std::vector<glm::vec3> v;
  std::string line;
  while (std::getline(in, line)) {
    if (line.size() < 2 || line[0] != 'v' || line[1] != ' ') continue;
    glm::vec3 p;
    if (std::sscanf(line.c_str() + 2, "%f %f %f", &p.x, &p.y, &p.z) != 3)
      fail(ErrorCode::kFormat, "'{}': malformed vertex line '{}'", file.string(), line);
    v.push_back(p);
  }
  return v;
}

// IMM .asf: 58 points in relative coordinates (7 or 10 fields per point line).
std::vector<cv::Point2d> read_imm_points(const std::filesystem::path& file, int width, int height) {
  std::ifstream in(file);
  if (!in) fail(ErrorCode::kData, "cannot open IMM annotation '{}'", file.string());
  std::vector<cv::Point2d> points;
  std::string line;
  bool count_seen = false;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    std::vector<double> values;
    double value = 0;
    while (fields >> value) values.push_back(value);
    if (!count_seen) {  // the first non-comment line is the point count
      count_seen = true;
      continue;
    }
    if (values.size() >= 7) points.emplace_back(values[2] * width, values[3] * height);
  }
  if (points.size() != 58)
    fail(ErrorCode::kFormat, "'{}': expected 58 IMM landmarks, read {}", file.string(), points.size());
  return points;
}

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}

// Piecewise-affine map from the ICT frontal plane to photo pixels: Delaunay
// triangles over the corresponding landmarks plus a frame of anchor points
// carried by the least-squares affine map, so every frontal point maps.
class PiecewiseAffineWarp {
 public:
  PiecewiseAffineWarp(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to, cv::Rect2d frame) {
    // Global affine (least squares) for the anchors.
    cv::Mat A(static_cast<int>(from.size()) * 2, 6, CV_64F, cv::Scalar(0)), b(static_cast<int>(from.size()) * 2, 1, CV_64F);
    for (int i = 0; i < static_cast<int>(from.size()); ++i) {
      A.at<double>(2 * i, 0) = from[i].x, A.at<double>(2 * i, 1) = from[i].y, A.at<double>(2 * i, 2) = 1;
      A.at<double>(2 * i + 1, 3) = from[i].x, A.at<double>(2 * i + 1, 4) = from[i].y, A.at<double>(2 * i + 1, 5) = 1;
      b.at<double>(2 * i) = to[i].x, b.at<double>(2 * i + 1) = to[i].y;
    }
    cv::Mat m;
    cv::solve(A, b, m, cv::DECOMP_SVD);
    auto affine = [&](cv::Point2d p) {
      return cv::Point2d(m.at<double>(0) * p.x + m.at<double>(1) * p.y + m.at<double>(2),
                         m.at<double>(3) * p.x + m.at<double>(4) * p.y + m.at<double>(5));
    };
    src_ = from;
    dst_ = to;
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) {
        if (i > 0 && i < 3 && j > 0 && j < 3) continue;  // the frame only
        const cv::Point2d p(frame.x + frame.width * i / 3.0, frame.y + frame.height * j / 3.0);
        src_.push_back(p);
        dst_.push_back(affine(p));
      }
    cv::Subdiv2D subdiv(cv::Rect(static_cast<int>(std::floor(frame.x)) - 2, static_cast<int>(std::floor(frame.y)) - 2,
                                 static_cast<int>(std::ceil(frame.width)) + 5, static_cast<int>(std::ceil(frame.height)) + 5));
    for (const auto& p : src_) subdiv.insert(cv::Point2f(static_cast<float>(p.x), static_cast<float>(p.y)));
    std::vector<cv::Vec6f> list;
    subdiv.getTriangleList(list);
    auto find = [&](float x, float y) {
      for (std::size_t k = 0; k < src_.size(); ++k)
        if (std::abs(src_[k].x - x) < 1e-3 && std::abs(src_[k].y - y) < 1e-3) return static_cast<int>(k);
      return -1;
    };
    for (const cv::Vec6f& t : list) {
      const int a = find(t[0], t[1]), bb = find(t[2], t[3]), c = find(t[4], t[5]);
      if (a >= 0 && bb >= 0 && c >= 0) triangles_.push_back({a, bb, c});
    }
  }

  /// Maps a frontal point; points outside every triangle use the nearest
  /// triangle's affine extension.
  cv::Point2d operator()(cv::Point2d p) const {
    double best_outside = 1e300;
    cv::Point2d best;
    for (std::size_t k = 0; k < triangles_.size(); ++k) {
      const std::size_t t = (k + last_) % triangles_.size();
      const auto& tri = triangles_[t];
      const cv::Point2d a = src_[tri[0]], b = src_[tri[1]], c = src_[tri[2]];
      const double d = (b.y - c.y) * (a.x - c.x) + (c.x - b.x) * (a.y - c.y);
      if (std::abs(d) < 1e-18) continue;
      const double l0 = ((b.y - c.y) * (p.x - c.x) + (c.x - b.x) * (p.y - c.y)) / d;
      const double l1 = ((c.y - a.y) * (p.x - c.x) + (a.x - c.x) * (p.y - c.y)) / d;
      const double l2 = 1 - l0 - l1;
      const cv::Point2d q = l0 * dst_[tri[0]] + l1 * dst_[tri[1]] + l2 * dst_[tri[2]];
      const double outside = std::max({0.0, -l0, -l1, -l2});
      if (outside == 0.0) {
        last_ = t;
        return q;
      }
      if (outside < best_outside) best_outside = outside, best = q;
    }
    return best;
  }

 private:
  std::vector<cv::Point2d> src_, dst_;
  std::vector<std::array<int, 3>> triangles_;
  mutable std::size_t last_ = 0;  // frontal points arrive in coherent order: start where the last one was
};

cv::Vec3d sample_bilinear(const cv::Mat& image, cv::Point2d p) {
  const double x = std::clamp(p.x, 0.0, image.cols - 1.001), y = std::clamp(p.y, 0.0, image.rows - 1.001);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const double fx = x - x0, fy = y - y0;
  cv::Vec3d out;
  for (int c = 0; c < 3; ++c)
    out[c] = (1 - fx) * (1 - fy) * image.at<cv::Vec3b>(y0, x0)[c] + fx * (1 - fy) * image.at<cv::Vec3b>(y0, x0 + 1)[c] +
             (1 - fx) * fy * image.at<cv::Vec3b>(y0 + 1, x0)[c] + fx * fy * image.at<cv::Vec3b>(y0 + 1, x0 + 1)[c];
  return out;
}

}  // namespace

void ExpressiveFace::deform(const std::vector<float>& weights, std::vector<glm::vec3>& vertices) const {
  vertices = neutral;
  for (std::size_t k = 0; k < deltas.size() && k < weights.size(); ++k) {
    if (deltas[k].empty() || weights[k] == 0.0f) continue;
    const float w = weights[k];
    for (std::size_t v = 0; v < vertices.size(); ++v) vertices[v] += w * deltas[k][v];
  }
}

void ExpressiveFace::vertex_normals(const std::vector<glm::vec3>& vertices, std::vector<glm::vec3>& normals) const {
  std::vector<glm::vec3> group(vertices.size(), glm::vec3(0.0f));
  for (const glm::uvec3& t : triangles) {
    const glm::vec3 n = glm::cross(vertices[t.y] - vertices[t.x], vertices[t.z] - vertices[t.x]);  // area-weighted
    group[smooth_group[t.x]] += n;
    group[smooth_group[t.y]] += n;
    group[smooth_group[t.z]] += n;
  }
  normals.resize(vertices.size());
  for (std::size_t v = 0; v < vertices.size(); ++v) {
    const glm::vec3 n = group[smooth_group[v]];
    const float len = glm::length(n);
    normals[v] = len > 0 ? n / len : glm::vec3(0, 0, 1);
  }
}

void bind_samples(const std::vector<glm::vec3>& positions, ExpressiveFace& face) {
  face.sample_triangle.resize(positions.size());
  face.sample_barycentric.resize(positions.size());
  // Barycentric coordinates of p's projection onto triangle t, and its
  // distance from the triangle's plane.
  auto barycentric = [&](std::size_t t, const glm::vec3& p, glm::vec3& bary) {
    const glm::vec3 a = face.neutral[face.triangles[t].x], b = face.neutral[face.triangles[t].y],
                    c = face.neutral[face.triangles[t].z];
    const glm::vec3 v0 = b - a, v1 = c - a, v2 = p - a;
    const float d00 = glm::dot(v0, v0), d01 = glm::dot(v0, v1), d11 = glm::dot(v1, v1);
    const float d20 = glm::dot(v2, v0), d21 = glm::dot(v2, v1);
    const float denom = d00 * d11 - d01 * d01;
    if (denom <= 0) return false;
    const float v = (d11 * d20 - d01 * d21) / denom, w = (d00 * d21 - d01 * d20) / denom;
    bary = {1 - v - w, v, w};
    const glm::vec3 q = bary.x * a + bary.y * b + bary.z * c;
    constexpr float kInside = -1e-4f;   // float slack on edges
    constexpr float kPlaneM = 1e-5f;    // 10 µm: samples lie on their triangle
    return bary.x >= kInside && bary.y >= kInside && bary.z >= kInside && glm::length(p - q) < kPlaneM;
  };
  // sample_mesh groups samples by triangle in mesh order, so one forward walk
  // binds them all: advance until the sample lies in the current triangle.
  std::size_t t = 0;
  for (std::size_t s = 0; s < positions.size(); ++s) {
    glm::vec3 bary(1.0f / 3.0f);
    std::size_t probe = t;
    while (probe < face.triangles.size() && !barycentric(probe, positions[s], bary)) ++probe;
    if (probe == face.triangles.size())
      throw std::logic_error(fmt::format("bind_samples: sample {} lies on no triangle at or after {}", s, t));
    t = probe;
    face.sample_triangle[s] = static_cast<std::uint32_t>(t);
    face.sample_barycentric[s] = glm::clamp(bary, 0.0f, 1.0f) / glm::dot(glm::clamp(bary, 0.0f, 1.0f), glm::vec3(1));
  }
}

std::vector<std::string> ict_expression_names(const std::filesystem::path& ict_dir) {
  std::ifstream in(ict_dir / "vertex_indices.json");
  if (!in) fail(ErrorCode::kData, "cannot open '{}'", (ict_dir / "vertex_indices.json").string());
  return nlohmann::json::parse(in).at("expressions").get<std::vector<std::string>>();
}

ExpressiveFace load_ict_face(const std::filesystem::path& ict_dir, const std::filesystem::path& imm_dir,
                             const FaceModelConfig& config, const std::vector<std::string>& used_shapes,
                             std::uint64_t seed, const ProgressFn& progress) {
  if (config.identity < -1 || config.identity > 9 || !std::isfinite(config.identity_weight))
    fail(ErrorCode::kInput,
         "ICT identity {} (weight {}): the index must be -1 (generic) or 0 … 9 (identity000.obj … identity009.obj) and the weight finite",
         config.identity, config.identity_weight);
  const bool identity = config.identity >= 0;
  ExpressiveFace face;
  report(progress, 0.0, "loading ICT FaceKit");
  TriangleMesh mesh = load_mesh(ict_dir / "generic_neutral_mesh.obj");
  if (!mesh.has_uvs()) fail(ErrorCode::kData, "'{}' has no UVs", (ict_dir / "generic_neutral_mesh.obj").string());
  const std::size_t file_vertices =
      *std::max_element(mesh.source_vertices.begin(), mesh.source_vertices.end()) + std::size_t{1};
  for (glm::vec3& p : mesh.positions) p *= static_cast<float>(kIctUnitsToMetres);
  // Expression deltas are relative to the generic neutral, whatever the identity.
  const std::vector<glm::vec3> generic = mesh.positions;
  if (identity) {
    const auto file = ict_dir / fmt::format("identity{:03d}.obj", config.identity);
    const std::vector<glm::vec3> shape = read_obj_positions(file);
    if (shape.size() != file_vertices)
      fail(ErrorCode::kFormat, "'{}' has {} vertices, the neutral mesh {}", file.string(), shape.size(), file_vertices);
    for (std::size_t v = 0; v < mesh.positions.size(); ++v)
      mesh.positions[v] += config.identity_weight * (shape[mesh.source_vertices[v]] * static_cast<float>(kIctUnitsToMetres) - generic[v]);
  }
  face.neutral = mesh.positions;
  face.smooth_group = mesh.source_vertices;
  face.pivot = {0.0f, 0.0f, 0.0f};  // the ICT origin sits inside the head, between the ears

  // Landmarks and expression names.
  std::ifstream json_in(ict_dir / "vertex_indices.json");
  if (!json_in) fail(ErrorCode::kData, "cannot open '{}'", (ict_dir / "vertex_indices.json").string());
  const nlohmann::json indices = nlohmann::json::parse(json_in);
  const auto landmarks = indices.at("idx_to_landmark_verts").get<std::vector<std::uint32_t>>();
  if (landmarks.size() != 68) fail(ErrorCode::kData, "vertex_indices.json: expected 68 landmark vertices, got {}", landmarks.size());
  face.landmark_vertices = landmarks;  // file vertex i < v count is mesh vertex i (mesh.h)
  face.expression_names = indices.at("expressions").get<std::vector<std::string>>();
  for (const std::string& shape : used_shapes)
    if (std::find(face.expression_names.begin(), face.expression_names.end(), shape) == face.expression_names.end())
      fail(ErrorCode::kConfig, "rig.expressions: '{}' is not an ICT FaceKit expression (see {})", shape,
           (ict_dir / "vertex_indices.json").string());
  face.deltas.resize(face.expression_names.size());
  for (std::size_t k = 0; k < face.expression_names.size(); ++k) {
    if (std::find(used_shapes.begin(), used_shapes.end(), face.expression_names[k]) == used_shapes.end()) continue;
    const auto file = ict_dir / (face.expression_names[k] + ".obj");
    const std::vector<glm::vec3> shape = read_obj_positions(file);
    if (shape.size() != file_vertices)
      fail(ErrorCode::kFormat, "'{}' has {} vertices, the neutral mesh {}", file.string(), shape.size(), file_vertices);
    face.deltas[k].resize(mesh.positions.size());
    for (std::size_t v = 0; v < mesh.positions.size(); ++v)
      face.deltas[k][v] = shape[mesh.source_vertices[v]] * static_cast<float>(kIctUnitsToMetres) - generic[v];
    report(progress, 0.1 + 0.3 * static_cast<double>(k) / static_cast<double>(face.expression_names.size()),
           "loading expression shapes");
  }

  // Keep the triangles the rig renders; remember each one's region.
  std::vector<IctRegion> region;
  for (const glm::uvec3& t : mesh.triangles) {
    const IctRegion r = ict_region(mesh.source_vertices[t.x]);
    if (r == IctRegion::kDropped) continue;
    face.triangles.push_back(t);
    region.push_back(r);
  }
  // The texture fades by the normal's z: an identity's own shape has its own normals.
  if (identity) face.vertex_normals(mesh.positions, mesh.normals);

  // The photo and its landmarks.
  const auto photo_file = imm_dir / (config.imm_image + ".jpg");
  const cv::Mat photo = cv::imread(photo_file.string(), cv::IMREAD_COLOR);
  if (photo.empty()) fail(ErrorCode::kData, "cannot read IMM photo '{}'", photo_file.string());
  const std::vector<cv::Point2d> imm = read_imm_points(imm_dir / (config.imm_image + ".asf"), photo.cols, photo.rows);
  std::vector<cv::Point2d> from, to;
  for (const LandmarkCorrespondence& c : imm_to_ibug68()) {
    const glm::vec3 p = mesh.positions[landmarks[static_cast<std::size_t>(c.ibug)]];
    from.emplace_back(p.x, -p.y);  // frontal view: x right, y down, as the photo
    to.push_back(ibug_from_imm(c, [&](std::size_t i) { return imm[i]; }));
  }
  cv::Rect2d frame;
  {
    double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
    for (const glm::vec3& p : mesh.positions) x0 = std::min(x0, double(p.x)), x1 = std::max(x1, double(p.x)),
                                              y0 = std::min(y0, double(-p.y)), y1 = std::max(y1, double(-p.y));
    frame = cv::Rect2d(x0 - 0.02, y0 - 0.02, x1 - x0 + 0.04, y1 - y0 + 0.04);
  }
  const PiecewiseAffineWarp warp(from, to, frame);
  // Skin tone for surfaces the frontal photo sees at a grazing angle or not
  // at all: the mean of two cheek patches (between outer eye and mouth corners).
  cv::Vec3d skin(0, 0, 0);
  for (const auto& [eye, mouth] : {std::pair{21, 39}, std::pair{13, 43}}) {
    const cv::Point2d c = 0.5 * (imm[eye] + imm[mouth]);
    const cv::Rect patch(static_cast<int>(c.x) - 7, static_cast<int>(c.y) - 7, 15, 15);
    skin += cv::Vec3d(cv::mean(photo(patch & cv::Rect(0, 0, photo.cols, photo.rows))).val) * 0.5;
  }

  // The texture in the ICT UV layout: rasterise every skin triangle in UV
  // space; each texel's 3D point goes to the frontal plane, through the warp,
  // into the photo. Texels facing away from the photo's camera fade to skin.
  report(progress, 0.45, "warping the photo into the UV layout");
  const int size = config.texture_px;
  cv::Mat texture(size, size, CV_8UC3, cv::Scalar(skin[0], skin[1], skin[2]));
  for (std::size_t i = 0; i < face.triangles.size(); ++i) {
    if (region[i] != IctRegion::kSkin) continue;
    const glm::uvec3 t = face.triangles[i];
    const glm::vec2 uv[3] = {mesh.uvs[t.x], mesh.uvs[t.y], mesh.uvs[t.z]};
    glm::vec2 px[3];
    for (int k = 0; k < 3; ++k) px[k] = {uv[k].x * size - 0.5f, (1.0f - uv[k].y) * size - 0.5f};  // UvOrigin::kBottomLeft
    const int x0 = std::max(0, static_cast<int>(std::floor(std::min({px[0].x, px[1].x, px[2].x})))),
              x1 = std::min(size - 1, static_cast<int>(std::ceil(std::max({px[0].x, px[1].x, px[2].x})))),
              y0 = std::max(0, static_cast<int>(std::floor(std::min({px[0].y, px[1].y, px[2].y})))),
              y1 = std::min(size - 1, static_cast<int>(std::ceil(std::max({px[0].y, px[1].y, px[2].y}))));
    const float d = (px[1].y - px[2].y) * (px[0].x - px[2].x) + (px[2].x - px[1].x) * (px[0].y - px[2].y);
    if (std::abs(d) < 1e-12f) continue;
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        // One texel of margin outside the triangle, so bilinear lookups at UV seams find colour.
        const float l0 = ((px[1].y - px[2].y) * (x - px[2].x) + (px[2].x - px[1].x) * (y - px[2].y)) / d;
        const float l1 = ((px[2].y - px[0].y) * (x - px[2].x) + (px[0].x - px[2].x) * (y - px[2].y)) / d;
        const float l2 = 1 - l0 - l1;
        const float margin = -1.5f / std::sqrt(std::abs(d));
        if (l0 < margin || l1 < margin || l2 < margin) continue;
        const glm::vec3 p = l0 * mesh.positions[t.x] + l1 * mesh.positions[t.y] + l2 * mesh.positions[t.z];
        const glm::vec3 n = glm::normalize(l0 * mesh.normals[t.x] + l1 * mesh.normals[t.y] + l2 * mesh.normals[t.z]);
        const cv::Vec3d photo_colour = sample_bilinear(photo, warp(cv::Point2d(p.x, -p.y)));
        const double w = smoothstep(0.15, 0.5, n.z);  // n.z: cosine to the photo's viewing direction
        const cv::Vec3d c = w * photo_colour + (1 - w) * skin;
        texture.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<std::uint8_t>(c[0]), cv::saturate_cast<std::uint8_t>(c[1]),
                                                cv::saturate_cast<std::uint8_t>(c[2]));
      }
  }
  face.texture = texture;

  // Dense surfels on the kept triangles, coloured from the texture.
  report(progress, 0.6, "sampling surfels");
  TriangleMesh kept = mesh;
  kept.triangles = face.triangles;
  Texture color;
  cv::Mat rgb;
  cv::cvtColor(texture, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(color.image, CV_32FC3, 1.0 / 255.0);
  color.origin = UvOrigin::kBottomLeft;
  MeshSamplingOptions options;
  options.count = config.points;
  options.seed = seed;
  options.normals = SampleNormals::kMesh;
  options.relaxation_iterations = 1;
  const Surfels samples = sample_mesh(kept, color, Texture{}, Texture{}, options);
  bind_samples(samples.positions, face);
  face.sample_albedo = samples.colors;
  // Eyeballs: the ICT iris/sclera split is a mesh split, not a colour; paint
  // iris and pupil by the angle from each eyeball's forward axis.
  struct Eyeball { glm::vec3 centre{0.0f}; float count = 0; };
  Eyeball eyeballs[2];
  for (std::size_t v = 0; v < mesh.positions.size(); ++v) {
    const std::uint32_t src = mesh.source_vertices[v];
    if (src >= 21451 && src <= 24590) {
      Eyeball& e = eyeballs[src <= 23020 ? 0 : 1];
      e.centre += mesh.positions[v];
      e.count += 1;
    }
  }
  for (Eyeball& e : eyeballs) e.centre /= std::max(1.0f, e.count);
  for (std::size_t s = 0; s < samples.size(); ++s) {
    const IctRegion r = region[face.sample_triangle[s]];
    if (r == IctRegion::kSkin) continue;
    face.sample_albedo[s] = region_albedo(r);
    if (r == IctRegion::kSclera || r == IctRegion::kIris) {
      const std::uint32_t src = mesh.source_vertices[face.triangles[face.sample_triangle[s]].x];
      const glm::vec3 d = glm::normalize(samples.positions[s] - eyeballs[src <= 23020 ? 0 : 1].centre);
      constexpr float kIrisCos = 0.80f, kPupilCos = 0.965f;  // ≈ 37° and 15° from the optical axis
      face.sample_albedo[s] = d.z > kPupilCos ? glm::u8vec3(12, 10, 10)
                              : d.z > kIrisCos ? region_albedo(IctRegion::kIris)
                                               : region_albedo(IctRegion::kSclera);
    }
  }
  face.description = fmt::format("ict-facekit + imm/{}.jpg", config.imm_image);
  if (identity) face.description += fmt::format(" + identity{:03d} (weight {:g})", config.identity, config.identity_weight);
  report(progress, 1.0, "face ready");
  return face;
}

ExpressiveFace make_procedural_face(std::size_t points, std::uint64_t seed) {
  // An ellipsoid head (semi-axes 7.5 × 10 × 8.5 cm) from a UV sphere; the
  // albedo is painted in the frontal (x, y) plane so that the Haar
  // features of the frontal cascade respond: dark brows and eyes over
  // bright cheeks, a bright nose bridge between the eyes, a dark mouth.
  ExpressiveFace face;
  constexpr int kRings = 120, kSegments = 160;
  constexpr float kA = 0.075f, kB = 0.10f, kC = 0.085f;
  for (int i = 0; i <= kRings; ++i) {
    const float theta = static_cast<float>(CV_PI) * static_cast<float>(i) / kRings;  // from the top
    for (int j = 0; j <= kSegments; ++j) {
      const float phi = 2.0f * static_cast<float>(CV_PI) * static_cast<float>(j) / kSegments;  // 0 = facing +z
      face.neutral.push_back({kA * std::sin(theta) * std::sin(phi), kB * std::cos(theta), kC * std::sin(theta) * std::cos(phi)});
    }
  }
  const auto id = [](int i, int j) { return static_cast<std::uint32_t>(i * (kSegments + 1) + j); };
  face.smooth_group.resize(face.neutral.size());
  for (int i = 0; i <= kRings; ++i)
    for (int j = 0; j <= kSegments; ++j)
      face.smooth_group[id(i, j)] = (i == 0) ? id(0, 0) : (i == kRings) ? id(kRings, 0) : id(i, j % kSegments);
  for (int i = 0; i < kRings; ++i)
    for (int j = 0; j < kSegments; ++j) {
      if (i > 0) face.triangles.push_back({id(i, j), id(i + 1, j), id(i, j + 1)});
      if (i < kRings - 1) face.triangles.push_back({id(i, j + 1), id(i + 1, j), id(i + 1, j + 1)});
    }
  // Feature layout in the frontal plane (metres, y up).
  struct Ellipse { float x, y, rx, ry; };
  const Ellipse eyes[2] = {{-0.030f, 0.018f, 0.014f, 0.007f}, {0.030f, 0.018f, 0.014f, 0.007f}};
  const Ellipse brows[2] = {{-0.031f, 0.037f, 0.018f, 0.0045f}, {0.031f, 0.037f, 0.018f, 0.0045f}};
  const Ellipse mouth{0.0f, -0.042f, 0.024f, 0.006f};
  const Ellipse nostrils{0.0f, -0.017f, 0.012f, 0.004f};
  auto inside = [](const Ellipse& e, float x, float y) {
    const float dx = (x - e.x) / e.rx, dy = (y - e.y) / e.ry;
    return dx * dx + dy * dy;
  };
  // One shape: jawOpen lowers the chin and stretches the painted mouth open.
  face.expression_names = {"jawOpen"};
  face.deltas.assign(1, std::vector<glm::vec3>(face.neutral.size(), glm::vec3(0.0f)));
  for (std::size_t v = 0; v < face.neutral.size(); ++v) {
    const glm::vec3 p = face.neutral[v];
    if (p.z > 0 && p.y < mouth.y) face.deltas[0][v].y = -0.018f * std::min(1.0f, (mouth.y - p.y) / 0.02f);
  }
  TriangleMesh mesh;
  mesh.positions = face.neutral;
  mesh.triangles = face.triangles;
  MeshSamplingOptions options;
  options.count = points;
  options.seed = seed;
  options.normals = SampleNormals::kMesh;
  options.relaxation_iterations = 1;
  const Surfels samples = sample_mesh(mesh, Texture{}, Texture{}, Texture{}, options);
  bind_samples(samples.positions, face);
  face.sample_albedo.resize(samples.size());
  for (std::size_t s = 0; s < samples.size(); ++s) {
    const glm::vec3 p = samples.positions[s];
    glm::vec3 c(224, 178, 150);  // skin, sRGB
    if (p.z > 0) {
      for (const Ellipse& e : brows)
        if (inside(e, p.x, p.y) < 1) c = {70, 50, 40};
      for (const Ellipse& e : eyes) {
        const float r = inside(e, p.x, p.y);
        if (r < 1) c = r < 0.3f ? glm::vec3(30, 20, 20) : glm::vec3(120, 90, 80);
      }
      if (inside(mouth, p.x, p.y) < 1) c = {110, 40, 45};
      if (inside(nostrils, p.x, p.y) < 1) c = {150, 100, 85};
      const float shade = 0.75f + 0.25f * std::clamp(p.z / kC, 0.0f, 1.0f);  // painted-on relief
      c *= shade;
    } else {
      c = {60, 45, 35};  // hair on the back of the head
    }
    face.sample_albedo[s] = glm::u8vec3(glm::clamp(c, 0.0f, 255.0f));
  }
  // 68 landmarks: nearest front vertices to the painted features, in iBUG order.
  std::vector<glm::vec2> targets(68);
  const float pi = static_cast<float>(CV_PI);
  for (int i = 0; i <= 16; ++i) {  // jaw: the lower half of the outline, image left to right
    const float a = pi * static_cast<float>(i) / 16.0f;
    targets[i] = {-0.068f * std::cos(a), 0.01f - 0.075f * std::sin(a)};
  }
  for (int i = 0; i < 5; ++i) {  // brows, image left to right
    targets[17 + i] = {brows[0].x - brows[0].rx + brows[0].rx * 0.5f * static_cast<float>(i), brows[0].y};
    targets[22 + i] = {brows[1].x - brows[1].rx + brows[1].rx * 0.5f * static_cast<float>(i), brows[1].y};
  }
  for (int i = 0; i < 4; ++i) targets[27 + i] = {0.0f, 0.015f - 0.009f * static_cast<float>(i)};  // bridge to tip
  for (int i = 0; i < 5; ++i) targets[31 + i] = {-0.012f + 0.006f * static_cast<float>(i), nostrils.y};
  // Contours start at the image-left corner, run over the upper edge, back along the lower.
  for (int e = 0; e < 2; ++e)
    for (int k = 0; k < 6; ++k) {
      const float a = static_cast<float>(k) * pi / 3.0f;
      targets[36 + 6 * e + k] = {eyes[e].x - eyes[e].rx * std::cos(a), eyes[e].y + eyes[e].ry * std::sin(a)};
    }
  for (int k = 0; k < 12; ++k) {
    const float a = static_cast<float>(k) * pi / 6.0f;
    targets[48 + k] = {mouth.x - mouth.rx * std::cos(a), mouth.y + mouth.ry * std::sin(a)};
  }
  for (int k = 0; k < 8; ++k) {
    const float a = static_cast<float>(k) * pi / 4.0f;
    targets[60 + k] = {mouth.x - 0.7f * mouth.rx * std::cos(a), mouth.y + 0.5f * mouth.ry * std::sin(a)};
  }
  for (const glm::vec2& target : targets) {
    std::uint32_t best = 0;
    float best_d = 1e9f;
    for (std::uint32_t v = 0; v < face.neutral.size(); ++v) {
      const glm::vec3 p = face.neutral[v];
      if (p.z <= 0) continue;
      const float d = glm::length(glm::vec2(p.x, p.y) - target);
      if (d < best_d) best_d = d, best = v;
    }
    face.landmark_vertices.push_back(best);
  }
  face.description = "procedural";
  return face;
}

}  // namespace face_mesh
}  // namespace facestream
