// SplatRenderer: draws Surfels into colour, depth and point-index images
// through one of three methods, on the GL context current at construction.
//
// Inputs: a Surfels cloud (positions required; normals, colours and radii
// optional) uploaded once into GPU buffers, and an OpenCV pinhole camera per
// frame. Outputs: RenderImages (colour, depth, index), or the colour image
// blitted into the current window.
//
// Methods (SplatMethod):
//  * splat — the seed's surface splatting (Botsch, Hornung, Zwicker,
//    Kobbelt, "High-quality surface splatting on today's GPUs", PBG 2005):
//    (1) visibility pass: every surfel as a disk in its tangent plane,
//        pushed back by ε along the view ray, depth only (plus the index of
//        the front-most disk);
//    (2) attribute pass: disks within ε of the front surface add colour·w,
//        normal·w, depth·w and w into float targets, w a smooth radial
//        kernel that is 0 at the rim;
//    (3) resolve: normalisation by Σw, image-space depth-based hole filling
//        of the albedo/normal/depth buffers (holes up to
//        render.hole_fill.max_hole_px wide; wider ones stay visible), and
//        deferred Phong shading.
//  * points — baseline: one GL_POINTS sprite of render.points.point_size_px
//    per surfel, then the same resolve.
//  * compute — compute-shader splatting after Schütz, Kerbl, Wimmer,
//    "Rendering Point Clouds with Compute Shaders and Vertex Order
//    Optimization" (EGSR 2021): atomicMin of packed (depth, index) per pixel
//    (64-bit keys where the driver has 64-bit atomics, else 32-bit keys with
//    quantised depth). Surfels projecting to at most
//    render.compute.point_splat_max_px are one-pixel points there, and a
//    gather pass blends, at each pixel, the disks of the visible surfels of
//    its 3×3 neighbourhood (no atomics); larger disks are splatted over
//    their footprint and blended in fixed point by a second scatter pass.
//    Then the same resolve.
//
// Splat radii: eq. 6 of Kim et al. 2012 (see splat_radii) unless the cloud
// carries its own.
//
// GPU memory per surfel: 28 bytes (position 3×f32, normal 2_10_10_10,
// colour RGBA8, radius f32, shared by all three methods, and the compute
// path's disk-list entry, u32); per
// pixel: 52 bytes of render targets (depth, index, two RGBA32F sums, and
// the resolved colour, depth and index) plus ~5 bytes of mipmaps, 12 bytes
// of the resolve's fill list, and for the compute path 36 bytes (32-bit
// keys) or 40 bytes (64-bit keys) more.
// The resolve is a compute pass over 8×8 tiles, dispatched over the tiles
// the cloud's projected bounding box reaches, that skips background tiles
// and walks holes in a shared-memory copy of each tile's neighbourhood; the
// pixels it finds to fill are listed and filled by a second dispatch, one
// invocation each (llvmpipe runs every branch for every pixel, so a fill's
// fetches inline cost every pixel of every tile).
// With render.culling.back_facing the points method culls on the CPU and
// draws the kept surfels by index (16 more host bytes per surfel): culled
// in the vertex shader, they sent llvmpipe down its slow clipping path. The
// same loop projects the kept points and lists the resolve tiles they can
// reach, which are all that is dispatched then.
//
// YAML: the `render:` section of configs/render.yaml (RenderConfig).
// Not thread-safe; use from the thread that has its context current.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string_view>
#include <vector>

#include <glm/gtc/type_precision.hpp>
#include <glm/vec3.hpp>

#include "facestream/geometry/camera.h"
#include "facestream/geometry/surfels.h"
#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/render_config.h"

namespace facestream {

/// Splat radii by eq. 6 of Kim et al. 2012: r_i = h_l,i · h_g · r0 with
/// h_l,i = d_i / mean(d), d_i the distance from point i to its nearest other
/// point (FLANN), h_l clamped to [h_l_min, h_l_max]. r0 = radius.r0_m, or
/// mean(d) when r0_m is 0. Returns one radius per point, metres. Throws
/// std::invalid_argument for fewer than 2 points or if every point coincides.
std::vector<float> splat_radii(std::span<const glm::vec3> positions, const RenderConfig::Radius& radius);

/// The images of one rendered frame, row 0 at the top (OpenCV order).
struct RenderImages {
  static constexpr std::uint32_t kNoSample = 0xFFFFFFFFu;
  int width = 0;
  int height = 0;
  /// Shaded sRGB colour; alpha 255 where a surface is shown (including
  /// filled holes), 0 on the background (whose rgb is the clear colour).
  std::vector<glm::u8vec4> color;
  /// Camera z (OpenCV, metres) of the visible surface; 0 on the background.
  std::vector<float> depth;
  /// Index (into the uploaded Surfels) of the sample visible at each pixel:
  /// the front-most disk (splat, compute) or point (points); kNoSample on the
  /// background and on pixels made by hole filling.
  std::vector<std::uint32_t> index;

