// AAM training renders (aam_training_renders.h): random scenes of the
// virtual rig's face, written as iBUG-68 .pts + PNG pairs.
#include "facestream/replay/aam_training_renders.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <random>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "facestream/aam/landmarks.h"
#include "facestream/core/error.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kIctIdentities = 10;
constexpr int kImmPersons = 40;

double deg(double d) { return d * kPi / 180.0; }

// Draws from a 64-bit Mersenne Twister by hand-written maps, so a seed gives
// the same renders with any standard library (std::uniform_*_distribution
// is not specified bit for bit).
class Draw {
 public:
  explicit Draw(std::uint64_t seed) : engine_(seed) {}
  /// Uniform in [low, high).
  double uniform(double low, double high) {
    return low + (high - low) * static_cast<double>(engine_() >> 11) * 0x1.0p-53;
  }
  /// Uniform in ±amplitude.
  double symmetric(double amplitude) { return uniform(-amplitude, amplitude); }
  /// Uniform index in [0, n), n > 0.
  std::size_t index(std::size_t n) { return static_cast<std::size_t>(engine_() % n); }

 private:
  std::mt19937_64 engine_;
};

void check(const ConfigNode& node, std::string_view key, double value, double low, double high) {
  if (!(value >= low && value <= high)) node.fail(key, fmt::format("must be in [{}, {}], got {}", low, high, value));
}

void check_members(const ConfigNode& node, std::string_view key, const std::vector<int>& values, int low, int high) {
  for (const int v : values)
    if (v < low || v > high) node.fail(key, fmt::format("entries must be in [{}, {}], got {}", low, high, v));
}

// A training entry that is also held out breaks the split: name it.
void check_disjoint(const ConfigNode& node, std::string_view train_key, const std::vector<int>& train,
                    const std::vector<int>& held_out, std::string_view what) {
  for (const int v : train)
    if (std::find(held_out.begin(), held_out.end(), v) != held_out.end())
      node.fail(train_key, fmt::format("{} {} is also held out: test faces must not appear in training", what, v));
}

std::vector<std::string> split_group(const std::string& group) {
  std::vector<std::string> shapes;
  std::size_t begin = 0;
  while (begin <= group.size()) {
    const std::size_t end = std::min(group.find('+', begin), group.size());
    shapes.push_back(group.substr(begin, end - begin));
    begin = end + 1;
  }
  return shapes;
}

// The IMM photo `NN-<type><sex>.jpg` of `person` (the file name carries the
// sex, m or f), as the stem rig.face.imm_image takes.
std::string imm_photo_stem(const std::filesystem::path& imm_dir, int person, int type) {
  for (const char* sex : {"m", "f"}) {
    const std::string stem = fmt::format("{:02d}-{}{}", person, type, sex);
    if (std::filesystem::exists(imm_dir / (stem + ".jpg"))) return stem;
  }
  fail(ErrorCode::kData, "'{}': no IMM photo {:02d}-{}m.jpg or {:02d}-{}f.jpg", imm_dir.string(), person, type, person, type);
}

}  // namespace

