// VirtualRig: animation, lighting, rendering and the sensor model of the
// virtual capture rig (replay/RIG.md). Surface splatting by SplatRenderer
// (gpu/: Botsch et al. 2005, radii by eq. 6 of Kim et al. 2012).
#include "facestream/replay/virtual_rig.h"

#include <chrono>
#include <cmath>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/avatar/expressive_face.h"
#include "facestream/core/error.h"
#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/splat_renderer.h"
#include "facestream/replay/sequence_writer.h"
#include "rig_preview.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::int64_t kCaptureOriginNs = 1'000'000'000'000;  // an arbitrary monotonic origin (1000 s)
constexpr double kBlinkLengthS = 0.25;
constexpr double kLandmarkDepthToleranceM = 0.008;  // a landmark is seen if the rendered surface is this close

double deg(double d) { return d * kPi / 180.0; }

// Raised cosine pulse: 0 outside [start, start + length], peak 1 in the middle.
double pulse(double t, double start, double length) {
  if (t < start || t > start + length) return 0.0;
  return 0.5 * (1.0 - std::cos(2.0 * kPi * (t - start) / length));
}

float srgb_to_linear(float c) { return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f); }
float linear_to_srgb(float c) {
  c = std::clamp(c, 0.0f, 1.0f);
  return c <= 0.0031308f ? 12.92f * c : 1.055f * std::pow(c, 1.0f / 2.4f) - 0.055f;
}

// Which of `points` (with their unit `normals`) the lamp in direction
// `towards_light` reaches (1) and which lie in a cast shadow (0).
std::vector<std::uint8_t> lit_by(const std::vector<glm::vec3>& points, const std::vector<glm::vec3>& normals,
                                 const glm::vec3& towards_light) {
  // A shadow map by orthographic projection along the light: the surface
  // nearest the lamp in each cell of a grid across the beam casts the shadow.
  // 2 mm cells against ~1 mm surfel spacing leave no empty cells on the
  // face; a point within 3 mm, plus the depth its own surface spans across a
  // cell at its slope to the light, of its cell's nearest surface counts as
  // that surface (the slope-scaled bias that keeps a lit surface from
  // shadowing itself in speckles at grazing light).
  constexpr float kCellM = 0.002f, kBiasM = 0.003f;
  const glm::vec3 l = glm::normalize(towards_light);
  const glm::vec3 u = glm::normalize(std::abs(l.y) < 0.9f ? glm::cross(l, glm::vec3(0, 1, 0)) : glm::cross(l, glm::vec3(1, 0, 0)));
  const glm::vec3 v = glm::cross(l, u);
  if (points.empty()) return {};
  float u0 = 1e30f, v0 = 1e30f, u1 = -1e30f, v1 = -1e30f;
  for (const glm::vec3& p : points) {
    u0 = std::min(u0, glm::dot(p, u)), u1 = std::max(u1, glm::dot(p, u));
    v0 = std::min(v0, glm::dot(p, v)), v1 = std::max(v1, glm::dot(p, v));
  }
  const int cols = static_cast<int>((u1 - u0) / kCellM) + 1, rows = static_cast<int>((v1 - v0) / kCellM) + 1;
  std::vector<float> nearest(static_cast<std::size_t>(cols) * static_cast<std::size_t>(rows), -1e30f);
  const auto cell = [&](const glm::vec3& p) {
    const int c = std::min(cols - 1, static_cast<int>((glm::dot(p, u) - u0) / kCellM));
    const int r = std::min(rows - 1, static_cast<int>((glm::dot(p, v) - v0) / kCellM));
    return static_cast<std::size_t>(r) * static_cast<std::size_t>(cols) + static_cast<std::size_t>(c);
  };
  for (const glm::vec3& p : points) {
    float& h = nearest[cell(p)];
    h = std::max(h, glm::dot(p, l));
  }
  std::vector<std::uint8_t> lit(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const float c = std::max(0.1f, glm::dot(normals[i], l));
    const float slope_bias = 1.5f * kCellM * std::sqrt(std::max(0.0f, 1.0f - c * c)) / c;
    lit[i] = glm::dot(points[i], l) >= nearest[cell(points[i])] - kBiasM - slope_bias ? 1 : 0;
  }
  return lit;
}

}  // namespace

