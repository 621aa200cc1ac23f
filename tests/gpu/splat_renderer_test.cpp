// SplatRenderer on a headless context: coverage, silhouettes, blending, hole
// filling, index images and agreement of the three methods, on small
// hand-built scenes whose expected images follow from the camera geometry.
#include "facestream/gpu/splat_renderer.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "facestream/gpu/egl_context.h"
#include "test_scenes.h"
#include "test_support.h"

namespace facestream {
namespace {

// Albedo only (ambient 1, no diffuse/specular), so colours in the image are
// the blended surfel colours.
RenderConfig unlit_config() {
  RenderConfig c;
  c.shading.ambient = 1.0f;
  c.shading.diffuse = 0.0f;
  c.shading.specular = 0.0f;
  c.output.clear_color_rgb = {0, 0, 0};
  return c;
}

struct Gpu {
  explicit Gpu(const RenderConfig& config) : renderer(config, context.info()) {}
  EglContext context;
  SplatRenderer renderer;
};

constexpr SplatMethod kAllMethods[] = {SplatMethod::kSplat, SplatMethod::kPoints, SplatMethod::kCompute};

std::size_t count_covered(const RenderImages& image) {
  return static_cast<std::size_t>(
      std::count_if(image.color.begin(), image.color.end(), [](const glm::u8vec4& c) { return c.a != 0; }));
}

TEST(SplatRadii, FollowEquationSixWithClamps) {
  // Points on the x axis at 0, 1, 2, 3 and 10 mm: NN distances 1, 1, 1, 1, 7
  // mm, mean 2.2 mm. h_l = d / 2.2 clamped to [0.6, 2.5]; r0 = mean.
  const std::vector<glm::vec3> p = {{0, 0, 0}, {0.001f, 0, 0}, {0.002f, 0, 0}, {0.003f, 0, 0}, {0.010f, 0, 0}};
  RenderConfig::Radius radius;
  radius.h_g = 2.0f;
  radius.h_l_min = 0.6f;  // the clamp under test, not the shipped 0.3
  const std::vector<float> r = splat_radii(p, radius);
  ASSERT_EQ(r.size(), 5u);
  const double mean = 0.0022;
  EXPECT_NEAR(r[0], 0.6 * 2.0 * mean, 1e-7);            // 1/2.2 = 0.45 → clamped up to 0.6
  EXPECT_NEAR(r[4], 2.5 * 2.0 * mean, 1e-7);            // 7/2.2 = 3.2 → clamped down to 2.5
  radius.r0_m = 0.0005f;                                 // explicit r0 replaces the mean
  radius.h_l_min = 0.1f;
  EXPECT_NEAR(splat_radii(p, radius)[1], (0.001 / mean) * 2.0 * 0.0005, 1e-8);
}

// (1) Every pixel inside the plane's image is covered by the splat and
// compute methods without any hole filling: eq. 6 radii close the gaps of a
// stratified sampling. The compute path splats every disk over its
// footprint here (point path off); DensePlaneOnThePointPath covers the other.
TEST(SplatRenderer, DensePlaneRendersHoleFree) {
  RenderConfig config = unlit_config();
  config.hole_fill.max_hole_px = 0;
  config.compute.point_splat_max_px = 0.0f;
  Gpu gpu(config);
  // 120² points 1.5 mm apart, jittered ±0.35 cells: a 178.5 mm square. At
  // 0.5 m with f = 400 px it spans ±71.4 px around the centre pixel.
  gpu.renderer.upload(test::plane_grid(120, 0.0015f, 0.35f));
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 192, 400.0);
  for (SplatMethod method : {SplatMethod::kSplat, SplatMethod::kCompute}) {
    gpu.renderer.render(camera, method);
    const RenderImages image = gpu.renderer.read_images();
    int holes = 0;
    const int half = 71 - 3;  // 3 px inside the edge, where jitter leaves the border ragged
    for (int y = 96 - half; y <= 95 + half; ++y)
      for (int x = 96 - half; x <= 95 + half; ++x) holes += image.covered(x, y) ? 0 : 1;
    EXPECT_EQ(holes, 0) << to_string(method);
  }
}

// (1b) The compute path's point surfels (one atomicMin each, disks gathered
// from the visible surfels of each pixel's 3×3 neighbourhood): the plane of
// (1), whose disks project to ~1.8 px, all on the point path. The gather
// alone leaves a few pixels without a reaching disk (centres over 2 px
// apart); with the configured hole filling none is left, almost every
// pixel names a sample, and each named sample projects within its disk's
// footprint of the pixel, so the index image stays meaningful.
TEST(SplatRenderer, DensePlaneOnThePointPath) {
  RenderConfig config = unlit_config();
  config.compute.point_splat_max_px = 2.5f;
  const Surfels plane = test::plane_grid(120, 0.0015f, 0.35f);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 192, 400.0);
  const int half = 71 - 3;
  auto count_inside = [&](const RenderImages& image, auto&& predicate) {
    int n = 0;
    for (int y = 96 - half; y <= 95 + half; ++y)
      for (int x = 96 - half; x <= 95 + half; ++x) n += predicate(x, y) ? 1 : 0;
    return n;
  };
  const int inside = (2 * half) * (2 * half);
  {
    config.hole_fill.max_hole_px = 0;
    Gpu gpu(config);
    gpu.renderer.upload(plane);
    gpu.renderer.render(camera, SplatMethod::kCompute);
    const RenderImages image = gpu.renderer.read_images();
    const int holes = count_inside(image, [&](int x, int y) { return !image.covered(x, y); });
    EXPECT_LT(holes, inside / 1000) << "the 3x3 gather alone must cover all but a few pixels";
  }
  config.hole_fill.max_hole_px = 8;
  Gpu gpu(config);
  gpu.renderer.upload(plane);
  gpu.renderer.render(camera, SplatMethod::kCompute);
  const RenderImages image = gpu.renderer.read_images();
  EXPECT_EQ(count_inside(image, [&](int x, int y) { return !image.covered(x, y); }), 0);
  const int named = count_inside(image, [&](int x, int y) { return image.index[image.pixel(x, y)] != RenderImages::kNoSample; });
  EXPECT_GT(named, inside * 99 / 100);
  const int far_away = count_inside(image, [&](int x, int y) {
    const std::uint32_t index = image.index[image.pixel(x, y)];
    if (index == RenderImages::kNoSample) return false;
    const auto projected = camera.project_undistorted(glm::dvec3(plane.positions[index]));
    return std::hypot(projected->x - x, projected->y - y) > gpu.renderer.radii()[index] * 400.0 / 0.5 + 0.5;
  });
  EXPECT_EQ(far_away, 0);
  // The plane is uniformly grey: blending many disks must keep it so.
  EXPECT_EQ(image.color[image.pixel(96, 96)].g, 128);
}