AamRenderConfig AamRenderConfig::from_config(const ConfigNode& root) {
  AamRenderConfig c;
  const ConfigNode a = root.child("aam_renders");
  a.read("seed", c.seed);
  a.read("count", c.count);
  check(a, "count", c.count, 1, 100000);
  a.read("renders_per_face", c.renders_per_face);
  check(a, "renders_per_face", c.renders_per_face, 1, c.count);
  a.read("identity_weight_min", c.identity_weight_min);
  a.read("identity_weight_max", c.identity_weight_max);
  check(a, "identity_weight_min", c.identity_weight_min, 0, 5);
  check(a, "identity_weight_max", c.identity_weight_max, c.identity_weight_min, 5);

  if (const auto s = a.optional_child("split")) {
    s->read("train_identities", c.split.train_identities);
    s->read("train_imm_persons", c.split.train_imm_persons);
    s->read("held_out_identities", c.split.held_out_identities);
    s->read("held_out_imm_persons", c.split.held_out_imm_persons);
    s->read("imm_photo_type", c.split.imm_photo_type);
    check_members(*s, "train_identities", c.split.train_identities, 0, kIctIdentities - 1);
    check_members(*s, "held_out_identities", c.split.held_out_identities, 0, kIctIdentities - 1);
    check_members(*s, "train_imm_persons", c.split.train_imm_persons, 1, kImmPersons);
    check_members(*s, "held_out_imm_persons", c.split.held_out_imm_persons, 1, kImmPersons);
    check(*s, "imm_photo_type", c.split.imm_photo_type, 1, 6);
    if (c.split.train_identities.empty()) s->fail("train_identities", "must not be empty");
    if (c.split.train_imm_persons.empty()) s->fail("train_imm_persons", "must not be empty");
    check_disjoint(*s, "train_identities", c.split.train_identities, c.split.held_out_identities, "ICT identity");
    check_disjoint(*s, "train_imm_persons", c.split.train_imm_persons, c.split.held_out_imm_persons, "IMM person");
  }
  if (const auto p = a.optional_child("pose")) {
    for (const auto& [key, field] : {std::pair{"yaw_deg", &c.pose.yaw_deg}, {"pitch_deg", &c.pose.pitch_deg},
                                     {"roll_deg", &c.pose.roll_deg}}) {
      p->read(key, *field);
      check(*p, key, *field, 0, 80);
    }
    p->read("sway_m", c.pose.sway_m);
    check(*p, "sway_m", c.pose.sway_m, 0, 0.1);
  }
  if (const auto e = a.optional_child("expressions")) {
    e->read("groups", c.expressions.groups);
    e->read("max_active", c.expressions.max_active);
    e->read("weight_min", c.expressions.weight_min);
    e->read("weight_max", c.expressions.weight_max);
    check(*e, "max_active", c.expressions.max_active, 0, static_cast<double>(c.expressions.groups.size()));
    check(*e, "weight_min", c.expressions.weight_min, 0, 1);
    check(*e, "weight_max", c.expressions.weight_max, c.expressions.weight_min, 1);
    for (const std::string& g : c.expressions.groups)
      for (const std::string& shape : split_group(g))
        if (shape.empty()) e->fail("groups", fmt::format("'{}': an empty shape name", g));
  }
  if (const auto l = a.optional_child("lighting")) {
    auto& k = c.lighting;
    for (const auto& [key, field, low, high] :
         {std::tuple{"ambient_min", &k.ambient_min, 0.0, 4.0}, {"ambient_max", &k.ambient_max, 0.0, 4.0},
          {"key_intensity_min", &k.key_intensity_min, 0.0, 8.0}, {"key_intensity_max", &k.key_intensity_max, 0.0, 8.0},
          {"key_azimuth_deg", &k.key_azimuth_deg, 0.0, 180.0},
          {"key_elevation_min_deg", &k.key_elevation_min_deg, -90.0, 90.0},
          {"key_elevation_max_deg", &k.key_elevation_max_deg, -90.0, 90.0}}) {
      l->read(key, *field);
      check(*l, key, *field, low, high);
    }
    if (k.ambient_max < k.ambient_min) l->fail("ambient_max", "must be >= ambient_min");
    if (k.key_intensity_max < k.key_intensity_min) l->fail("key_intensity_max", "must be >= key_intensity_min");
    if (k.key_elevation_max_deg < k.key_elevation_min_deg) l->fail("key_elevation_max_deg", "must be >= key_elevation_min_deg");
    if (const auto h = l->optional_child("hard")) {
      auto& d = k.hard;
      for (const auto& [key, field, low, high] :
           {std::tuple{"fraction", &d.fraction, 0.0, 1.0}, {"ambient_min", &d.ambient_min, 0.0, 4.0},
            {"ambient_max", &d.ambient_max, 0.0, 4.0}, {"intensity_min", &d.intensity_min, 0.0, 8.0},
            {"intensity_max", &d.intensity_max, 0.0, 8.0}, {"azimuth_deg", &d.azimuth_deg, 0.0, 180.0},
            {"elevation_min_deg", &d.elevation_min_deg, -90.0, 90.0},
            {"elevation_max_deg", &d.elevation_max_deg, -90.0, 90.0}}) {
        h->read(key, *field);
        check(*h, key, *field, low, high);
      }
      if (d.ambient_max < d.ambient_min) h->fail("ambient_max", "must be >= ambient_min");
      if (d.intensity_max < d.intensity_min) h->fail("intensity_max", "must be >= intensity_min");
      if (d.elevation_max_deg < d.elevation_min_deg) h->fail("elevation_max_deg", "must be >= elevation_min_deg");
    }
  }

  // The rig's camera, face sampling and sensor; its animation does not apply.
  const ConfigNode r = root.child("rig");
  for (const std::string& key : r.keys())
    if (key != "seed" && key != "cameras" && key != "face" && key != "noise")
      r.fail(key, "does not apply to single training renders (accepted: seed, cameras, face, noise; the rest is aam_renders)");
  c.rig = RigConfig::from_config(r);
  // (Compared with the defaults: a second look at rig.face would hide its keys from reject_unknown_keys.)
  const FaceModelConfig generic;
  if (c.rig.face.imm_image != generic.imm_image || c.rig.face.identity != generic.identity ||
      c.rig.face.identity_weight != generic.identity_weight)
    r.fail("face", "imm_image, identity and identity_weight are drawn per face from aam_renders.split; leave them out");
  if (c.rig.cameras.count != 1) r.fail("cameras", fmt::format("training renders use one camera (count: 1), got {}", c.rig.cameras.count));
  if (c.rig.face.model == FaceModelConfig::Model::kProcedural) r.fail("face", "training renders need the ICT face (model: ict or auto)");
  c.rig.face.model = FaceModelConfig::Model::kIct;
  return c;
}