glm::dmat3 rig_head_rotation(double yaw_rad, double pitch_rad, double roll_rad) {
  const glm::dmat4 m = glm::rotate(glm::dmat4(1.0), yaw_rad, glm::dvec3(0, 1, 0)) *
                       glm::rotate(glm::dmat4(1.0), pitch_rad, glm::dvec3(1, 0, 0)) *
                       glm::rotate(glm::dmat4(1.0), roll_rad, glm::dvec3(0, 0, 1));
  return glm::dmat3(m);
}

std::vector<PinholeCamera> rig_cameras(const RigConfig& config) {
  const auto& k = config.cameras;
  std::vector<PinholeCamera> cameras;
  for (int i = 0; i < k.count; ++i) {
    glm::dvec3 eye;
    if (k.layout == RigConfig::Cameras::Layout::kStereo) {
      eye = {(i == 0 ? -0.5 : 0.5) * k.baseline_m, k.height_m, k.distance_m};
    } else {
      const double a = k.count == 1 ? 0.0 : deg(-0.5 * k.ring_span_deg + k.ring_span_deg * i / (k.count - 1));
      eye = {k.distance_m * std::sin(a), k.height_m, k.distance_m * std::cos(a)};
    }
    PinholeCamera cam = PinholeCamera::look_at(eye, {0, 0, 0}, {0, 1, 0}, k.fov_y_deg, k.width_px, k.height_px,
                                               fmt::format("cam{}", i));
    for (int d = 0; d < 5; ++d) cam.distortion[static_cast<std::size_t>(d)] = k.distortion[static_cast<std::size_t>(d)];
    cameras.push_back(cam);
  }
  return cameras;
}

struct VirtualRig::Impl {
  RigConfig config;
  face_mesh::ExpressiveFace face;
  std::vector<PinholeCamera> cameras;
  std::vector<cv::Mat> distort_x, distort_y;  // per camera: distorted pixel → ideal pixel (empty: no distortion)
  std::vector<float> albedo_linear;           // 3 per surfel
  std::vector<float> radii;
  std::unique_ptr<EglContext> gl;
  std::unique_ptr<SplatRenderer> renderer;
  std::vector<std::size_t> blink_shapes;      // eyeBlink_L/R indices, if the model has them
  std::vector<std::pair<std::size_t, RigConfig::Pulse>> pulses;
  std::uint64_t frames = 0;
  bool uploaded = false;  // the renderer holds this face's surfels (later frames only update them)

  std::vector<float> weights_at(double t) const;
  glm::dmat3 head_rotation(double t) const;
  glm::dvec3 head_translation(double t) const;
};

std::vector<float> VirtualRig::Impl::weights_at(double t) const {
  std::vector<float> w(face.expression_names.size(), 0.0f);
  for (const auto& [k, p] : pulses)
    w[k] = std::max(w[k], static_cast<float>(p.weight * pulse(t, p.start_s, p.length_s)));
  if (config.blink_interval_s > 0)
    for (double start = 1.0; start < config.duration_s; start += config.blink_interval_s)
      for (const std::size_t k : blink_shapes) w[k] = std::max(w[k], static_cast<float>(pulse(t, start, kBlinkLengthS)));
  return w;
}

glm::dmat3 VirtualRig::Impl::head_rotation(double t) const {
  const auto& m = config.motion;
  return rig_head_rotation(deg(m.yaw_deg) * std::sin(2 * kPi * t / m.yaw_period_s),
                      deg(m.pitch_deg) * std::sin(2 * kPi * t / m.pitch_period_s + 0.7),
                      deg(m.roll_deg) * std::sin(2 * kPi * t / m.roll_period_s + 1.3));
}

