// The hard-light benchmark of issue 25: the virtual rig's still faces under
// one directional light at a time (a light-stage / dome grid).
#include "facestream/replay/illumination_benchmark.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <glm/geometric.hpp>

#include "facestream/core/error.h"
#include "facestream/replay/virtual_rig.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;

void check(const ConfigNode& node, std::string_view key, double value, double low, double high) {
  if (!(value >= low && value <= high)) node.fail(key, fmt::format("must be in [{}, {}], got {}", low, high, value));
}

// The rig that renders face `face` still and neutral from every view.
RigConfig still_rig(const IlluminationBenchmarkConfig& c, const IlluminationBenchmarkConfig::Face& face,
                    std::size_t lights) {
  RigConfig r;
  r.seed = c.seed;
  // One frame per light (frame k: light k), so every image has its own noise.
  r.fps = 1.0;
  r.duration_s = static_cast<double>(lights);
  r.cameras.layout = RigConfig::Cameras::Layout::kRing;
  r.cameras.count = c.view_count;
  r.cameras.ring_span_deg = c.view_span_deg;
  r.cameras.width_px = c.width_px;
  r.cameras.height_px = c.height_px;
  r.cameras.fov_y_deg = c.fov_y_deg;
  r.cameras.distance_m = c.distance_m;
  r.cameras.height_m = c.height_m;
  r.cameras.distortion = {0, 0, 0, 0, 0};
  r.face.model = FaceModelConfig::Model::kIct;
  r.face.points = c.points;
  r.face.imm_image = face.imm_image;
  r.face.texture_px = c.texture_px;
  r.face.identity = face.ict_identity;
  r.face.identity_weight = face.identity_weight;
  r.motion.yaw_deg = r.motion.pitch_deg = r.motion.roll_deg = 0.0;
  r.motion.sway_m = 0.0;
  r.pulses.clear();
  r.blink_interval_s = 0.0;
  r.noise.read_sigma = c.read_sigma;
  r.noise.shot_gain = c.shot_gain;
  return r;
}

}  // namespace

IlluminationBenchmarkConfig IlluminationBenchmarkConfig::from_config(const ConfigNode& node) {
  IlluminationBenchmarkConfig c;
  node.read("seed", c.seed);
  node.read("azimuths_deg", c.azimuths_deg);
  node.read("elevations_deg", c.elevations_deg);
  node.read("ambient", c.ambient);
  node.read("light_intensity", c.light_intensity);
  node.read("points", c.points);
  node.read("texture_px", c.texture_px);
  if (c.azimuths_deg.empty()) node.fail("azimuths_deg", "must list at least one azimuth");
  if (c.elevations_deg.empty()) node.fail("elevations_deg", "must list at least one elevation");
  for (double a : c.azimuths_deg) check(node, "azimuths_deg", a, -180, 180);
  for (double e : c.elevations_deg) check(node, "elevations_deg", e, -90, 90);
  check(node, "ambient", c.ambient, 0, 4);
  check(node, "light_intensity", c.light_intensity, 1e-6, 8);
  check(node, "points", static_cast<double>(c.points), 1000, 5e6);
  check(node, "texture_px", c.texture_px, 128, 4096);
  if (node.has("faces")) {
    c.faces.clear();
    for (const ConfigNode& f : node.children("faces")) {
      Face face;
      f.require("ict_identity", face.ict_identity);
      f.read("identity_weight", face.identity_weight);
      f.require("imm_image", face.imm_image);
      check(f, "ict_identity", face.ict_identity, 0, 9);
      check(f, "identity_weight", face.identity_weight, -3, 3);
      c.faces.push_back(face);
    }
    if (c.faces.empty()) node.fail("faces", "must list at least one face");
  }
  if (const auto v = node.optional_child("views")) {
    v->read("count", c.view_count);
    v->read("span_deg", c.view_span_deg);
    check(*v, "count", c.view_count, 1, 9);
    check(*v, "span_deg", c.view_span_deg, 0, 180);
  }
  if (const auto k = node.optional_child("camera")) {
    k->read("width_px", c.width_px);
    k->read("height_px", c.height_px);
    k->read("fov_y_deg", c.fov_y_deg);
    k->read("distance_m", c.distance_m);
    k->read("height_m", c.height_m);
    check(*k, "width_px", c.width_px, 16, 8192);
    check(*k, "height_px", c.height_px, 16, 8192);
    if (c.width_px % 2 || c.height_px % 2) k->fail("width_px", "width_px and height_px must be even");
    check(*k, "fov_y_deg", c.fov_y_deg, 5, 120);
    check(*k, "distance_m", c.distance_m, 0.1, 20);
    check(*k, "height_m", c.height_m, -5, 5);
  }
  if (const auto n = node.optional_child("noise")) {
    n->read("read_sigma", c.read_sigma);
    n->read("shot_gain", c.shot_gain);
    check(*n, "read_sigma", c.read_sigma, 0, 64);
    check(*n, "shot_gain", c.shot_gain, 0, 16);
  }
  return c;
}

glm::dvec3 light_direction(double azimuth_deg, double elevation_deg) {
  const double a = azimuth_deg * kPi / 180.0, e = elevation_deg * kPi / 180.0;
  return {std::sin(a) * std::cos(e), std::sin(e), std::cos(a) * std::cos(e)};
}