// (2) The silhouette of a sphere is the analytic circle: a camera at distance
// d from a sphere of radius R sees a circle of radius f·R/sqrt(d² − R²)
// around the principal point. Every pixel whose coverage disagrees with the
// circle must lie within 1 px of it.
TEST(SplatRenderer, SphereSilhouetteMatchesTheAnalyticCircle) {
  Gpu gpu(unlit_config());
  const float R = 0.1f;
  const double d = 0.5, f = 300.0;
  gpu.renderer.upload(test::fibonacci_sphere(30000, R));
  const PinholeCamera camera = test::camera_on_z_axis(d, 160, f);
  const double circle_px = f * R / std::sqrt(d * d - R * R);  // 61.2 px
  for (SplatMethod method : {SplatMethod::kSplat, SplatMethod::kCompute}) {
    gpu.renderer.render(camera, method);
    const RenderImages image = gpu.renderer.read_images();
    double worst = 0.0;
    int wrong = 0;
    for (int y = 0; y < image.height; ++y)
      for (int x = 0; x < image.width; ++x) {
        const double r = std::hypot(x - camera.cx, y - camera.cy);
        if (image.covered(x, y) != (r <= circle_px)) {
          worst = std::max(worst, std::abs(r - circle_px));
          ++wrong;
        }
      }
    EXPECT_LE(worst, 1.0) << to_string(method) << ": " << wrong << " pixels disagree";
    // The depth at the centre is the sphere's front, d − R.
    EXPECT_NEAR(image.depth[image.pixel(80, 80)], d - R, 1.5e-3) << to_string(method);
  }
}

