// Settings of the point renderer: the `render:` section of configs/render.yaml.
// Every field has the name of its YAML key (with the unit in the name) and
// its default here, the one place defaults live.
#pragma once

#include <filesystem>
#include <string_view>

#include <glm/vec3.hpp>

#include "facestream/core/config.h"

namespace facestream {

/// How surfels become pixels.
enum class SplatMethod {
  kSplat,    ///< 3-pass surface splatting with oriented disks (Botsch et al. 2005)
  kPoints,   ///< baseline: GL_POINTS sprites of a fixed pixel size
  kCompute,  ///< compute-shader splatting with atomics (after Schütz et al. 2021)
};
/// "splat", "points", "compute".
std::string_view to_string(SplatMethod method) noexcept;

/// The radial weight over a disk; both reach exactly 0 at the rim.
enum class SplatKernel { kGaussian, kQuartic };

/// Width of the compute path's atomic depth+index keys.
enum class AtomicWidth {
  kAuto,    ///< 64 bit where GL_NV_shader_atomic_int64 and GL_ARB_gpu_shader_int64 exist, else 32
  k32,      ///< quantised depth + index in 32 bits (any GL 4.3 driver, llvmpipe)
  k64,      ///< exact float depth + index; an error where the driver lacks 64-bit atomics
};

struct RenderConfig {
  /// render.egl_device_index: headless EGL device; -1 = first hardware device, else device 0.
  int egl_device_index = -1;

  /// render.radius: eq. 6 of Kim et al. 2012, r = h_l · h_g · r0 per surfel.
  struct Radius {
    /// r0 in metres; 0 = the cloud's mean nearest-neighbour distance, so the
    /// radius follows the sampling density of whatever cloud is drawn. ≥ 0.
    float r0_m = 0.0f;
    /// h_g, global factor (unitless, > 0): how far disks overlap their neighbours.
    float h_g = 2.0f;
    /// Clamp of h_l = d_nn / mean(d_nn) (unitless): random samples have
    /// near-duplicates (h_l → 0, a hole-maker) and isolated points (h_l ≫ 1).
    /// 0.3: feature-adaptive samples where w = 0.5 sit at h_l ~0.5, so 0.6
    /// drew every one of them at 0.6 · h_g · mean(d_nn), a size set by the
    /// skin's spacing (Fig. 4 features at 10 %: 34.8 → 35.9 dB with 0.3, the
    /// random baseline unchanged; 0.2 gives the same).
    float h_l_min = 0.3f;
    float h_l_max = 2.5f;
    /// h_l_min for a uniformly sampled face (the virtual rig's and the
    /// avatar's, not feature-weighted): the clamp the rig's recordings and
    /// their measured figures were made with before the default above went
    /// to 0.3 for feature-adaptive clouds (issue 26).
    static constexpr float kUniformSamplesHlMin = 0.6f;
  } radius;

  /// render.splat: the surface-splatting passes.
  struct Splat {
    /// ε, metres, > 0: visibility-pass depth offset; disks up to ε behind
    /// the front surface are blended (also the compute path's tolerance).
    float depth_offset_m = 0.0015f;
    SplatKernel kernel = SplatKernel::kGaussian;  ///< render.splat.kernel: gaussian | quartic
    /// Gaussian σ relative to the disk radius (unitless, (0, 2]).
    float kernel_sigma_rel = 0.45f;
  } splat;

  /// render.points: the GL_POINTS baseline.
  struct Points {
    float point_size_px = 2.0f;  ///< sprite edge in pixels, [1, 64]
  } points;

  /// render.compute: the compute-shader path.
  struct Compute {
    /// Largest footprint radius (pixels) one surfel is splatted over, [0, 64];
    /// larger disks are cut to this square. 0 = one pixel per surfel.
    int footprint_max_px = 12;
    /// Surfels whose projected radius (pixels) is at most this take the
    /// point path (Schütz et al. 2021): one atomicMin at the centre pixel,
    /// no scatter; the gather then blends, at every pixel, the disks of the
    /// visible surfels of its 3×3 neighbourhood. Larger disks are splatted
    /// over their footprint. [0, 8]; 0 = every surfel is splatted. Above
    /// ~2.5 px the 3×3 window cuts off the kernel tails and holes between
    /// centres more than 2 px apart stay open (the hole filling closes them).
    float point_splat_max_px = 2.5f;
    AtomicWidth atomics = AtomicWidth::kAuto;  ///< render.compute.atomics: auto | 32 | 64
  } compute;

  /// render.culling: surfels that are not drawn at all.
  struct Culling {
    /// render.culling.back_facing: drop surfels whose normal faces away from
    /// the eye. Right only for an oriented surface (normals out of the body,
    /// as the ICT face's and the scans' mesh normals are): its back is always
    /// hidden by its front, except where the front's samples leave a pixel
    /// uncovered, and there the back (the inner lining of the lips, the back
    /// of the head) would be drawn through the gap instead of the gap being
    /// filled. Off by default: point clouds of unknown orientation are drawn
    /// two-sided. Applies to all three methods.
    bool back_facing = false;
    /// render.culling.back_facing_margin_cos: a surfel is culled when the
    /// cosine between its normal and the direction to the eye is below −this,
    /// so silhouette surfels seen edge-on with noisy normals stay. [0, 1].
    float back_facing_margin_cos = 0.1f;
  } culling;

  /// render.hole_fill: image-space hole filling after normalisation.
  struct HoleFill {
    /// Holes up to this width (pixels) are filled; wider ones stay visible. 0 = off. [0, 64]
    int max_hole_px = 8;
    /// A covered pixel this far (metres) behind both sides of a gap counts
    /// as seen through a hole in the front surface. > 0.
    float depth_tolerance_m = 0.01f;
  } hole_fill;

  /// render.shading: deferred Phong shading.
  struct Shading {
    /// Direction towards the light in camera coordinates (OpenCV: x right,
    /// y down, z forward); normalised on use, must not be zero.
    glm::vec3 light_direction_cam{-0.35f, -0.55f, -1.0f};
    float ambient = 0.35f;    ///< [0, 1]
    float diffuse = 0.70f;    ///< [0, 1]
    float specular = 0.12f;   ///< [0, 1]
    float shininess = 24.0f;  ///< Phong exponent, ≥ 1
  } shading;

  /// render.output: images and projection.
  struct Output {
    glm::vec3 clear_color_rgb{255.0f, 255.0f, 255.0f};    ///< background, sRGB 0..255
    glm::vec3 missing_color_rgb{200.0f, 200.0f, 200.0f};  ///< surfels without colours, sRGB 0..255
    float near_m = 0.01f;  ///< near plane, metres, > 0
    float far_m = 20.0f;   ///< far plane, metres, > near_m
  } output;

  /// Reads a `render:` mapping; absent keys keep their defaults; every value
  /// is range-checked with an error naming file, line and key.
  static RenderConfig from_config(const ConfigNode& node);
  /// Loads `file`, reads its `render:` section and rejects unknown keys there.
  static RenderConfig load(const std::filesystem::path& file);
};

}  // namespace facestream