AamRenderConfig AamRenderConfig::load(const std::filesystem::path& file) {
  const ConfigNode root = ConfigNode::load_file(file);
  AamRenderConfig config = from_config(root);
  root.reject_unknown_keys();
  return config;
}

AamRenderReport render_aam_training_set(const AamRenderConfig& config, const std::filesystem::path& out_dir,
                                        const DataRoot& data, const ProgressFn& progress) {
  using Clock = std::chrono::steady_clock;
  if (std::filesystem::exists(out_dir) && !std::filesystem::is_empty(out_dir))
    fail(ErrorCode::kIo, "'{}': the output directory is not empty (renders are never mixed with others)", out_dir.string());
  std::filesystem::create_directories(out_dir);
  const auto imm_dir = require_dataset(data, "imm");

  std::vector<std::vector<std::string>> groups;
  std::vector<std::string> shapes;
  for (const std::string& g : config.expressions.groups) {
    groups.push_back(split_group(g));
    shapes.insert(shapes.end(), groups.back().begin(), groups.back().end());
  }

  std::ofstream manifest(out_dir / "renders.csv");
  if (!manifest) fail(ErrorCode::kIo, "'{}': cannot write", (out_dir / "renders.csv").string());
  manifest << "image,imm_image,identity,identity_weight,yaw_deg,pitch_deg,roll_deg,ambient,key_intensity,"
              "visible_landmarks,expressions,light\n";

  Draw draw(config.seed);
  AamRenderReport result;
  double visible_sum = 0;
  const int count = config.count;
  for (int first = 0; first < count; first += config.renders_per_face) {
    // The face: a training identity at a random weight, a training person's photo.
    RigConfig rig_config = config.rig;
    rig_config.face.identity = config.split.train_identities[draw.index(config.split.train_identities.size())];
    const double magnitude = draw.uniform(config.identity_weight_min, config.identity_weight_max);
    rig_config.face.identity_weight = static_cast<float>(draw.index(2) ? magnitude : -magnitude);
    const int person = config.split.train_imm_persons[draw.index(config.split.train_imm_persons.size())];
    rig_config.face.imm_image = imm_photo_stem(imm_dir, person, config.split.imm_photo_type);
    rig_config.pulses.clear();
    rig_config.blink_interval_s = 0;
    const auto face_start = Clock::now();
    VirtualRig rig(rig_config, data, {}, shapes);
    result.face_seconds += std::chrono::duration<double>(Clock::now() - face_start).count();
    ++result.faces;

    const std::vector<std::string>& names = rig.expression_names();
    std::vector<std::vector<std::size_t>> group_index;
    for (const auto& g : groups) {
      group_index.emplace_back();
      for (const std::string& shape : g)
        group_index.back().push_back(static_cast<std::size_t>(std::find(names.begin(), names.end(), shape) - names.begin()));
    }

    const auto render_start = Clock::now();
    for (int i = first; i < std::min(count, first + config.renders_per_face); ++i) {
      VirtualRig::Scene scene;
      const double yaw = draw.symmetric(config.pose.yaw_deg), pitch = draw.symmetric(config.pose.pitch_deg),
                   roll = draw.symmetric(config.pose.roll_deg);
      scene.head_R = rig_head_rotation(deg(yaw), deg(pitch), deg(roll));
      scene.pivot_world = {draw.symmetric(config.pose.sway_m), draw.symmetric(config.pose.sway_m), 0.0};

      // A sparse mix: a few distinct groups (partial Fisher–Yates), each at its own weight.
      scene.expression_weights.assign(names.size(), 0.0f);
      std::vector<std::size_t> order(groups.size());
      for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
      const std::size_t active = draw.index(static_cast<std::size_t>(config.expressions.max_active) + 1);
      std::string mix;
      for (std::size_t k = 0; k < active; ++k) {
        std::swap(order[k], order[k + draw.index(order.size() - k)]);
        const float w = static_cast<float>(draw.uniform(config.expressions.weight_min, config.expressions.weight_max));
        for (const std::size_t s : group_index[order[k]]) scene.expression_weights[s] = w;
        mix += fmt::format("{}{}={:.3f}", mix.empty() ? "" : " ", config.expressions.groups[order[k]], w);
      }

      const auto& L = config.lighting;
      const double azimuth = deg(draw.symmetric(L.key_azimuth_deg));
      const double elevation = deg(draw.uniform(L.key_elevation_min_deg, L.key_elevation_max_deg));
      scene.key_direction = glm::vec3(static_cast<float>(std::sin(azimuth) * std::cos(elevation)),
                                      static_cast<float>(std::sin(elevation)),
                                      static_cast<float>(std::cos(azimuth) * std::cos(elevation)));
      scene.ambient = static_cast<float>(draw.uniform(L.ambient_min, L.ambient_max));
      scene.key_intensity = static_cast<float>(draw.uniform(L.key_intensity_min, L.key_intensity_max));
      // The hard lamp is drawn after the key (and only when enabled), so a
      // config without it draws the same sequence as before it existed.
      std::string light = "key";
      if (L.hard.fraction > 0 && draw.uniform(0.0, 1.0) < L.hard.fraction) {
        const double a = draw.symmetric(L.hard.azimuth_deg);
        const double e = draw.uniform(L.hard.elevation_min_deg, L.hard.elevation_max_deg);
        VirtualRig::DirectionalLight lamp;
        lamp.towards_light = glm::vec3(static_cast<float>(std::sin(deg(a)) * std::cos(deg(e))), static_cast<float>(std::sin(deg(e))),
                                       static_cast<float>(std::cos(deg(a)) * std::cos(deg(e))));
        lamp.ambient = static_cast<float>(draw.uniform(L.hard.ambient_min, L.hard.ambient_max));
        lamp.intensity = static_cast<float>(draw.uniform(L.hard.intensity_min, L.hard.intensity_max));
        scene.single_light = lamp;
        scene.ambient = lamp.ambient;
        scene.key_intensity = lamp.intensity;
        light = fmt::format("lamp az {:.1f} el {:.1f}", a, e);
      }

      const VirtualRig::Frame frame = rig.render(scene, static_cast<std::uint64_t>(i));
      const std::string stem = fmt::format("{:05d}", i);
      const auto image_file = out_dir / (stem + ".png");
      if (!cv::imwrite(image_file.string(), frame.images[0])) fail(ErrorCode::kIo, "'{}': cannot write", image_file.string());
      Landmarks points;
      for (const glm::dvec2& p : frame.truth.landmarks_px[0]) {
        points.x.push_back(static_cast<float>(p.x));
        points.y.push_back(static_cast<float>(p.y));
      }
      write_pts(out_dir / (stem + ".pts"), points);
      const auto visible = std::count(frame.truth.landmarks_visible[0].begin(), frame.truth.landmarks_visible[0].end(), 1);
      visible_sum += static_cast<double>(visible);
      manifest << fmt::format("{}.png,{},{},{:.4f},{:.2f},{:.2f},{:.2f},{:.3f},{:.3f},{},{},{}\n", stem, rig_config.face.imm_image,
                              rig_config.face.identity, rig_config.face.identity_weight, yaw, pitch, roll, scene.ambient,
                              scene.key_intensity, visible, mix, light);
      ++result.images;
      report(progress, static_cast<double>(i + 1) / count, "rendering");
    }
    result.render_seconds += std::chrono::duration<double>(Clock::now() - render_start).count();
  }
  if (!manifest.flush()) fail(ErrorCode::kIo, "'{}': cannot write", (out_dir / "renders.csv").string());
  result.mean_visible_landmarks = visible_sum / static_cast<double>(std::max<std::size_t>(1, result.images));
  return result;
}

}  // namespace facestream