// (3) Overlapping disks blend: surfels of random black or white colour give
// a smooth grey image. With hard-edged disks neighbouring pixels would jump
// by the full contrast where one disk ends; the radial kernel bounds the
// jump. The GL_POINTS baseline (no blending) is the control that shows the
// jumps exist in this scene.
TEST(SplatRenderer, ColoursBlendWithoutVisibleDiskEdges) {
  Gpu gpu(unlit_config());
  Surfels plane = test::plane_grid(120, 0.0015f, 0.35f);
  std::srand(3);
  for (auto& c : plane.colors) c = (std::rand() & 1) ? glm::u8vec3(255) : glm::u8vec3(0);
  gpu.renderer.upload(plane);
  // Seen from 0.12 m with f = 400 px the 1.5 mm spacing is 5 px, so disks
  // (radius ≈ 1.3 spacings) are ~6 px wide and every pixel blends several.
  const PinholeCamera camera = test::camera_on_z_axis(0.12, 192, 400.0);
  // Steps are measured in linear light (the blend's own space), as a
  // fraction of the black-to-white contrast.
  auto linear = [](std::uint8_t v) {
    const double c = v / 255.0;
    return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
  };
  auto largest_step = [&](SplatMethod method) {
    gpu.renderer.render(camera, method);
    const RenderImages image = gpu.renderer.read_images();
    double worst = 0.0;
    for (int y = 10; y < 182; ++y)
      for (int x = 10; x < 182; ++x) {
        const double here = linear(image.color[image.pixel(x, y)].g);
        worst = std::max({worst, std::abs(here - linear(image.color[image.pixel(x + 1, y)].g)),
                          std::abs(here - linear(image.color[image.pixel(x, y + 1)].g))});
      }
    return worst;
  };
  const double points = largest_step(SplatMethod::kPoints);
  EXPECT_GT(points, 0.9) << "control: unblended points must show hard edges";
  for (SplatMethod method : {SplatMethod::kSplat, SplatMethod::kCompute}) {
    const double step = largest_step(method);
    // Black and white surfels ~5 px apart change the blended colour by the
    // full contrast over a few pixels; measured: 0.38 of it at most per pixel
    // (splat and compute, llvmpipe), against 1.0 for the hard-edged control.
    EXPECT_LT(step, 0.5) << to_string(method);
  }
}

// (4) Hole filling closes a 3-px hole and leaves a 30-px hole open. A
// regular 1 mm grid seen at 0.5 m with f = 500 px has 1 px per mm; disks
// have a fixed 1.5 mm radius, so removing the points within (h/2 + 1.5) mm
// of a centre leaves an uncovered disk h px across.
TEST(SplatRenderer, FillsSmallHolesAndKeepsLargeOnes) {
  Surfels plane = test::plane_grid(161, 0.001f, 0.0f);
  const glm::vec3 small_centre(-0.040f, 0.0f, 0.0f), large_centre(0.030f, 0.0f, 0.0f);
  std::vector<std::uint32_t> keep;
  for (std::uint32_t i = 0; i < plane.size(); ++i) {
    const glm::vec3 p = plane.positions[i];
    if (glm::length(p - small_centre) < 0.0015f + 0.0015f) continue;  // 3-px hole
    if (glm::length(p - large_centre) < 0.015f + 0.0015f) continue;   // 30-px hole
    keep.push_back(i);
  }
  plane = plane.select(keep);
  plane.radii.assign(plane.size(), 0.0015f);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 192, 500.0);
  // Image of world (x, y): column cx + 500·x/0.5, row cy − 500·y/0.5.
  auto empty_near = [&](const RenderImages& image, glm::vec3 centre, int radius_px) {
    const int cx = static_cast<int>(std::lround(camera.cx + 1000.0 * centre.x));
    const int cy = static_cast<int>(std::lround(camera.cy - 1000.0 * centre.y));
    int empty = 0;
    for (int y = cy - radius_px; y <= cy + radius_px; ++y)
      for (int x = cx - radius_px; x <= cx + radius_px; ++x) empty += image.covered(x, y) ? 0 : 1;
    return empty;
  };
  for (SplatMethod method : kAllMethods) {
    RenderConfig config = unlit_config();
    config.points.point_size_px = 3.0f;  // covers the 1-px grid; the planted holes stay
    config.hole_fill.max_hole_px = 0;
    Gpu without(config);
    without.renderer.upload(plane);
    without.renderer.render(camera, method);
    const RenderImages open = without.renderer.read_images();
    const int small_before = empty_near(open, small_centre, 4);
    const int large_before = empty_near(open, large_centre, 18);
    // π·1.5² ≈ 7 px and π·15² ≈ 707 px, up to rasterisation at the rims.
    EXPECT_GE(small_before, 3) << to_string(method);
    EXPECT_LE(small_before, 16) << to_string(method);
    EXPECT_GE(large_before, 600) << to_string(method);

    config.hole_fill.max_hole_px = 8;
    Gpu with(config);
    with.renderer.upload(plane);
    with.renderer.render(camera, method);
    const RenderImages filled = with.renderer.read_images();
    EXPECT_EQ(empty_near(filled, small_centre, 4), 0) << to_string(method);
    EXPECT_GE(empty_near(filled, large_centre, 18), large_before * 8 / 10) << to_string(method);
    EXPECT_EQ(empty_near(filled, large_centre, 5), 121) << to_string(method) << ": the middle stays open";
    // Filled pixels are shaded like their surroundings but name no sample.
    const int sx = static_cast<int>(std::lround(camera.cx - 40.0)), sy = static_cast<int>(std::lround(camera.cy));
    EXPECT_EQ(filled.color[filled.pixel(sx, sy)].g, 128) << to_string(method);
    EXPECT_EQ(filled.index[filled.pixel(sx, sy)], RenderImages::kNoSample) << to_string(method);
  }
}

