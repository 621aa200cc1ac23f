// simplify_render IN.ply OUT.png [RATIO]
//
// Uses facestream as an installed library (examples/simplify_render/
// CMakeLists.txt): reads a point cloud from a PLY file, keeps RATIO of its
// points (default 0.25) by spectral sampling (Öztireli, Alexa & Gross 2010),
// and renders the result headless (EGL surface splatting) from the cloud's +z
// side into a PNG.
//
// Exit status: 0 done; 1 an error (its message names the input); 2 wrong
// arguments; 77 no headless GL context on this machine (nothing was drawn).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <string>

#include <facestream/core/error.h>
#include <facestream/geometry/camera.h>
#include <facestream/geometry/ply.h>
#include <facestream/geometry/surfels.h>
#include <facestream/gpu/egl_context.h>
#include <facestream/gpu/render_images_io.h>
#include <facestream/gpu/splat_renderer.h>
#include <facestream/resample/spectral_sampler.h>

namespace {

constexpr int kNoGlContext = 77;

// A camera on the cloud's +z side, looking at its bounding-box centre and
// framing the box with 20 % to spare (as `facestream render --camera front`).
facestream::PinholeCamera front_camera(const facestream::Surfels& cloud, int width, int height) {
  constexpr double kFovYDeg = 30.0, kMargin = 1.2;
  const facestream::Bounds b = facestream::bounds_of(cloud.positions);
  const glm::dvec3 extent(b.extent()), centre(b.center());
  const double half_h = 0.5 * std::max(extent.y, extent.x * height / width) * kMargin;
  const double distance = half_h / std::tan(0.5 * kFovYDeg * M_PI / 180.0) + 0.5 * extent.z;
  return facestream::PinholeCamera::look_at(centre + glm::dvec3(0, 0, distance), centre, {0, 1, 0}, kFovYDeg, width,
                                            height, "front");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3 || argc > 4) {
    std::fprintf(stderr, "usage: %s IN.ply OUT.png [RATIO in (0, 1], default 0.25]\n", argv[0]);
    return 2;
  }
  try {
    const facestream::Surfels cloud = facestream::read_ply(argv[1]);
    const double ratio = argc == 4 ? std::stod(argv[3]) : 0.25;
    if (!(ratio > 0.0 && ratio <= 1.0)) {
      std::fprintf(stderr, "RATIO must be in (0, 1], got %s\n", argv[3]);
      return 2;
    }
    const facestream::SpectralSampler sampler{facestream::SpectralSamplerConfig{}};
    const facestream::SpectralSampling sampling = sampler(cloud, facestream::SampleTarget{.count = 0, .ratio = ratio});
    const facestream::Surfels simplified = facestream::sampled_points(cloud, sampling);

    std::unique_ptr<facestream::EglContext> context;
    try {
      context = std::make_unique<facestream::EglContext>();
    } catch (const facestream::Error& e) {
      std::fprintf(stderr, "no headless GL context on this machine: %s\n", e.what());
      return kNoGlContext;
    }
    facestream::SplatRenderer renderer(facestream::RenderConfig{}, context->info());
    renderer.upload(simplified);
    renderer.render(front_camera(simplified, 640, 480), facestream::SplatMethod::kSplat);
    const facestream::RenderImages images = renderer.read_images(facestream::ReadBack::kColor);
    facestream::write_color_png(argv[2], images);
    std::size_t covered = 0;
    for (const auto& c : images.color) covered += c.a != 0;
    std::printf("%s: %zu points, spectral sampling kept %zu (sigma_p %.2f mm); %zu of %d x %d px covered -> %s\n",
                argv[1], cloud.size(), simplified.size(), static_cast<double>(sampling.sigma_p_mm), covered,
                images.width, images.height, argv[2]);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "simplify_render: %s\n", e.what());
    return 1;
  }
}