glm::dvec3 VirtualRig::Impl::head_translation(double t) const {
  const auto& m = config.motion;
  return {m.sway_m * std::sin(2 * kPi * t / m.sway_period_s), 0.5 * m.sway_m * std::sin(2.6 * kPi * t / m.sway_period_s + 0.4),
          0.0};
}

VirtualRig::VirtualRig(const RigConfig& config, const DataRoot& data, const ProgressFn& progress,
                       const std::vector<std::string>& extra_shapes)
    : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.config = config;
  std::vector<std::string> used = extra_shapes;
  for (const auto& p : config.pulses) used.push_back(p.shape);
  if (config.blink_interval_s > 0) used.insert(used.end(), {"eyeBlink_L", "eyeBlink_R"});
  const bool have_data = has_dataset(data, "ict-facekit") && has_dataset(data, "imm");
  if (config.face.model == FaceModelConfig::Model::kIct || (config.face.model == FaceModelConfig::Model::kAuto && have_data)) {
    const auto ict = require_dataset(data, "ict-facekit", {"generic_neutral_mesh.obj", "vertex_indices.json"});
    const auto imm = require_dataset(data, "imm");
    s.face = face_mesh::load_ict_face(ict, imm, config.face, used, config.seed, progress);
  } else {
    s.face = face_mesh::make_procedural_face(config.face.points, config.seed);
  }
  for (const auto& p : config.pulses) {
    const auto it = std::find(s.face.expression_names.begin(), s.face.expression_names.end(), p.shape);
    // The procedural head has only jawOpen; other shapes animate nothing there (see RIG.md).
    if (it != s.face.expression_names.end())
      s.pulses.emplace_back(static_cast<std::size_t>(it - s.face.expression_names.begin()), p);
  }
  for (const char* name : {"eyeBlink_L", "eyeBlink_R"}) {
    const auto it = std::find(s.face.expression_names.begin(), s.face.expression_names.end(), name);
    if (it != s.face.expression_names.end()) s.blink_shapes.push_back(static_cast<std::size_t>(it - s.face.expression_names.begin()));
  }
  s.frames = static_cast<std::uint64_t>(std::llround(config.duration_s * config.fps));
  s.cameras = rig_cameras(config);

  // Lens distortion: the renderer draws the ideal pinhole image; each
  // recorded pixel looks up where its ray lands in it.
  for (const PinholeCamera& cam : s.cameras) {
    const bool distorted = std::any_of(cam.distortion.begin(), cam.distortion.end(), [](double d) { return d != 0; });
    if (!distorted) {
      s.distort_x.emplace_back();
      s.distort_y.emplace_back();
      continue;
    }
    std::vector<cv::Point2f> pixels;
    pixels.reserve(static_cast<std::size_t>(cam.width) * static_cast<std::size_t>(cam.height));
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) pixels.emplace_back(static_cast<float>(x), static_cast<float>(y));
    const cv::Matx33d K(cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    std::vector<cv::Point2f> ideal;
    cv::undistortPoints(pixels, ideal, K, std::vector<double>(cam.distortion.begin(), cam.distortion.end()), cv::noArray(), K);
    cv::Mat mx(cam.height, cam.width, CV_32FC1), my(cam.height, cam.width, CV_32FC1);
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const cv::Point2f& p = ideal[static_cast<std::size_t>(y) * static_cast<std::size_t>(cam.width) + static_cast<std::size_t>(x)];
        mx.at<float>(y, x) = p.x;
        my.at<float>(y, x) = p.y;
      }
    s.distort_x.push_back(mx);
    s.distort_y.push_back(my);
  }

  s.albedo_linear.resize(3 * s.face.sample_albedo.size());
  for (std::size_t i = 0; i < s.face.sample_albedo.size(); ++i)
    for (int c = 0; c < 3; ++c) s.albedo_linear[3 * i + c] = srgb_to_linear(s.face.sample_albedo[i][c] / 255.0f);

  report(progress, 1.0, "creating the GL context");
  s.gl = std::make_unique<EglContext>(HeadlessOptions{});
  RenderConfig render;
  // Lighting is baked into the surfel colours (the rig's lights move and
  // switch); the renderer only resolves albedo.
  render.shading.ambient = 1.0f;
  render.shading.diffuse = 0.0f;
  render.shading.specular = 0.0f;
  render.output.clear_color_rgb = {96.0f, 100.0f, 108.0f};
  render.radius.h_l_min = RenderConfig::Radius::kUniformSamplesHlMin;  // the face's samples are uniform
  s.renderer = std::make_unique<SplatRenderer>(render, s.gl->info());
  std::vector<glm::vec3> vertices;
  s.face.deform(std::vector<float>(s.face.expression_names.size(), 0.0f), vertices);
  std::vector<glm::vec3> positions(s.face.sample_triangle.size());
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const glm::uvec3 t = s.face.triangles[s.face.sample_triangle[i]];
    const glm::vec3 b = s.face.sample_barycentric[i];
    positions[i] = b.x * vertices[t.x] + b.y * vertices[t.y] + b.z * vertices[t.z];
  }
  // Radii once, from the neutral face: expressions stretch the skin by a few
  // per cent, far less than the disks overlap (h_g).
  s.radii = splat_radii(positions, render.radius);
}