// (4b) Hole filling only ever adds coverage, at every image row. Its early
// outs read block coverage from a mip level of Σw; at a size whose mip
// chain passes an odd level (200 px: 25 rows at level 3), a downsampling
// blit may give some rows no weight, and a thin strip lying in them must
// not vanish. An 8-px strip swept over the middle rows of a 200×200
// image: every pixel covered without hole filling stays covered with it.
TEST(SplatRenderer, HoleFillingKeepsThinStripsAtEveryRow) {
  const Surfels plane = test::plane_grid(181, 0.001f, 0.0f);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 200, 500.0);  // 1 px per mm in the plane
  RenderConfig config = unlit_config();
  config.points.point_size_px = 3.0f;
  config.hole_fill.max_hole_px = 0;
  Gpu without(config);
  config.hole_fill.max_hole_px = 8;
  Gpu with(config);
  for (int offset_mm = -24; offset_mm <= 24; ++offset_mm) {
    std::vector<std::uint32_t> keep;
    for (std::uint32_t i = 0; i < plane.size(); ++i)
      if (std::abs(plane.positions[i].y - 0.001f * static_cast<float>(offset_mm)) < 0.0031f) keep.push_back(i);
    Surfels strip = plane.select(keep);
    strip.radii.assign(strip.size(), 0.0015f);
    // Each renderer on its own context: the two share no objects, and one
    // used while the other is current would reach that one's objects of the
    // same names (it did, unnoticed, while both made the same programs).
    without.context.make_current();
    without.renderer.upload(strip);
    with.context.make_current();
    with.renderer.upload(strip);
    for (SplatMethod method : kAllMethods) {
      without.context.make_current();
      without.renderer.render(camera, method);
      const RenderImages plain = without.renderer.read_images();
      with.context.make_current();
      with.renderer.render(camera, method);
      const RenderImages filled = with.renderer.read_images();
      std::size_t lost = 0, covered = 0;
      for (std::size_t p = 0; p < plain.color.size(); ++p) {
        covered += plain.color[p].a != 0 ? 1 : 0;
        lost += plain.color[p].a != 0 && filled.color[p].a == 0 ? 1 : 0;
      }
      ASSERT_GT(covered, 1000u) << to_string(method) << " at " << offset_mm << " mm";
      EXPECT_EQ(lost, 0u) << to_string(method) << ": strip at " << offset_mm << " mm";
    }
  }
}

