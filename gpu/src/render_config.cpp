#include "facestream/gpu/render_config.h"

#include <fmt/format.h>

namespace facestream {

std::string_view to_string(SplatMethod method) noexcept {
  switch (method) {
    case SplatMethod::kSplat: return "splat";
    case SplatMethod::kPoints: return "points";
    case SplatMethod::kCompute: return "compute";
  }
  return "unknown";
}

namespace {

void read_rgb(const ConfigNode& node, std::string_view key, glm::vec3& out) {
  std::vector<float> values;
  node.read(key, values);
  if (!node.has(key)) return;
  if (values.size() != 3) node.fail(key, fmt::format("expected 3 values (r, g, b in 0..255), got {}", values.size()));
  for (float v : values)
    if (!(v >= 0.0f && v <= 255.0f)) node.fail(key, fmt::format("values must be in [0, 255], got {}", v));
  out = {values[0], values[1], values[2]};
}

void check_range(const ConfigNode& node, std::string_view key, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) node.fail(key, fmt::format("must be in [{}, {}], got {}", lo, hi, value));
}

void check_positive(const ConfigNode& node, std::string_view key, double value) {
  if (!(value > 0.0)) node.fail(key, fmt::format("must be > 0, got {}", value));
}

}  // namespace

RenderConfig RenderConfig::from_config(const ConfigNode& node) {
  RenderConfig c;
  node.read("egl_device_index", c.egl_device_index);
  if (c.egl_device_index < -1) node.fail("egl_device_index", fmt::format("must be ≥ -1, got {}", c.egl_device_index));

  if (const auto r = node.optional_child("radius")) {
    r->read("r0_m", c.radius.r0_m);
    r->read("h_g", c.radius.h_g);
    r->read("h_l_min", c.radius.h_l_min);
    r->read("h_l_max", c.radius.h_l_max);
    if (!(c.radius.r0_m >= 0.0f)) r->fail("r0_m", fmt::format("must be ≥ 0 (0 = mean NN distance), got {}", c.radius.r0_m));
    check_positive(*r, "h_g", c.radius.h_g);
    check_positive(*r, "h_l_min", c.radius.h_l_min);
    if (!(c.radius.h_l_max >= c.radius.h_l_min))
      r->fail("h_l_max", fmt::format("must be ≥ h_l_min ({}), got {}", c.radius.h_l_min, c.radius.h_l_max));
  }
  if (const auto s = node.optional_child("splat")) {
    s->read("depth_offset_m", c.splat.depth_offset_m);
    s->read_enum("kernel", c.splat.kernel, {{"gaussian", SplatKernel::kGaussian}, {"quartic", SplatKernel::kQuartic}});
    s->read("kernel_sigma_rel", c.splat.kernel_sigma_rel);
    check_positive(*s, "depth_offset_m", c.splat.depth_offset_m);
    if (!(c.splat.kernel_sigma_rel > 0.0f && c.splat.kernel_sigma_rel <= 2.0f))
      s->fail("kernel_sigma_rel", fmt::format("must be in (0, 2], got {}", c.splat.kernel_sigma_rel));
  }
  if (const auto p = node.optional_child("points")) {
    p->read("point_size_px", c.points.point_size_px);
    check_range(*p, "point_size_px", c.points.point_size_px, 1.0, 64.0);
  }
  if (const auto k = node.optional_child("compute")) {
    k->read("footprint_max_px", c.compute.footprint_max_px);
    k->read("point_splat_max_px", c.compute.point_splat_max_px);
    k->read_enum("atomics", c.compute.atomics,
                 {{"auto", AtomicWidth::kAuto}, {"32", AtomicWidth::k32}, {"64", AtomicWidth::k64}});
    check_range(*k, "footprint_max_px", c.compute.footprint_max_px, 0, 64);
    check_range(*k, "point_splat_max_px", c.compute.point_splat_max_px, 0.0, 8.0);
  }
  if (const auto k = node.optional_child("culling")) {
    k->read("back_facing", c.culling.back_facing);
    k->read("back_facing_margin_cos", c.culling.back_facing_margin_cos);
    check_range(*k, "back_facing_margin_cos", c.culling.back_facing_margin_cos, 0.0, 1.0);
  }
  if (const auto h = node.optional_child("hole_fill")) {
    h->read("max_hole_px", c.hole_fill.max_hole_px);
    h->read("depth_tolerance_m", c.hole_fill.depth_tolerance_m);
    check_range(*h, "max_hole_px", c.hole_fill.max_hole_px, 0, 64);
    check_positive(*h, "depth_tolerance_m", c.hole_fill.depth_tolerance_m);
  }
  if (const auto s = node.optional_child("shading")) {
    std::vector<float> light;
    s->read("light_direction_cam", light);
    if (s->has("light_direction_cam")) {
      if (light.size() != 3) s->fail("light_direction_cam", fmt::format("expected 3 values (x, y, z), got {}", light.size()));
      c.shading.light_direction_cam = {light[0], light[1], light[2]};
      if (!(light[0] * light[0] + light[1] * light[1] + light[2] * light[2] > 1e-12f))
        s->fail("light_direction_cam", "must not be the zero vector");
    }
    s->read("ambient", c.shading.ambient);
    s->read("diffuse", c.shading.diffuse);
    s->read("specular", c.shading.specular);
    s->read("shininess", c.shading.shininess);
    check_range(*s, "ambient", c.shading.ambient, 0.0, 1.0);
    check_range(*s, "diffuse", c.shading.diffuse, 0.0, 1.0);
    check_range(*s, "specular", c.shading.specular, 0.0, 1.0);
    check_range(*s, "shininess", c.shading.shininess, 1.0, 1e4);
  }
  if (const auto o = node.optional_child("output")) {
    read_rgb(*o, "clear_color_rgb", c.output.clear_color_rgb);
    read_rgb(*o, "missing_color_rgb", c.output.missing_color_rgb);
    o->read("near_m", c.output.near_m);
    o->read("far_m", c.output.far_m);
    check_positive(*o, "near_m", c.output.near_m);
    if (!(c.output.far_m > c.output.near_m))
      o->fail("far_m", fmt::format("must be > near_m ({}), got {}", c.output.near_m, c.output.far_m));
  }
  return c;
}

RenderConfig RenderConfig::load(const std::filesystem::path& file) {
  const ConfigNode root = ConfigNode::load_file(file);
  const ConfigNode render = root.child("render");
  RenderConfig c = from_config(render);
  render.reject_unknown_keys();
  return c;
}

}  // namespace facestream