VirtualRig::~VirtualRig() = default;

const std::vector<PinholeCamera>& VirtualRig::cameras() const noexcept { return impl_->cameras; }
std::uint64_t VirtualRig::frame_count() const noexcept { return impl_->frames; }
std::int64_t VirtualRig::capture_time_ns(std::uint64_t frame) const noexcept {
  return kCaptureOriginNs + static_cast<std::int64_t>(std::llround(static_cast<double>(frame) * 1e9 / impl_->config.fps));
}
const std::string& VirtualRig::face_model() const noexcept { return impl_->face.description; }
std::size_t VirtualRig::surfel_count() const noexcept { return impl_->face.sample_triangle.size(); }
const cv::Mat& VirtualRig::face_texture() const noexcept { return impl_->face.texture; }
const std::vector<std::string>& VirtualRig::expression_names() const noexcept { return impl_->face.expression_names; }

SequenceDescription VirtualRig::description(const std::string& source_label) const {
  SequenceDescription d;
  d.source = source_label;
  for (const PinholeCamera& cam : impl_->cameras) {
    SequenceCamera sc;
    sc.camera = cam;
    sc.pixel_format = PixelFormat::kBgr24;
    sc.fps = impl_->config.fps;
    d.cameras.push_back(sc);
  }
  d.ground_truth = GroundTruthSchema{"multipie68", 68, impl_->face.expression_names, "head->world"};
  return d;
}

VirtualRig::Scene VirtualRig::scene_at(std::uint64_t frame_index) const {
  const Impl& s = *impl_;
  if (frame_index >= s.frames) precondition_failed("VirtualRig::scene_at: frame {} >= {}", frame_index, s.frames);
  const double t = static_cast<double>(frame_index) / s.config.fps;
  Scene scene;
  scene.expression_weights = s.weights_at(t);
  scene.head_R = s.head_rotation(t);
  scene.pivot_world = s.head_translation(t);

  const auto& L = s.config.lighting;
  const double dim = (t >= L.dim_start_s && t <= L.dim_end_s && L.dim_end_s > L.dim_start_s)
                         ? 1.0 - (1.0 - L.dim_factor) * std::sin(kPi * (t - L.dim_start_s) / (L.dim_end_s - L.dim_start_s))
                         : 1.0;
  const double key_angle = deg(L.key_drift_deg) * std::sin(2 * kPi * t / L.key_period_s);
  scene.key_direction = glm::normalize(glm::vec3(glm::rotate(glm::dmat4(1.0), key_angle, glm::dvec3(0, 1, 0)) *
                                                 glm::dvec4(-0.5, 0.6, 0.8, 0.0)));
  scene.ambient = static_cast<float>(L.ambient * dim);
  scene.key_intensity = static_cast<float>(L.key_intensity * dim * (1.0 + 0.15 * std::sin(2 * kPi * t / (0.7 * L.key_period_s))));
  if (t >= L.spot_start_s && t < L.spot_end_s) {
    // The spot stands to the face's right, above; its axis sweeps across the face.
    Scene::Spot spot;
    spot.position = {0.30f, 0.18f, 0.42f};
    const glm::vec3 target(0.0f, 0.02f, 0.10f);
    const double sweep = deg(L.spot_sweep_deg) * (2.0 * (t - L.spot_start_s) / std::max(1e-6, L.spot_end_s - L.spot_start_s) - 1.0);
    spot.axis = glm::normalize(glm::vec3(glm::rotate(glm::dmat4(1.0), sweep, glm::dvec3(0, 1, 0)) *
                                         glm::dvec4(glm::dvec3(target - spot.position), 0.0)));
    spot.reference_distance_m = glm::length(target - spot.position);
    spot.intensity = static_cast<float>(L.spot_intensity);
    spot.cone_deg = static_cast<float>(L.spot_cone_deg);
    scene.spot = spot;
  }
  return scene;
}