// (4c) Hole filling fills exactly the pixels its rule names (resolve.comp):
// an empty pixel, or one showing a surface more than the tolerance behind,
// with covered pixels in front of it on both sides within max_hole_px
// along at least two of the four lines through it. The rule is evaluated
// here on the CPU over the image rendered without hole filling (same
// depths, same float arithmetic), and every other pixel must come out
// unchanged. The scene has holes of 1-8 px in a front plane over a back
// plane 3 cm behind (so some holes show it: see-through fills) and a border
// around the front plane's silhouette; reaches 4 and 8 walk a shared-memory
// halo, 30 the textures, and the points method (unit weights) has its own
// resolve variant and culls on the CPU.
TEST(SplatRenderer, HoleFillingFillsExactlyThePixelsItsRuleNames) {
  Surfels front = test::plane_grid(101, 0.001f, 0.3f, 0.0f, 11);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> where(-0.045f, 0.045f), size_m(0.0005f, 0.004f);
  std::vector<glm::vec3> centres;
  std::vector<float> radii_m;
  for (int h = 0; h < 40; ++h) centres.emplace_back(where(rng), where(rng), 0.0f), radii_m.push_back(size_m(rng));
  std::vector<std::uint32_t> keep;
  for (std::uint32_t i = 0; i < front.size(); ++i) {
    bool in_hole = false;
    for (std::size_t h = 0; h < centres.size(); ++h) in_hole |= glm::length(front.positions[i] - centres[h]) < radii_m[h];
    if (!in_hole) keep.push_back(i);
  }
  Surfels scene = front.select(keep);
  const Surfels back = test::plane_grid(141, 0.001f, 0.3f, -0.03f, 12);
  for (std::size_t i = 0; i < back.size(); ++i) {
    scene.positions.push_back(back.positions[i]);
    scene.normals.push_back(back.normals[i]);
    scene.colors.push_back(glm::u8vec3(40, 160, 220));
  }
  scene.radii.assign(scene.size(), 0.0015f);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 160, 500.0);

  RenderConfig config = unlit_config();
  config.points.point_size_px = 3.0f;
  config.culling.back_facing = true;
  config.hole_fill.max_hole_px = 0;
  Gpu open_gpu(config);
  open_gpu.renderer.upload(scene);
  // Every context lives to the end of the test: destroying one ends the
  // EGL display the others use.
  std::vector<std::unique_ptr<Gpu>> fillers;
  for (const int reach : {4, 8, 30}) {
    config.hole_fill.max_hole_px = reach;
    fillers.push_back(std::make_unique<Gpu>(config));
    Gpu& filling = *fillers.back();
    filling.renderer.upload(scene);
    const float tolerance = config.hole_fill.depth_tolerance_m;
    for (SplatMethod method : kAllMethods) {
      open_gpu.context.make_current();
      open_gpu.renderer.render(camera, method);
      const RenderImages open = open_gpu.renderer.read_images();
      filling.context.make_current();
      filling.renderer.render(camera, method);
      const RenderImages filled = filling.renderer.read_images();
      const auto in_front = [&](int x, int y, float limit) {
        return x >= 0 && y >= 0 && x < open.width && y < open.height && open.covered(x, y) &&
               open.depth[open.pixel(x, y)] < limit;
      };
      const int lines[4][2] = {{1, 0}, {0, 1}, {1, 1}, {1, -1}};
      std::size_t expected_fills = 0, see_through = 0, mismatches = 0, changed = 0;
      for (int y = 0; y < open.height; ++y)
        for (int x = 0; x < open.width; ++x) {
          const bool covered = open.covered(x, y);
          const float limit = covered ? open.depth[open.pixel(x, y)] - tolerance : 1e30f;
          int short_lines = 0;
          for (const auto& line : lines) {
            int ahead = 0, behind = 0;
            for (int k = reach; k >= 1; --k) {
              if (in_front(x + k * line[0], y + k * line[1], limit)) ahead = k;
              if (in_front(x - k * line[0], y - k * line[1], limit)) behind = k;
            }
            const float step = line[0] != 0 && line[1] != 0 ? std::sqrt(2.0f) : 1.0f;
            if (ahead > 0 && behind > 0 && static_cast<float>(ahead + behind - 1) * step <= static_cast<float>(reach))
              ++short_lines;
          }
          const bool fill = short_lines >= 2;
          const std::size_t i = open.pixel(x, y);
          const bool was_filled = filled.covered(x, y) && filled.index[i] == RenderImages::kNoSample;
          expected_fills += fill ? 1 : 0;
          see_through += fill && covered ? 1 : 0;
          mismatches += fill != was_filled ? 1 : 0;
          if (!fill && (filled.color[i] != open.color[i] || filled.depth[i] != open.depth[i] || filled.index[i] != open.index[i]))
            ++changed;
        }
      const std::string what = fmt::format("{}, max_hole_px {}", to_string(method), reach);
      EXPECT_GT(expected_fills, 100u) << what;  // the scene exercises the rule
      EXPECT_GT(see_through, 0u) << what;
      EXPECT_EQ(mismatches, 0u) << what << ": pixels filled against the rule, or left open";
      EXPECT_EQ(changed, 0u) << what << ": pixels the rule does not fill must not change";
    }
  }
}

