// The avatar drawn as the live pipeline draws it (configs/avatar-replay.yaml:
// its face model, its render config with the pipeline.render overrides, ~23k
// even samples as the re-sampler keeps, one rig camera's view at the
// pipeline's half scale, llvmpipe): an open mouth shows no dark speckles on
// the lips. Needs the ICT FaceKit and IMM datasets (skips without them) and a
// headless GL context.
//
// The speckles (issue 10's "mouth-socket splats within ε of the lips"): the
// ICT mouth socket continues the skin into the mouth, so its lining behind
// the lips faces away from the camera 4–12 mm behind the lip surface; drawn
// two-sided, it (and the back of the head) is what a pixel gap between the
// lips' samples shows, and the hole filling keeps it, being nearer than its
// 1 cm see-through tolerance. The live render culls back-facing surfels and
// draws 3-pixel points with a 4-pixel hole reach, so that few gaps are left
// to show the gums and teeth either.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/avatar/deformable_face.h"
#include "facestream/core/data_root.h"
#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/splat_renderer.h"
#include "facestream/resample/baselines.h"
#include "facestream/runtime/pipeline_config.h"
#include "test_support.h"

namespace facestream {
namespace {

constexpr double kPi = 3.14159265358979323846;

/// A pixel "much darker than its 5×5 median": by at least this many grey
/// levels (0–255). The lips' own shading varies by ~10–25 levels over 5 px;
/// a socket surfel (sRGB 70, 28, 30) or a gum seen through a gap sits 50–120
/// below the lip around it.
constexpr int kDarkerByGrey = 50;

/// At most this many such pixels in the mouth box (~1,800–1,950 pixels).
/// What remains with the fix is the face's real dark detail: the photo's dark
/// lip line, the mouth corners and, turned, the edge of the dark mouth
/// interior seen past a lip corner; measured 14 (frontal) and 23 (25° yaw).
/// Drawn two-sided with 2-pixel points and a 2-pixel hole reach (the live
/// render before the fix) the
/// same views count 109 and 126, 90 and 88 of them 2–30 mm behind the
/// surface around them (socket lining and gums seen through gaps).
constexpr int kMaxDarkSpecklePixels = 30;

struct Speckles {
  int dark = 0;          ///< pixels ≥ kDarkerByGrey below their 5×5 median
  int see_through = 0;   ///< of those, more than 2 mm behind the median depth around them (informational)
  int pixels = 0;        ///< pixels in the box
};

// Dark speckles of `images` (colour, depth) inside `box`.
Speckles dark_speckles(const RenderImages& images, const cv::Rect& box) {
  cv::Mat rgba(images.height, images.width, CV_8UC4, const_cast<glm::u8vec4*>(images.color.data()));
  cv::Mat depth(images.height, images.width, CV_32F, const_cast<float*>(images.depth.data()));
  cv::Mat grey, grey_median, depth_median;
  cv::cvtColor(rgba, grey, cv::COLOR_RGBA2GRAY);
  cv::medianBlur(grey, grey_median, 5);
  cv::medianBlur(depth, depth_median, 5);
  Speckles s;
  for (int y = box.y; y < box.y + box.height; ++y)
    for (int x = box.x; x < box.x + box.width; ++x) {
      ++s.pixels;
      if (grey_median.at<std::uint8_t>(y, x) - grey.at<std::uint8_t>(y, x) < kDarkerByGrey) continue;
      ++s.dark;
      if (depth.at<float>(y, x) - depth_median.at<float>(y, x) > 0.002f) ++s.see_through;
    }
  return s;
}

// The box around the 20 mouth landmarks (iBUG 48–67) in `camera`, grown by 3
// pixels (the lips' outer edge lies just outside the landmarks), clipped.
cv::Rect mouth_box(const std::vector<glm::vec3>& landmarks, const PinholeCamera& camera) {
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  for (std::size_t i = 48; i < 68; ++i) {
    const auto p = camera.project(glm::dvec3(landmarks[i]));
    if (!p) continue;
    x0 = std::min(x0, p->x), y0 = std::min(y0, p->y), x1 = std::max(x1, p->x), y1 = std::max(y1, p->y);
  }
  const cv::Rect box(cv::Point(static_cast<int>(x0) - 3, static_cast<int>(y0) - 3),
                     cv::Point(static_cast<int>(x1) + 4, static_cast<int>(y1) + 4));
  return box & cv::Rect(0, 0, camera.width, camera.height);
}

// build/tests/runtime/avatar_render/<name>.png, for a person to look at.
void keep_image(const RenderImages& images, const cv::Rect& box, const std::string& name) {
  cv::Mat rgba(images.height, images.width, CV_8UC4, const_cast<glm::u8vec4*>(images.color.data())), bgr;
  cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
  cv::rectangle(bgr, box, {0, 200, 0});
  const std::filesystem::path dir = std::filesystem::path(FACESTREAM_TEST_IMAGE_DIR);
  std::filesystem::create_directories(dir);
  cv::imwrite((dir / (name + ".png")).string(), bgr);
}

// (1) With the live render's settings, an open mouth (jawOpen 0.8) seen
// frontally and turned 25° has at most kMaxDarkSpecklePixels dark speckle
// pixels in the mouth box;
// (2) the same frames drawn two-sided with 2-pixel points (the render before
// the fix) show the speckles, so the measure does see them.
TEST(AvatarRender, OpenMouthHasNoDarkSpecklesOnTheLips) {
  (void)FACESTREAM_REQUIRE_DATASET("ict-facekit");
  (void)FACESTREAM_REQUIRE_DATASET("imm");
  const PipelineConfig pipeline = PipelineConfig::load(project_config_dir() / "avatar-replay.yaml");
  ASSERT_EQ(pipeline.render_method, SplatMethod::kPoints);
  const RenderConfig live = pipeline.live_render_config(RenderConfig::load(pipeline.render_config));
  RenderConfig before = live;

  before.culling.back_facing = false;
  before.points.point_size_px = 2.0f;
  before.hole_fill.max_hole_px = 2;

  FaceModelConfig face = pipeline.face;
  face.texture_px = std::min(face.texture_px, 512);  // the lips' colour at 320×240 needs no more; loads faster
  const DeformableFaceModel model(face, 7, std::nullopt, test::data_root());
  std::vector<float> weights(model.expression_names().size(), 0.0f);
  const auto jaw = std::find(model.expression_names().begin(), model.expression_names().end(), "jawOpen");
  ASSERT_NE(jaw, model.expression_names().end());
  weights[static_cast<std::size_t>(jaw - model.expression_names().begin())] = 0.8f;

  // The re-sampler's first pass keeps target_splats even samples and the
  // feature regions add ~15 %; Poisson-disk samples are as even.
  const std::size_t count = pipeline.target_splats * 115 / 100;
  const std::vector<std::uint32_t> samples = poisson_disk_simplify(model.neutral_points(), count, BaselineConfig{}).indices;
  Surfels deformed;
  model.deform(weights, samples, deformed);
  const std::vector<glm::vec3> landmarks = model.landmarks(weights);

  EglContext context;
  for (const double yaw_deg : {0.0, 25.0}) {
    // configs/rig-2cam.yaml's cameras: 0.55 m from the pivot, 36° vertical
    // field of view, 640×480, here at the pipeline's render scale.
    const glm::dvec3 pivot(model.pivot());
    const double a = yaw_deg * kPi / 180.0;
    const glm::dvec3 eye = pivot + 0.55 * glm::dvec3(std::sin(a), 0.0, std::cos(a));
    const int width = static_cast<int>(640 * pipeline.render_scale), height = static_cast<int>(480 * pipeline.render_scale);
    const PinholeCamera camera = PinholeCamera::look_at(eye, pivot, {0, 1, 0}, 36.0, width, height);
    const cv::Rect box = mouth_box(landmarks, camera);
    ASSERT_GT(box.area(), 400) << "the mouth should span at least 20×20 pixels";
    Speckles with_fix, without_fix;
    double live_ms = 0, before_ms = 0;
    for (const bool fixed : {true, false}) {
      SplatRenderer renderer(fixed ? live : before, context.info());
      renderer.upload(deformed);
      // Median of 5 frames' render time (llvmpipe on a shared machine: a figure, not a bound).
      std::vector<double> ms;
      for (int k = 0; k < 5; ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        renderer.render(camera, SplatMethod::kPoints);
        renderer.finish();
        ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      }
      std::sort(ms.begin(), ms.end());
      (fixed ? live_ms : before_ms) = ms[2];
      const RenderImages images = renderer.read_images(ReadBack::kColorDepthIndex);
      (fixed ? with_fix : without_fix) = dark_speckles(images, box);
      keep_image(images, box, fmt::format("open_mouth_yaw{:.0f}_{}", yaw_deg, fixed ? "live" : "two_sided_2px"));
    }
    std::printf("[ figures ] yaw %.0f deg: dark speckle pixels in the %d-pixel mouth box: live render %d (%d see-through), "
                "two-sided 2-px points %d (%d see-through); render %.1f vs %.1f ms\n",
                yaw_deg, with_fix.pixels, with_fix.dark, with_fix.see_through, without_fix.dark, without_fix.see_through,
                live_ms, before_ms);
    EXPECT_LE(with_fix.dark, kMaxDarkSpecklePixels) << "yaw " << yaw_deg;
    EXPECT_GT(without_fix.dark, kMaxDarkSpecklePixels) << "yaw " << yaw_deg << ": the measure no longer sees the "
                                                          "two-sided render's speckles; re-check it";
  }
}

}  // namespace
}  // namespace facestream