VirtualRig::Frame VirtualRig::render(std::uint64_t frame_index) { return render(scene_at(frame_index), frame_index); }

VirtualRig::Frame VirtualRig::render(std::uint64_t frame_index, const DirectionalLight& light) {
  if (!(light.intensity >= 0 && light.ambient >= 0) || !(glm::length(light.towards_light) > 0.5f))
    precondition_failed("VirtualRig::render: the light needs a unit direction and intensities >= 0 (got |d| = {}, {}, {})",
                        glm::length(light.towards_light), light.intensity, light.ambient);
  Scene scene = scene_at(frame_index);
  scene.single_light = light;
  return render(scene, frame_index);
}

VirtualRig::Frame VirtualRig::render(const Scene& scene, std::uint64_t frame_index) {
  Impl& s = *impl_;
  const face_mesh::ExpressiveFace& face = s.face;
  if (scene.expression_weights.size() != face.expression_names.size())
    precondition_failed("VirtualRig::render: {} expression weights, the face has {}", scene.expression_weights.size(),
                        face.expression_names.size());
  Frame out;
  out.truth.frame_index = frame_index;
  out.truth.expression_weights = scene.expression_weights;
  const glm::dmat3 R = scene.head_R;
  const glm::dvec3 T = scene.pivot_world;
  out.truth.head_R = R;
  out.truth.head_t = T - R * glm::dvec3(face.pivot);  // x_w = R (x_h − pivot) + T
  const glm::mat3 Rf(R);
  const glm::vec3 Tf(T), pivot = face.pivot;

  // Deform, pose, and light every surfel.
  std::vector<glm::vec3> vertices, normals;
  face.deform(out.truth.expression_weights, vertices);
  face.vertex_normals(vertices, normals);
  const std::size_t n = face.sample_triangle.size();
  Surfels cloud;
  cloud.positions.resize(n);
  cloud.normals.resize(n);
  cloud.colors.resize(n);
  cloud.radii = s.radii;

  const glm::vec3 key_dir = scene.key_direction;
  const float ambient = scene.ambient;
  const float key = scene.key_intensity;
  const bool spot_on = scene.spot.has_value();
  const Scene::Spot spot = scene.spot.value_or(Scene::Spot{});
  const glm::vec3 spot_pos = spot.position, spot_axis = spot.axis;
  const float spot_cos_edge = static_cast<float>(std::cos(deg(spot.cone_deg)));
  const float spot_cos_soft = static_cast<float>(std::cos(deg(spot.cone_deg + 0.4)));  // 0.4° penumbra: a hard edge
  const float spot_d0 = spot.reference_distance_m;
  const std::optional<DirectionalLight>& single = scene.single_light;
  const glm::vec3 single_dir = single ? glm::normalize(single->towards_light) : glm::vec3(0.0f);

  for (std::size_t i = 0; i < n; ++i) {
    const glm::uvec3 tri = face.triangles[face.sample_triangle[i]];
    const glm::vec3 b = face.sample_barycentric[i];
    const glm::vec3 p_model = b.x * vertices[tri.x] + b.y * vertices[tri.y] + b.z * vertices[tri.z];
    const glm::vec3 n_model = glm::normalize(b.x * normals[tri.x] + b.y * normals[tri.y] + b.z * normals[tri.z]);
    cloud.positions[i] = Rf * (p_model - pivot) + Tf;
    cloud.normals[i] = Rf * n_model;
  }
  // A single lamp casts shadows (the nose's on the cheek, the brow's on the
  // eye): what makes directional light hard. The rig's own lights stay
  // shadowless as they always were.
  const std::vector<std::uint8_t> lit = single ? lit_by(cloud.positions, cloud.normals, single_dir) : std::vector<std::uint8_t>{};
  for (std::size_t i = 0; i < n; ++i) {
    const glm::vec3 p = cloud.positions[i];
    const glm::vec3 nw = cloud.normals[i];
    float light = single ? single->ambient + (lit[i] ? single->intensity * std::max(0.0f, glm::dot(nw, single_dir)) : 0.0f)
                         : ambient + key * std::max(0.0f, glm::dot(nw, key_dir));
    if (spot_on && !single) {
      const glm::vec3 to_point = p - spot_pos;
      const float d = glm::length(to_point);
      const float cos_axis = glm::dot(to_point / d, spot_axis);
      if (cos_axis > spot_cos_soft) {
        const float edge = std::clamp((cos_axis - spot_cos_soft) / (spot_cos_edge - spot_cos_soft), 0.0f, 1.0f);
        light += spot.intensity * edge * std::max(0.0f, glm::dot(nw, -to_point / d)) *
                 (spot_d0 * spot_d0) / (d * d);
      }
    }
    for (int c = 0; c < 3; ++c)
      cloud.colors[i][c] = static_cast<std::uint8_t>(std::lround(255.0f * linear_to_srgb(s.albedo_linear[3 * i + c] * light)));
  }
  if (!s.uploaded || s.renderer->size() != n) {
    s.uploaded = true;
    s.renderer->upload(cloud);
  } else {
    s.renderer->update(cloud, 0, n);
  }
  out.surfels_world = cloud.positions;
  out.surfel_radii = s.radii;

  // Landmarks in the world.
  for (const std::uint32_t v : face.landmark_vertices)
    out.truth.landmarks_world.push_back(R * (glm::dvec3(vertices[v]) - glm::dvec3(pivot)) + T);

  for (std::size_t c = 0; c < s.cameras.size(); ++c) {
    const PinholeCamera& cam = s.cameras[c];
    PinholeCamera ideal = cam;
    ideal.distortion = {0, 0, 0, 0, 0};
    s.renderer->render(ideal, SplatMethod::kSplat);
    const RenderImages images = s.renderer->read_images(ReadBack::kColorDepthIndex);
    cv::Mat color(cam.height, cam.width, CV_8UC3), depth(cam.height, cam.width, CV_32FC1), index(cam.height, cam.width, CV_32SC1);
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x) {
        const std::size_t k = images.pixel(x, y);
        color.at<cv::Vec3b>(y, x) = {images.color[k].b, images.color[k].g, images.color[k].r};
        depth.at<float>(y, x) = images.depth[k];
        index.at<std::int32_t>(y, x) = images.index[k] == RenderImages::kNoSample ? -1 : static_cast<std::int32_t>(images.index[k]);
      }
    if (!s.distort_x[c].empty()) {
      cv::Mat dc, dd, di;
      cv::remap(color, dc, s.distort_x[c], s.distort_y[c], cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      cv::remap(depth, dd, s.distort_x[c], s.distort_y[c], cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
      cv::Mat index_f;
      index.convertTo(index_f, CV_32F);  // remap has no 32-bit integer path; < 2^24 surfels are exact in float
      cv::remap(index_f, di, s.distort_x[c], s.distort_y[c], cv::INTER_NEAREST, cv::BORDER_CONSTANT, -1);
      di.convertTo(index, CV_32S);
      color = dc;
      depth = dd;
    }
    // Sensor: shot noise (variance ∝ signal) plus read noise, on 8-bit levels.
    cv::Mat noise(color.size(), CV_32FC3);
    cv::RNG rng(s.config.seed * 0x9E3779B97F4A7C15ull + frame_index * 1315423911ull + c);
    rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
    const float read2 = static_cast<float>(s.config.noise.read_sigma * s.config.noise.read_sigma);
    const float gain = static_cast<float>(s.config.noise.shot_gain);
    cv::Mat noisy(color.size(), CV_8UC3);
    for (int y = 0; y < color.rows; ++y)
      for (int x = 0; x < color.cols; ++x)
        for (int ch = 0; ch < 3; ++ch) {
          const float value = color.at<cv::Vec3b>(y, x)[ch];
          noisy.at<cv::Vec3b>(y, x)[ch] =
              cv::saturate_cast<std::uint8_t>(value + noise.at<cv::Vec3f>(y, x)[ch] * std::sqrt(read2 + gain * value));
        }
    out.images.push_back(noisy);
    out.depth.push_back(depth);
    out.index.push_back(index);

    std::vector<glm::dvec2> px;
    std::vector<std::uint8_t> visible;
    for (const glm::dvec3& w : out.truth.landmarks_world) {
      const auto p = cam.project(w);
      px.push_back(p.value_or(glm::dvec2(-1, -1)));
      bool seen = false;
      if (p) {
        const int x = static_cast<int>(std::lround(p->x)), y = static_cast<int>(std::lround(p->y));
        if (x >= 0 && y >= 0 && x < cam.width && y < cam.height) {
          const float z = static_cast<float>(cam.to_camera(w).z);
          seen = depth.at<float>(y, x) > 0 && std::abs(depth.at<float>(y, x) - z) < kLandmarkDepthToleranceM;
        }
      }
      visible.push_back(seen ? 1 : 0);
    }
    out.truth.landmarks_px.push_back(std::move(px));
    out.truth.landmarks_visible.push_back(std::move(visible));
  }
  return out;
}

RigReport run_virtual_rig(const RigConfig& config, const std::filesystem::path& out_dir, const DataRoot& data,
                          const std::string& source_label, const ProgressFn& progress) {
  const auto start = std::chrono::steady_clock::now();
  VirtualRig rig(config, data, progress);
  SequenceWriter::Config writer_config;
  writer_config.lossless_codec =
      config.video_utvideo ? SequenceWriter::Config::LosslessCodec::kUtVideo : SequenceWriter::Config::LosslessCodec::kFfv1;
  SequenceWriter writer(out_dir, rig.description(source_label), writer_config);
  RigReport result;
  result.face_model = rig.face_model();
  result.points = rig.surfel_count();
  result.cameras = rig.cameras().size();
  if (!rig.face_texture().empty()) {
    const auto file = out_dir / "face_texture.png";
    if (!cv::imwrite(file.string(), rig.face_texture()))
      fail(ErrorCode::kIo, "'{}': cannot write the face texture", file.string());
    result.files.push_back(file.string());
  }
  const std::uint64_t preview_frame = rig.frame_count() / 2;
  for (std::uint64_t f = 0; f < rig.frame_count(); ++f) {
    VirtualRig::Frame frame = rig.render(f);
    for (std::size_t c = 0; c < frame.images.size(); ++c)
      writer.write_frame(c, frame.images[c], rig.capture_time_ns(f), f, kFrameSynthetic);
    writer.write_ground_truth(frame.truth);
    if (f == preview_frame) result.files.push_back(rig_detail::write_rig_preview(frame.images, out_dir, f).string());
    report(progress, static_cast<double>(f + 1) / static_cast<double>(rig.frame_count()), "rendering");
  }
  writer.close();
  result.frames = rig.frame_count();
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace facestream