void render_illumination_benchmark(const IlluminationBenchmarkConfig& config, const DataRoot& data,
                                   const std::function<void(IlluminationStill&&)>& sink, const ProgressFn& progress) {
  // Light 0 is the frontal reference; then the grid, elevation-major.
  std::vector<std::pair<double, double>> lights{{0.0, 0.0}};
  for (double e : config.elevations_deg)
    for (double a : config.azimuths_deg) lights.emplace_back(a, e);
  const std::size_t faces = config.faces.size();
  for (std::size_t f = 0; f < faces; ++f) {
    const RigConfig rig_config = still_rig(config, config.faces[f], lights.size());
    VirtualRig rig(rig_config, data, {});
    const std::vector<PinholeCamera>& cameras = rig.cameras();
    for (std::size_t k = 0; k < lights.size(); ++k) {
      VirtualRig::DirectionalLight light;
      light.towards_light = glm::vec3(light_direction(lights[k].first, lights[k].second));
      light.intensity = static_cast<float>(config.light_intensity);
      light.ambient = static_cast<float>(config.ambient);
      VirtualRig::Frame frame = rig.render(k, light);
      for (std::size_t c = 0; c < cameras.size(); ++c) {
        IlluminationStill s;
        s.face = static_cast<int>(f);
        s.view = static_cast<int>(c);
        s.view_yaw_deg = cameras.size() == 1 ? 0.0
                                             : -0.5 * config.view_span_deg +
                                                   config.view_span_deg * static_cast<double>(c) / static_cast<double>(cameras.size() - 1);
        s.azimuth_deg = lights[k].first;
        s.elevation_deg = lights[k].second;
        s.reference = k == 0;
        s.image = std::move(frame.images[c]);
        s.landmarks_px = frame.truth.landmarks_px[c];
        s.landmarks_visible = frame.truth.landmarks_visible[c];
        sink(std::move(s));
      }
      report(progress, (static_cast<double>(f) + static_cast<double>(k + 1) / static_cast<double>(lights.size())) /
                           static_cast<double>(faces),
             fmt::format("rendering face {} of {}", f + 1, faces));
    }
  }
}

int benchmark_face_imm_person(const IlluminationBenchmarkConfig::Face& face) {
  const std::string& stem = face.imm_image;
  if (stem.size() < 4 || !std::isdigit(static_cast<unsigned char>(stem[0])) || !std::isdigit(static_cast<unsigned char>(stem[1])) ||
      stem[2] != '-')
    fail(ErrorCode::kConfig, "illumination.benchmark.faces: '{}' is not an IMM photo name (NN-Kx)", stem);
  return std::stoi(stem.substr(0, 2));
}

void require_split_excludes_benchmark_faces(const IlluminationBenchmarkConfig& benchmark, const AamRenderConfig& renders,
                                            const std::string& renders_config_name) {
  const auto has = [](const std::vector<int>& v, int x) { return std::find(v.begin(), v.end(), x) != v.end(); };
  const AamRenderConfig::Split& s = renders.split;
  for (const IlluminationBenchmarkConfig::Face& f : benchmark.faces) {
    const int person = benchmark_face_imm_person(f);
    if (has(s.train_identities, f.ict_identity))
      fail(ErrorCode::kConfig, "{}: aam_renders.split.train_identities draws ICT identity {}, a hard-light benchmark face ({})",
           renders_config_name, f.ict_identity, f.imm_image);
    if (has(s.train_imm_persons, person))
      fail(ErrorCode::kConfig, "{}: aam_renders.split.train_imm_persons draws IMM person {}, whose photo {} colours a hard-light benchmark face",
           renders_config_name, person, f.imm_image);
    if (f.ict_identity >= 0 && !has(s.held_out_identities, f.ict_identity))
      fail(ErrorCode::kConfig, "{}: aam_renders.split.held_out_identities must list ICT identity {} (a hard-light benchmark face)",
           renders_config_name, f.ict_identity);
    if (!has(s.held_out_imm_persons, person))
      fail(ErrorCode::kConfig, "{}: aam_renders.split.held_out_imm_persons must list IMM person {} (a hard-light benchmark face, {})",
           renders_config_name, person, f.imm_image);
  }
}

std::vector<std::string> require_renders_exclude_benchmark_faces(const IlluminationBenchmarkConfig& benchmark,
                                                                 const std::filesystem::path& renders_dir) {
  const std::filesystem::path csv = renders_dir / "renders.csv";
  std::ifstream in(csv);
  if (!in) fail(ErrorCode::kIo, "cannot read '{}' (the manifest `aam render-training` writes)", csv.string());
  std::string line;
  std::getline(in, line);  // header: image,imm_image,identity,...
  std::vector<std::string> images;
  std::size_t rows = 0;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string cell; cells.size() < 3 && std::getline(ss, cell, ',');) cells.push_back(cell);
    if (cells.size() < 3) fail(ErrorCode::kFormat, "'{}' line {}: expected image,imm_image,identity,...", csv.string(), rows + 2);
    int identity = 0;
    try {
      identity = std::stoi(cells[2]);
    } catch (const std::exception&) {
      fail(ErrorCode::kFormat, "'{}' line {}: identity '{}' is not a number", csv.string(), rows + 2, cells[2]);
    }
    for (const IlluminationBenchmarkConfig::Face& f : benchmark.faces) {
      if (identity == f.ict_identity)
        fail(ErrorCode::kData, "'{}': render {} shows ICT identity {}, a hard-light benchmark face: render the training set again",
             csv.string(), cells[0], identity);
      if (cells[1].size() >= 2 && cells[1].compare(0, 2, f.imm_image, 0, 2) == 0)
        fail(ErrorCode::kData, "'{}': render {} is coloured from {}, the IMM person of a hard-light benchmark face ({}): render the "
             "training set again", csv.string(), cells[0], cells[1], f.imm_image);
    }
    images.push_back(cells[0]);
    ++rows;
  }
  return images;
}

}  // namespace facestream