// (4d) A colour-only render (the live view's) makes the same colour image as
// a full one, and refuses to hand back depth and index it did not make.
TEST(SplatRenderer, ColourOnlyRenderMatchesTheFullOne) {
  Surfels plane = test::plane_grid(81, 0.001f, 0.3f);
  plane.radii.assign(plane.size(), 0.0015f);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 96, 500.0);
  RenderConfig config = unlit_config();
  config.culling.back_facing = true;
  config.hole_fill.max_hole_px = 4;
  Gpu gpu(config);
  gpu.renderer.upload(plane);
  for (SplatMethod method : kAllMethods) {
    gpu.renderer.render(camera, method);
    const RenderImages full = gpu.renderer.read_images();
    gpu.renderer.render(camera, method, ReadBack::kColor);
    const RenderImages colour = gpu.renderer.read_images(ReadBack::kColor);
    EXPECT_GT(count_covered(full), 4000u) << to_string(method);
    EXPECT_TRUE(colour.color == full.color) << to_string(method);
    EXPECT_THROW(gpu.renderer.read_images(ReadBack::kColorDepthIndex), std::invalid_argument) << to_string(method);
  }
}

// (4e) The points resolve with back-face culling dispatches only the tiles
// the kept points can reach (listed on the CPU), the other paths every tile
// of the cloud's projected box. On a scene that culling leaves whole (every
// normal faces the eye, apart from points behind the camera, which draw
// nothing either way), both must write the same pixels: two jittered
// patches with holes in opposite corners of the view, one running past two
// of its edges, so that the tiles between them and outside the view are
// left out of the list.
TEST(SplatRenderer, ListedResolveTilesWriteWhatTheWholeBoxWrites) {
  Surfels scene = test::plane_grid(40, 0.004f, 0.35f, 0.0f, 3);  // 3.2 px apart: 2-px points leave holes
  const Surfels far_patch = test::plane_grid(20, 0.004f, 0.35f, 0.0f, 4);
  for (glm::vec3& p : scene.positions) p += glm::vec3(0.07f, 0.06f, 0.0f);  // past the top right corner
  for (std::size_t i = 0; i < far_patch.size(); ++i) {
    scene.positions.push_back(far_patch.positions[i] + glm::vec3(-0.07f, -0.07f, 0.0f));
    scene.normals.push_back(far_patch.normals[i]);
    scene.colors.push_back(glm::u8vec3(200, 60, 40));
  }
  for (int i = 0; i < 8; ++i) {  // behind the camera (z = 0.5 m)
    scene.positions.emplace_back(0.01f * static_cast<float>(i), 0.0f, 0.7f);
    scene.normals.emplace_back(0.0f, 0.0f, 1.0f);
    scene.colors.push_back(glm::u8vec3(0, 255, 0));
  }
  scene.radii.assign(scene.size(), 0.0015f);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 160, 400.0);
  RenderConfig config = unlit_config();
  config.points.point_size_px = 2.0f;
  config.hole_fill.max_hole_px = 4;
  RenderConfig culling = config;
  culling.culling.back_facing = true;
  Gpu whole_box(config);
  whole_box.renderer.upload(scene);
  Gpu listed(culling);  // lives to the end of the test with whole_box (one EGL display)
  listed.renderer.upload(scene);
  whole_box.context.make_current();
  whole_box.renderer.render(camera, SplatMethod::kPoints);
  const RenderImages expected = whole_box.renderer.read_images();
  listed.context.make_current();
  listed.renderer.render(camera, SplatMethod::kPoints);
  const RenderImages got = listed.renderer.read_images();
  std::size_t filled = 0;
  for (std::size_t i = 0; i < expected.color.size(); ++i)
    filled += expected.color[i].a != 0 && expected.index[i] == RenderImages::kNoSample ? 1 : 0;
  EXPECT_GT(count_covered(expected), 4000u);
  EXPECT_GT(filled, 50u);  // the hole filling ran, at the patches' edges and inside
  EXPECT_TRUE(got.color == expected.color);
  EXPECT_TRUE(got.depth == expected.depth);
  EXPECT_TRUE(got.index == expected.index);
}