  std::size_t pixel(int x, int y) const { return static_cast<std::size_t>(y) * static_cast<std::size_t>(width) + static_cast<std::size_t>(x); }
  bool covered(int x, int y) const { return color[pixel(x, y)].a != 0; }
};

/// Which images read_images() copies back (colour is always read).
enum class ReadBack { kColor, kColorDepthIndex };

/// Whether render() times its passes (for `facestream bench render`).
enum class PassTiming {
  kOff,                  ///< no waiting: passes overlap as the driver likes (use for fps)
  kFinishBetweenPasses,  ///< glFinish before and after every pass, wall time of each (slower frames)
};

/// Wall time of one pass of the last render() under PassTiming::kFinishBetweenPasses.
struct PassTime {
  std::string_view pass;  ///< e.g. "clear", "visibility", "blend", "gather", "mipmaps", "resolve", "fill"
  double ms = 0.0;        ///< milliseconds between the glFinish before and after the pass
  /// CPU milliseconds the process (every thread: a software driver's too)
  /// spent in that interval; unlike ms it does not grow when other
  /// processes share the cores.
  double cpu_ms = 0.0;
};

class SplatRenderer {
 public:
  /// Compiles the shaders on the current context. `gl` (the context's
  /// info) decides the compute path's key width (config.compute.atomics).
  /// Throws Error(kGpu) with the shader name and the driver's log if a
  /// shader fails, Error(kConfig) if 64-bit atomics are demanded but absent.
  SplatRenderer(const RenderConfig& config, const GlInfo& gl);
  ~SplatRenderer();
  SplatRenderer(const SplatRenderer&) = delete;
  SplatRenderer& operator=(const SplatRenderer&) = delete;

  /// Uploads `cloud` into new GPU buffers (the only full upload; frames then
  /// read those buffers). Radii: cloud.radii if present, else splat_radii().
  /// Missing normals make camera-facing disks; missing colours use
  /// render.output.missing_color_rgb. Throws std::invalid_argument for an
  /// inconsistent or empty cloud, Error(kGpu) if the buffers cannot be made,
  /// Error(kInput) for more than 2^24 surfels with 32-bit keys.
  void upload(const Surfels& cloud);

  /// Re-uploads points [first, first + count) of `cloud` (same size as the
  /// uploaded cloud: positions, normals, colours and radii of that range
  /// only). Radii of the range: cloud.radii if present, else splat_radii()
  /// over the whole cloud. Throws std::invalid_argument if the range or the
  /// size does not match.
  void update(const Surfels& cloud, std::size_t first, std::size_t count);

  /// Number of uploaded surfels.
  std::size_t size() const noexcept;
  /// Radii in use (metres), one per uploaded surfel.
  const std::vector<float>& radii() const noexcept;

  /// Renders the uploaded cloud seen by `camera` (its width × height, K and
  /// [R|t]; distortion is ignored, as by any rasteriser) with `method`.
  /// `outputs`: the images made; kColor leaves the depth and index images
  /// out (a live view reads colour alone: on llvmpipe their clears and
  /// stores cost ~0.4 ms at 320×240). Targets are (re)made when the size
  /// changes. Returns without waiting for the GPU. Throws
  /// std::invalid_argument if nothing was uploaded.
  void render(const PinholeCamera& camera, SplatMethod method, ReadBack outputs = ReadBack::kColorDepthIndex);

  /// Waits for the last render() and copies its images back. Throws
  /// std::invalid_argument for depth and index after a colour-only render.
  RenderImages read_images(ReadBack what = ReadBack::kColorDepthIndex) const;

  /// Copies the last render's colour image into the default framebuffer of
  /// the current (window) context at its size, 0..width × 0..height.
  void blit_to_window(int width, int height) const;

  /// Blocks until the GPU has finished every command issued so far.
  void finish() const;

  /// Turns per-pass timing of render() on or off (default off).
  void set_pass_timing(PassTiming timing) noexcept;
  /// The passes of the last render() in order with their wall times; empty
  /// unless it ran under PassTiming::kFinishBetweenPasses.
  const std::vector<PassTime>& last_pass_times() const noexcept;

  /// True if the compute path uses 64-bit depth+index keys.
  bool uses_64bit_keys() const noexcept;
  /// GPU bytes per surfel of the uploaded buffers (28).
  std::size_t gpu_bytes_per_surfel() const noexcept;
  /// GPU bytes of per-pixel targets and buffers for `method` at the current size.
  std::size_t gpu_bytes_per_pixel(SplatMethod method) const noexcept;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace facestream