// (5) The index image names the visible sample: two parallel planes, the
// front one (z = +0.05 m) covering only the left half. Wherever a pixel is
// covered its index must be a front-plane sample on the left and a back-plane
// sample on the right, and that sample must project within its footprint
// of the pixel.
TEST(SplatRenderer, IndexImageNamesTheVisibleSample) {
  Surfels back = test::plane_grid(100, 0.002f, 0.3f, 0.0f, 11);
  Surfels front = test::plane_grid(100, 0.002f, 0.3f, 0.05f, 12);
  std::vector<std::uint32_t> left;
  for (std::uint32_t i = 0; i < front.size(); ++i)
    if (front.positions[i].x < -0.01f) left.push_back(i);
  front = front.select(left);
  Surfels scene = back;
  const std::uint32_t first_front = static_cast<std::uint32_t>(scene.size());
  scene.append(front);
  RenderConfig config = unlit_config();
  config.points.point_size_px = 3.0f;
  Gpu gpu(config);
  gpu.renderer.upload(scene);
  const PinholeCamera camera = test::camera_on_z_axis(0.6, 160, 300.0);
  const double front_edge_px = camera.cx + 300.0 * -0.01 / (0.6 - 0.05);  // image column of x = −1 cm, front plane
  for (SplatMethod method : kAllMethods) {
    gpu.renderer.render(camera, method);
    const RenderImages image = gpu.renderer.read_images();
    int checked = 0, misnamed = 0, far_away = 0;
    for (int y = 30; y < 130; ++y)
      for (int x = 30; x < 130; ++x) {
        const std::uint32_t index = image.index[image.pixel(x, y)];
        if (index == RenderImages::kNoSample) continue;
        ++checked;
        const bool expect_front = x < front_edge_px - 3;
        const bool expect_back = x > front_edge_px + 3;
        if ((expect_front && index < first_front) || (expect_back && index >= first_front)) ++misnamed;
        const auto projected = camera.project_undistorted(glm::dvec3(scene.positions[index]));
        const double footprint_px =
            method == SplatMethod::kPoints
                ? 1.5 * std::sqrt(2.0) + 0.01  // corner of the 3-px square
                : gpu.renderer.radii()[index] * 300.0 / (0.6 - scene.positions[index].z) + 1.0;
        if (std::hypot(projected->x - x, projected->y - y) > footprint_px) ++far_away;
      }
    EXPECT_GT(checked, 9000) << to_string(method);
    EXPECT_EQ(misnamed, 0) << to_string(method);
    EXPECT_EQ(far_away, 0) << to_string(method);
  }
}

// (6) All three methods cover the same pixels of a sphere (points sized to
// the sampling density): every pixel where two methods disagree lies within
// 2 px of the analytic silhouette (GL_POINTS squares overhang it by up to
// 1.5·√2 px), and the overlaps are nearly complete.
TEST(SplatRenderer, AllMethodsAgreeOnCoverage) {
  RenderConfig config = unlit_config();
  config.points.point_size_px = 3.0f;  // 30k points: ~1.9 px apart at this scale
  Gpu gpu(config);
  gpu.renderer.upload(test::fibonacci_sphere(30000, 0.1f));
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 160, 300.0);
  const double circle_px = 300.0 * 0.1 / std::sqrt(0.5 * 0.5 - 0.1 * 0.1);
  std::vector<std::vector<bool>> masks;
  for (SplatMethod method : kAllMethods) {
    gpu.renderer.render(camera, method);
    const RenderImages image = gpu.renderer.read_images();
    std::vector<bool> mask(image.color.size());
    for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = image.color[i].a != 0;
    masks.push_back(mask);
    EXPECT_GT(count_covered(image), 11000u) << to_string(method);  // π·61² ≈ 11.7k
  }
  for (std::size_t a = 0; a < masks.size(); ++a)
    for (std::size_t b = a + 1; b < masks.size(); ++b) {
      std::size_t both = 0, either = 0;
      double worst = 0.0;
      for (int y = 0; y < 160; ++y)
        for (int x = 0; x < 160; ++x) {
          const std::size_t i = static_cast<std::size_t>(y) * 160 + static_cast<std::size_t>(x);
          both += masks[a][i] && masks[b][i];
          either += masks[a][i] || masks[b][i];
          if (masks[a][i] != masks[b][i])
            worst = std::max(worst, std::abs(std::hypot(x - camera.cx, y - camera.cy) - circle_px));
        }
      const std::string pair = std::string(to_string(kAllMethods[a])) + " vs " + std::string(to_string(kAllMethods[b]));
      EXPECT_LE(worst, 2.0) << pair;
      EXPECT_GT(static_cast<double>(both) / static_cast<double>(either), 0.93) << pair;
    }
}

// (6b) render.culling.back_facing: a plane whose normals (+z) face its
// camera is drawn as without culling; seen from behind it is drawn two-sided
// without culling and not at all with it, by every method. Surfels without
// normals are never culled (they face the camera).
TEST(SplatRenderer, BackFacingCullingDropsOnlySurfelsFacingAway) {
  RenderConfig config = unlit_config();
  config.points.point_size_px = 3.0f;
  RenderConfig culled = config;
  culled.culling.back_facing = true;
  Gpu two_sided(config);
  Gpu culling(culled);
  const Surfels plane = test::plane_grid(60, 0.003f, 0.35f);
  Surfels no_normals = plane;
  no_normals.normals.clear();
  const PinholeCamera front = test::camera_on_z_axis(0.5, 128, 300.0);
  const PinholeCamera behind = PinholeCamera::look_at({0, 0, -0.5}, {0, 0, 0}, {0, 1, 0}, 40.0, 128, 128);
  for (SplatMethod method : kAllMethods) {
    // Each renderer on its own context (the two share no objects).
    for (Gpu* gpu : {&two_sided, &culling}) {
      gpu->context.make_current();
      gpu->renderer.upload(plane);
    }
    const auto covered = [&](Gpu& gpu, const PinholeCamera& camera) {
      gpu.context.make_current();
      gpu.renderer.render(camera, method);
      return count_covered(gpu.renderer.read_images(ReadBack::kColor));
    };
    const std::size_t front_px = covered(two_sided, front);
    EXPECT_GT(front_px, 5000u) << to_string(method);
    EXPECT_EQ(covered(culling, front), front_px) << to_string(method);
    EXPECT_GT(covered(two_sided, behind), 1000u) << to_string(method);
    EXPECT_EQ(covered(culling, behind), 0u) << to_string(method);
    culling.context.make_current();
    culling.renderer.upload(no_normals);
    EXPECT_GT(covered(culling, behind), 1000u) << to_string(method) << ": surfels without normals face the camera";
  }
}

// (7) update() re-uploads only a range: recolouring the first half of the
// surfels shows up in exactly the pixels those surfels own.
TEST(SplatRenderer, UpdateReuploadsOnlyTheChangedRange) {
  Gpu gpu(unlit_config());
  Surfels plane = test::plane_grid(80, 0.002f, 0.0f);
  gpu.renderer.upload(plane);
  const std::size_t half = plane.size() / 2;  // rows y < 0 come first
  for (std::size_t i = 0; i < half; ++i) plane.colors[i] = {255, 0, 0};
  plane.colors[half] = {0, 0, 255};  // changed on the host but outside the range: must not show
  gpu.renderer.update(plane, 0, half);
  const PinholeCamera camera = test::camera_on_z_axis(0.5, 128, 300.0);
  gpu.renderer.render(camera, SplatMethod::kSplat);
  const RenderImages image = gpu.renderer.read_images();
  // World y < 0 is the bottom half of the image.
  const glm::u8vec4 bottom = image.color[image.pixel(64, 100)], top = image.color[image.pixel(64, 28)];
  EXPECT_EQ(bottom.r, 255);
  EXPECT_EQ(bottom.g, 0);
  EXPECT_EQ(top.g, 128);
  for (std::size_t i = 0; i < image.index.size(); ++i)
    if (image.index[i] != RenderImages::kNoSample) {
      EXPECT_NE(image.color[i].b, 255);
    }
  EXPECT_THROW(gpu.renderer.update(plane, half, plane.size()), std::invalid_argument);
}

TEST(SplatRenderer, ShadingFollowsTheLight) {
  // Lit from the camera's direction a sphere is brightest in the middle and
  // darker towards the rim (Lambert).
  RenderConfig config;
  config.shading = {{0.0f, 0.0f, -1.0f}, 0.1f, 0.9f, 0.0f, 16.0f};
  Gpu gpu(config);
  gpu.renderer.upload(test::fibonacci_sphere(20000, 0.1f));
  gpu.renderer.render(test::camera_on_z_axis(0.5, 160, 300.0), SplatMethod::kSplat);
  const RenderImages image = gpu.renderer.read_images();
  // n·l = cos(asin(55/61)) ≈ 0.43 at 55 px from the centre: 0.1 + 0.9·0.43
  // of the albedo in linear light, ~40 sRGB levels darker than the centre.
  EXPECT_GT(image.color[image.pixel(80, 80)].r, image.color[image.pixel(80 + 55, 80)].r + 25);
}

}  // namespace
}  // namespace facestream
