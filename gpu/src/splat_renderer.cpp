// SplatRenderer: buffers, targets and passes. The algorithms live in the
// shaders (src/shaders/*); their file comments cite the papers:
//   Botsch, Hornung, Zwicker, Kobbelt, "High-quality surface splatting on
//     today's GPUs", Eurographics Symposium on Point-Based Graphics 2005;
//   Schütz, Kerbl, Wimmer, "Rendering Point Clouds with Compute Shaders and
//     Vertex Order Optimization", Computer Graphics Forum (EGSR) 2021;
//   Kim et al., ETRI J. 2012, eq. 6 (splat radii, splat_radii.cpp).
#include "facestream/gpu/splat_renderer.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <ctime>
#include <cmath>

#include <fmt/format.h>
#include <glm/geometric.hpp>
#include <glm/gtc/type_ptr.hpp>

#include "facestream/core/error.h"
#include "gl_objects.h"
#include "shaders.h"

namespace facestream {

namespace {

// Explicit uniform locations shared with the GLSL (layout(location = N)).
namespace loc {
constexpr GLint kView = 0, kProjection = 1, kDepthOffset = 2, kPointSize = 3, kCullBelowCos = 4;
constexpr GLint kWorldToCamera = 0, kIntrinsics = 1, kSizePx = 2, kCount = 3, kComputeDepthOffset = 4,
                kFootprintMax = 5, kDepthRange = 6, kNear = 7, kIndexBits = 8, kPointSplatMax = 9, kTilesX = 10,
                kPointTileFlags = 11, kComputeCullBelowCos = 12;
constexpr GLint kMaxHole = 0, kHoleDepthTolerance = 1, kLight = 2, kPhong = 3, kResolveIntrinsics = 5, kHeight = 6,
                kCoverageLevel = 7, kTileOrigin = 8, kWriteDepthIndex = 9, kTileList = 10;
}  // namespace loc

// Vertex attribute / SSBO binding points of the surfel buffers.
constexpr GLuint kPositions = 0, kNormals = 1, kColors = 2, kRadii = 3;
// SSBO bindings of the compute path's per-pixel buffers.
constexpr GLuint kKeys = 4, kAccumulation = 5, kTileFlags = 6, kDiskList = 7;
// SSBO bindings of the resolve's tile list and fill list (resolve.comp).
constexpr GLuint kResolveTiles = 8, kFillList = 9;
constexpr GLuint kComputeGroup = 128;  // compute_splat.comp local_size_x
constexpr int kTilePx = 8;             // compute_gather.comp / resolve.comp work groups: 8×8 pixel tiles
// resolve.comp FillList: header {fill pass groups x, y, z, entry count}, then
// 3 words per listed pixel; FILL_GROUP pixels per fill work group.
constexpr GLuint kFillListHeader[4] = {0, 1, 1, 0};
constexpr std::size_t kFillEntryWords = 3;
// Largest max_hole_px whose walks run on a shared-memory halo: (8 + 2·24)²
// floats = 12.5 KiB, within GL's 32 KiB minimum; wider reaches fetch textures.
constexpr int kMaxHaloWalkPx = 24;
// compute_splat.comp DiskList header: indirect dispatch (x, y, z), then the disk count.
constexpr GLuint kDiskListHeader[4] = {0, 1, 1, 0};
constexpr std::size_t kAccumulationInts = 8;  // Σ rgb·w, Σ w, Σ normal·w, unused (compute_splat.comp)

// GL_INT_2_10_10_10_REV, signed normalised: x in bits 0-9, y 10-19, z 20-29.
std::uint32_t pack_normal(const glm::vec3& n) {
  auto field = [](float v) {
    return static_cast<std::uint32_t>(static_cast<std::int32_t>(std::lround(std::clamp(v, -1.0f, 1.0f) * 511.0f))) &
           0x3FFu;
  };
  return field(n.x) | (field(n.y) << 10) | (field(n.z) << 20);
}

// The normal a GL_INT_2_10_10_10_REV attribute (normalised) reads as:
// max(v / 511, −1) per field, as common.glsl's unpack_snorm_10_10_10.
glm::vec3 unpack_normal(std::uint32_t bits) {
  auto field = [bits](int shift) {
    const auto v = static_cast<std::int32_t>(bits << (22 - shift)) >> 22;
    return std::max(static_cast<float>(v) / 511.0f, -1.0f);
  };
  return {field(0), field(10), field(20)};
}

std::uint32_t pack_color(const glm::u8vec3& c) {
  return static_cast<std::uint32_t>(c.r) | (static_cast<std::uint32_t>(c.g) << 8) |
         (static_cast<std::uint32_t>(c.b) << 16) | 0xFF000000u;
}

glm::u8vec3 to_u8(const glm::vec3& rgb) {
  return glm::u8vec3(glm::clamp(glm::round(rgb), glm::vec3(0.0f), glm::vec3(255.0f)));
}

glm::vec3 srgb_unit(const glm::vec3& rgb) { return rgb / 255.0f; }

// OpenCV [R | t] as a column-major 4×4 for the compute shader.
glm::mat4 world_to_camera(const PinholeCamera& camera) {
  glm::dmat4 m(1.0);
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) m[c][r] = camera.R[c][r];
  m[3] = glm::dvec4(camera.t, 1.0);
  return glm::mat4(m);
}

}  // namespace

struct SplatRenderer::Impl {
  RenderConfig config;
  bool keys64 = false;

  gl::Program splat_visibility, splat_attribute, points, compute_visibility, compute_blend, compute_gather, resolve,
      resolve_points, resolve_fill;
  bool halo_walk = false;  // resolve.comp HALO_WALK

  // Surfel buffers (24 bytes per surfel, + 4 for the compute path's disk list).
  std::size_t count = 0;
  gl::Buffer positions, normals, colors, radii_buffer;
  std::vector<float> radii;
  glm::vec3 bound_center{0.0f};
  float bound_radius = 0.0f;
  // Axis-aligned box of every disk (positions grown by the largest radius),
  // world: what the resolve's tile range is projected from.
  glm::vec3 disk_box_min{0.0f}, disk_box_max{0.0f};
  GLuint index_bits = 1;
  gl::VertexArray splat_vao, points_vao;
  // Back-face culling of the points method (cull_points): the surfels'
  // positions and packed normals as uploaded, and the indices it drew.
  std::vector<glm::vec3> host_positions;
  std::vector<std::uint32_t> host_normals;
  std::vector<std::uint32_t> visible_scratch;
  gl::Buffer visible_points;
  // The resolve's work-group tiles (16 px, resolve.comp u_tile_list) that
  // the points cull_points kept can reach in this view, x | y << 16; valid
  // for the frame cull_points ran in (resolve_tiles_listed).
  std::vector<std::uint8_t> resolve_tile_marks;
  std::vector<std::uint32_t> resolve_tile_scratch;
  bool resolve_tiles_listed = false;

  // Render targets at the current size.
  int width = 0, height = 0;
  gl::Texture depth, visible_index, color_weight, normal_depth_weight, out_color, out_depth, out_index;
  gl::Framebuffer fbo_visibility, fbo_attribute, fbo_points, fbo_resolve;
  gl::Buffer keys, accumulation, tile_flags, disk_list;
  gl::Buffer resolve_tile_list, fill_list;  // resolve.comp TileList, FillList
  int tiles_x = 0, tiles_y = 0;
  bool rendered = false;
  ReadBack rendered_outputs = ReadBack::kColorDepthIndex;  // what the last render() made
  int coverage_level = 0;  // mip level of color_weight read by the hole filling

  // Per-pass timing (PassTiming::kFinishBetweenPasses): glFinish closes each pass.
  PassTiming pass_timing = PassTiming::kOff;
  std::vector<PassTime> pass_times;
  std::chrono::steady_clock::time_point pass_start;
  double pass_start_cpu_ms = 0.0;

  static double process_cpu_ms() {
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
  }
  void begin_passes() {
    pass_times.clear();
    if (pass_timing == PassTiming::kOff) return;
    glFinish();
    pass_start = std::chrono::steady_clock::now();
    pass_start_cpu_ms = process_cpu_ms();
  }
  void end_pass(std::string_view name) {
    if (pass_timing == PassTiming::kOff) return;
    glFinish();
    const auto now = std::chrono::steady_clock::now();
    const double cpu = process_cpu_ms();
    pass_times.push_back({name, std::chrono::duration<double, std::milli>(now - pass_start).count(), cpu - pass_start_cpu_ms});
    pass_start = now;
    pass_start_cpu_ms = cpu;
  }

  std::string prelude(bool compute) const {
    std::string p;
    if (compute && keys64) p += "#extension GL_ARB_gpu_shader_int64 : require\n#extension GL_NV_shader_atomic_int64 : require\n";
    p += fmt::format("#define KERNEL_GAUSSIAN {}\n#define KERNEL_SIGMA_REL {:.6f}\n#define PACK64 {}\n",
                     config.splat.kernel == SplatKernel::kGaussian ? 1 : 0, config.splat.kernel_sigma_rel,
                     keys64 ? 1 : 0);
    return p;
  }

  void build_programs() {
    const std::string common = std::string(shaders::common_glsl);
    const std::string raster = prelude(false) + common;
    splat_visibility = gl::make_program("splat visibility", {{GL_VERTEX_SHADER, shaders::splat_vert},
                                                             {GL_FRAGMENT_SHADER, shaders::splat_visibility_frag}},
                                        raster);
    splat_attribute = gl::make_program("splat attribute", {{GL_VERTEX_SHADER, shaders::splat_vert},
                                                           {GL_FRAGMENT_SHADER, shaders::splat_attribute_frag}},
                                       raster);
    points = gl::make_program("points", {{GL_VERTEX_SHADER, shaders::points_vert},
                                         {GL_FRAGMENT_SHADER, shaders::points_frag}},
                              raster);
    // The hole walks read a shared-memory copy of the tile's neighbourhood
    // (resolve.comp HALO_WALK) while it fits in kMaxHaloWalkPx: its size
    // is fixed at compile time.
    const int hole = config.hole_fill.max_hole_px;
    halo_walk = hole > 0 && hole <= kMaxHaloWalkPx;
    auto resolve_defines = [&](bool unit_weights) {
      return fmt::format("#ifndef FILL_PASS\n#define FILL_PASS 0\n#endif\n#define HALO_WALK {}\n#define HALO_HOLE_PX {}\n#define UNIT_WEIGHTS {}\n", halo_walk ? 1 : 0,
                         halo_walk ? hole : 1, unit_weights ? 1 : 0) + raster;
    };
    resolve = gl::make_program("resolve", {{GL_COMPUTE_SHADER, shaders::resolve_comp}}, resolve_defines(false));
    // Points have Σw = 1 wherever covered: the halo needs one fetch per
    // pixel and no coverage mipmaps.
    resolve_points = gl::make_program("resolve points", {{GL_COMPUTE_SHADER, shaders::resolve_comp}}, resolve_defines(true));
    // The hole pixels the halo walks list (any method), filled one per invocation.
    if (halo_walk)
      resolve_fill = gl::make_program("resolve fill", {{GL_COMPUTE_SHADER, shaders::resolve_comp}},
                                      "#define FILL_PASS 1\n" + resolve_defines(false));
    const std::string compute = prelude(true) + common;
    compute_visibility = gl::make_program("compute visibility", {{GL_COMPUTE_SHADER, shaders::compute_splat_comp}},
                                          "#define PASS_VISIBILITY 1\n#define PASS_BLEND 0\n" + compute);
    compute_blend = gl::make_program("compute blend", {{GL_COMPUTE_SHADER, shaders::compute_splat_comp}},
                                     "#define PASS_VISIBILITY 0\n#define PASS_BLEND 1\n" + compute);
    compute_gather = gl::make_program("compute gather", {{GL_COMPUTE_SHADER, shaders::compute_gather_comp}}, compute);
  }

  void build_vertex_arrays() {
    splat_vao = gl::make_vertex_array();
    points_vao = gl::make_vertex_array();
    for (GLuint vao : {splat_vao.id(), points_vao.id()}) {
      glVertexArrayAttribFormat(vao, kPositions, 3, GL_FLOAT, GL_FALSE, 0);
      glVertexArrayAttribFormat(vao, kNormals, 4, GL_INT_2_10_10_10_REV, GL_TRUE, 0);
      glVertexArrayAttribFormat(vao, kColors, 4, GL_UNSIGNED_BYTE, GL_TRUE, 0);
      glVertexArrayAttribFormat(vao, kRadii, 1, GL_FLOAT, GL_FALSE, 0);
      for (GLuint a : {kPositions, kNormals, kColors, kRadii}) {
        glVertexArrayAttribBinding(vao, a, a);
        glEnableVertexArrayAttrib(vao, a);
      }
    }
    // One disk per instance: the quad's 4 vertices share the surfel's attributes.
    for (GLuint a : {kPositions, kNormals, kColors, kRadii}) glVertexArrayBindingDivisor(splat_vao.id(), a, 1);
    gl::check("creating vertex arrays");
  }

  void bind_buffers_to_vertex_arrays() {
    for (GLuint vao : {splat_vao.id(), points_vao.id()}) {
      glVertexArrayVertexBuffer(vao, kPositions, positions.id(), 0, sizeof(glm::vec3));
      glVertexArrayVertexBuffer(vao, kNormals, normals.id(), 0, sizeof(std::uint32_t));
      glVertexArrayVertexBuffer(vao, kColors, colors.id(), 0, sizeof(std::uint32_t));
      glVertexArrayVertexBuffer(vao, kRadii, radii_buffer.id(), 0, sizeof(float));
    }
  }

  void make_targets(int w, int h) {
    width = w;
    height = h;
    depth = gl::make_texture_2d(GL_DEPTH_COMPONENT32F, w, h);
    visible_index = gl::make_texture_2d(GL_R32UI, w, h);
    // Mipmapped: the resolve pass reads block coverage from a coarse level.
    // Coarsest level whose blocks (2^level px) still span the hole-filling
    // search window of a whole 8×8 resolve tile, 8 + 2·max_hole_px pixels,
    // so one test skips a background tile; only levels up to it are made
    // (and regenerated each frame). The texture is padded to whole blocks
    // (the padding stays 0: uncovered), so every level halves an even size
    // and each block averages exactly its own pixels. Unpadded, an odd
    // level (720 rows: 45 at level 4) is downsampled by a filtering blit
    // that may give some rows no weight, and a thin strip lying in them
    // would vanish from the image.
    const int window = kTilePx + 2 * config.hole_fill.max_hole_px;
    coverage_level = static_cast<int>(std::bit_width(static_cast<unsigned>(window - 1)));
    const int block = 1 << coverage_level;
    color_weight = gl::make_texture_2d(GL_RGBA32F, (w + block - 1) / block * block, (h + block - 1) / block * block,
                                       coverage_level + 1);
    const GLfloat zero4[4] = {0, 0, 0, 0};
    glClearTexImage(color_weight.id(), 0, GL_RGBA, GL_FLOAT, zero4);  // raster clears stop at w × h
    normal_depth_weight = gl::make_texture_2d(GL_RGBA32F, w, h);
    out_color = gl::make_texture_2d(GL_RGBA8, w, h);
    out_depth = gl::make_texture_2d(GL_R32F, w, h);
    out_index = gl::make_texture_2d(GL_R32UI, w, h);
    auto attach = [](const gl::Framebuffer& fbo, std::initializer_list<GLuint> colours, GLuint depth_texture,
                     const char* name) {
      std::vector<GLenum> draw;
      for (GLuint texture : colours) {
        const GLenum attachment = GL_COLOR_ATTACHMENT0 + static_cast<GLenum>(draw.size());
        glNamedFramebufferTexture(fbo.id(), attachment, texture, 0);
        draw.push_back(attachment);
      }
      if (depth_texture != 0) glNamedFramebufferTexture(fbo.id(), GL_DEPTH_ATTACHMENT, depth_texture, 0);
      glNamedFramebufferDrawBuffers(fbo.id(), static_cast<GLsizei>(draw.size()), draw.data());
      const GLenum status = glCheckNamedFramebufferStatus(fbo.id(), GL_DRAW_FRAMEBUFFER);
      if (status != GL_FRAMEBUFFER_COMPLETE)
        fail(ErrorCode::kGpu, "framebuffer '{}' is incomplete: status 0x{:04X}", name, status);
    };
    fbo_visibility = gl::make_framebuffer();
    attach(fbo_visibility, {visible_index.id()}, depth.id(), "splat visibility");
    fbo_attribute = gl::make_framebuffer();
    attach(fbo_attribute, {color_weight.id(), normal_depth_weight.id()}, depth.id(), "splat attribute");
    fbo_points = gl::make_framebuffer();
    attach(fbo_points, {color_weight.id(), normal_depth_weight.id(), visible_index.id()}, depth.id(), "points");
    fbo_resolve = gl::make_framebuffer();  // read by blit_to_window only (the resolve writes images)
    attach(fbo_resolve, {out_color.id()}, 0, "resolve");
    const auto pixels = static_cast<GLsizeiptr>(w) * h;
    keys = gl::make_buffer(pixels * (keys64 ? 8 : 4), nullptr);
    accumulation = gl::make_buffer(pixels * static_cast<GLsizeiptr>(kAccumulationInts * sizeof(std::int32_t)), nullptr);
    tiles_x = (w + kTilePx - 1) / kTilePx;
    tiles_y = (h + kTilePx - 1) / kTilePx;
    // Two flags per tile: a disk surfel reaches it; from tiles_x·tiles_y on, a
    // point surfel's gather window does (u_point_tile_flags in the shaders).
    tile_flags = gl::make_buffer(static_cast<GLsizeiptr>(tiles_x) * tiles_y * 2 * 4, nullptr);
    // At most one entry per tile (the 16-px tiles are fewer) and one per pixel.
    resolve_tile_list = gl::make_buffer(static_cast<GLsizeiptr>(tiles_x) * tiles_y * 4, nullptr);
    fill_list = gl::make_buffer(static_cast<GLsizeiptr>(sizeof(kFillListHeader) + pixels * kFillEntryWords * 4), nullptr);
    gl::check(fmt::format("creating {}x{} render targets", w, h));
  }

  void clear_raster_targets(GLuint fbo, bool index_target) {
    const GLfloat zero[4] = {0, 0, 0, 0};
    const GLuint no_sample[4] = {RenderImages::kNoSample, 0, 0, 0};
    const GLfloat far_depth = 1.0f;
    if (fbo == fbo_visibility.id()) {
      glClearNamedFramebufferuiv(fbo, GL_COLOR, 0, no_sample);
    } else {
      glClearNamedFramebufferfv(fbo, GL_COLOR, 0, zero);
      glClearNamedFramebufferfv(fbo, GL_COLOR, 1, zero);
      if (index_target) glClearNamedFramebufferuiv(fbo, GL_COLOR, 2, no_sample);
    }
    glClearNamedFramebufferfv(fbo, GL_DEPTH, 0, &far_depth);
  }

  void draw_splats(const PinholeCamera& camera) {
    const glm::mat4 view = camera.gl_view();
    const glm::mat4 projection = camera.gl_projection(config.output.near_m, config.output.far_m);
    glViewport(0, 0, width, height);
    glBindVertexArray(splat_vao.id());
    glEnable(GL_DEPTH_TEST);
    glDisable(GL_CULL_FACE);  // disks are two-sided

    // (1) visibility: depth of the ε-shifted front surface, index of the front disk.
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo_visibility.id());
    clear_raster_targets(fbo_visibility.id(), false);
    end_pass("clear");
    glDepthFunc(GL_LESS);
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
    glUseProgram(splat_visibility.id());
    glProgramUniformMatrix4fv(splat_visibility.id(), loc::kView, 1, GL_FALSE, glm::value_ptr(view));
    glProgramUniformMatrix4fv(splat_visibility.id(), loc::kProjection, 1, GL_FALSE, glm::value_ptr(projection));
    glProgramUniform1f(splat_visibility.id(), loc::kDepthOffset, config.splat.depth_offset_m);
    glProgramUniform1f(splat_visibility.id(), loc::kCullBelowCos, cull_below_cos());
    glDrawArraysInstanced(GL_TRIANGLE_STRIP, 0, 4, static_cast<GLsizei>(count));
    end_pass("visibility");

    // (2) attributes: every disk within ε of the front surface, summed.
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo_attribute.id());
    const GLfloat zero[4] = {0, 0, 0, 0};
    glClearNamedFramebufferfv(fbo_attribute.id(), GL_COLOR, 0, zero);
    glClearNamedFramebufferfv(fbo_attribute.id(), GL_COLOR, 1, zero);
    end_pass("clear");
    glDepthFunc(GL_LEQUAL);
    glDepthMask(GL_FALSE);
    glEnable(GL_BLEND);
    glBlendEquation(GL_FUNC_ADD);
    glBlendFunc(GL_ONE, GL_ONE);
    glUseProgram(splat_attribute.id());
    glProgramUniformMatrix4fv(splat_attribute.id(), loc::kView, 1, GL_FALSE, glm::value_ptr(view));
    glProgramUniformMatrix4fv(splat_attribute.id(), loc::kProjection, 1, GL_FALSE, glm::value_ptr(projection));
    glProgramUniform1f(splat_attribute.id(), loc::kDepthOffset, 0.0f);
    glProgramUniform1f(splat_attribute.id(), loc::kCullBelowCos, cull_below_cos());
    glDrawArraysInstanced(GL_TRIANGLE_STRIP, 0, 4, static_cast<GLsizei>(count));
    glDisable(GL_BLEND);
    glDepthMask(GL_TRUE);
    end_pass("blend");
  }

  void draw_points(const PinholeCamera& camera) {
    resolve_tiles_listed = false;
    const glm::mat4 view = camera.gl_view();
    const glm::mat4 projection = camera.gl_projection(config.output.near_m, config.output.far_m);
    glViewport(0, 0, width, height);
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo_points.id());
    clear_raster_targets(fbo_points.id(), true);
    end_pass("clear");
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
    glEnable(GL_PROGRAM_POINT_SIZE);
    glBindVertexArray(points_vao.id());
    glUseProgram(points.id());
    glProgramUniformMatrix4fv(points.id(), loc::kView, 1, GL_FALSE, glm::value_ptr(view));
    glProgramUniformMatrix4fv(points.id(), loc::kProjection, 1, GL_FALSE, glm::value_ptr(projection));
    glProgramUniform1f(points.id(), loc::kPointSize, config.points.point_size_px);
    if (!config.culling.back_facing) {
      glProgramUniform1f(points.id(), loc::kCullBelowCos, cull_below_cos());
      glDrawArrays(GL_POINTS, 0, static_cast<GLsizei>(count));
    } else {
      // Culled here and drawn by index (gl_VertexID is then the surfel's
      // index, as with glDrawArrays). A point the vertex shader dropped by
      // moving it out of the clip volume would send its whole batch down
      // Mesa's per-primitive draw pipeline (clipped vertices do): on
      // llvmpipe that cost half again per drawn point.
      const GLsizei visible = cull_points(camera, view);
      glProgramUniform1f(points.id(), loc::kCullBelowCos, -2.0f);
      if (visible > 0) glDrawElements(GL_POINTS, visible, GL_UNSIGNED_INT, nullptr);
    }
    end_pass("points");
  }

  // Writes into visible_points the indices of the surfels the back-face
  // test of points.vert keeps in this view (the normal as uploaded,
  // 2_10_10_10); returns their count. With the points
  // resolve (16-px halo tiles) it also lists, in resolve_tile_list, the
  // tiles those points' sprites and the hole walks from them can reach.
  GLsizei cull_points(const PinholeCamera& camera, const glm::mat4& view) {
    // The test cos(n, d) >= keep_from, n the normal and d the vector to the
    // eye, in world coordinates and without square roots: the sign of n · d,
    // then (n · d)² against keep_from² |n|² |d|². A normal too short to have
    // a direction (|n|² < 1/4) faces the eye, as in points.vert.
    const glm::mat3 rotation(view);
    const glm::vec3 eye = -glm::transpose(rotation) * glm::vec3(view[3]);
    const float keep_from = cull_below_cos();
    const float keep_from_sq = keep_from * keep_from;
    const bool list_tiles = halo_walk;
    const int group_px = 2 * kTilePx;  // resolve.comp TILE_PX with UNIT_WEIGHTS
    const int groups_x = (width + group_px - 1) / group_px, groups_y = (height + group_px - 1) / group_px;
    // A written pixel lies within the hole reach of a covered one, which lies
    // within half a sprite of its point's window position; one pixel more
    // for rounding.
    const float reach_px = 0.5f * config.points.point_size_px + static_cast<float>(config.hole_fill.max_hole_px) + 1.0f;
    const float fx = static_cast<float>(camera.fx), fy = static_cast<float>(camera.fy);
    const float cx = static_cast<float>(camera.cx), cy = static_cast<float>(camera.cy);
    const float near_m = config.output.near_m;
    if (list_tiles) resolve_tile_marks.assign(static_cast<std::size_t>(groups_x) * static_cast<std::size_t>(groups_y), 0);
    visible_scratch.clear();
    for (std::size_t i = 0; i < count; ++i) {
      const glm::vec3 n = unpack_normal(host_normals[i]);
      const float n_sq = glm::dot(n, n);
      if (n_sq >= 0.25f) {
        const glm::vec3 to_eye = eye - host_positions[i];
        const float along = glm::dot(n, to_eye), bound = keep_from_sq * n_sq * glm::dot(to_eye, to_eye);
        const bool keep = keep_from <= 0.0f ? (along >= 0.0f || along * along <= bound)
                                            : (along >= 0.0f && along * along >= bound);
        if (!keep) continue;
      }
      visible_scratch.push_back(static_cast<std::uint32_t>(i));
      if (!list_tiles) continue;
      const glm::vec3 p = rotation * host_positions[i] + glm::vec3(view[3]);
      if (!(-p.z > near_m)) continue;  // clipped by the near plane: draws nothing
      // GL window position (gl_projection): x = u + 0.5, y = height − (v + 0.5).
      const float x = fx * p.x / -p.z + cx + 0.5f, y = static_cast<float>(height) - (fy * p.y / p.z + cy + 0.5f);
      mark_tiles(x - reach_px, x + reach_px, y - reach_px, y + reach_px, group_px, groups_x, groups_y);
    }
    if (!visible_scratch.empty())
      glNamedBufferSubData(visible_points.id(), 0, static_cast<GLsizeiptr>(visible_scratch.size() * sizeof(std::uint32_t)),
                           visible_scratch.data());
    if (list_tiles) {
      resolve_tile_scratch.clear();
      for (int ty = 0; ty < groups_y; ++ty)
        for (int tx = 0; tx < groups_x; ++tx)
          if (resolve_tile_marks[static_cast<std::size_t>(ty) * static_cast<std::size_t>(groups_x) + static_cast<std::size_t>(tx)])
            resolve_tile_scratch.push_back(static_cast<std::uint32_t>(tx) | (static_cast<std::uint32_t>(ty) << 16));
      if (!resolve_tile_scratch.empty())
        glNamedBufferSubData(resolve_tile_list.id(), 0,
                             static_cast<GLsizeiptr>(resolve_tile_scratch.size() * sizeof(std::uint32_t)),
                             resolve_tile_scratch.data());
      resolve_tiles_listed = true;
    }
    return static_cast<GLsizei>(visible_scratch.size());
  }

  // Marks in resolve_tile_marks the tiles of group_px pixels that the window
  // box [x_lo, x_hi] × [y_lo, y_hi] (GL pixels) overlaps, within the image.
  void mark_tiles(float x_lo, float x_hi, float y_lo, float y_hi, int group_px, int groups_x, int groups_y) {
    const float g = static_cast<float>(group_px);
    // Clamped as floats first: a point far outside the view must not overflow int.
    const int tx0 = static_cast<int>(std::floor(std::clamp(x_lo / g, 0.0f, static_cast<float>(groups_x))));
    const int tx1 = static_cast<int>(std::floor(std::clamp(x_hi / g, -1.0f, static_cast<float>(groups_x - 1))));
    const int ty0 = static_cast<int>(std::floor(std::clamp(y_lo / g, 0.0f, static_cast<float>(groups_y))));
    const int ty1 = static_cast<int>(std::floor(std::clamp(y_hi / g, -1.0f, static_cast<float>(groups_y - 1))));
    for (int ty = ty0; ty <= ty1; ++ty)
      for (int tx = tx0; tx <= tx1; ++tx)
        resolve_tile_marks[static_cast<std::size_t>(ty) * static_cast<std::size_t>(groups_x) + static_cast<std::size_t>(tx)] = 1;
  }

  // The shaders' u_cull_below_cos: a surfel whose normal has a lower cosine
  // with the direction to the eye is dropped; −2 (below any cosine) = none.
  float cull_below_cos() const {
    return config.culling.back_facing ? -config.culling.back_facing_margin_cos : -2.0f;
  }

  void draw_compute(const PinholeCamera& camera) {
    // Keys start at "infinitely far, no sample"; sums, tile flags and the
    // disk list at 0; Σw at 0 where the gather writes nothing.
    const GLuint all_ones = 0xFFFFFFFFu;
    const GLint zero = 0;
    const GLfloat zero4[4] = {0, 0, 0, 0};
    glClearNamedBufferData(keys.id(), GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &all_ones);
    glClearNamedBufferData(accumulation.id(), GL_R32I, GL_RED_INTEGER, GL_INT, &zero);
    glClearNamedBufferData(tile_flags.id(), GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &zero);
    glNamedBufferSubData(disk_list.id(), 0, sizeof(kDiskListHeader), kDiskListHeader);
    glClearTexImage(color_weight.id(), 0, GL_RGBA, GL_FLOAT, zero4);
    end_pass("clear");
    for (GLuint b : {kPositions, kNormals, kColors, kRadii}) {
      const GLuint id = b == kPositions ? positions.id() : b == kNormals ? normals.id() : b == kColors ? colors.id() : radii_buffer.id();
      glBindBufferBase(GL_SHADER_STORAGE_BUFFER, b, id);
    }
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kKeys, keys.id());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kAccumulation, accumulation.id());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kTileFlags, tile_flags.id());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kDiskList, disk_list.id());

    // Depth range of the cloud's bounding sphere in this view, for 32-bit keys.
    const glm::dvec3 centre = camera.to_camera(glm::dvec3(bound_center));
    const float near_m = config.output.near_m;
    const float z_lo = std::max(near_m, static_cast<float>(centre.z) - bound_radius);
    const float z_hi = std::max(z_lo + 1e-3f, static_cast<float>(centre.z) + bound_radius);
    const glm::mat4 m = world_to_camera(camera);
    const glm::vec4 intrinsics(camera.fx, camera.fy, camera.cx, camera.cy);
    for (const gl::Program* program : {&compute_visibility, &compute_blend, &compute_gather}) {
      const GLuint id = program->id();
      glProgramUniformMatrix4fv(id, loc::kWorldToCamera, 1, GL_FALSE, glm::value_ptr(m));
      glProgramUniform4fv(id, loc::kIntrinsics, 1, glm::value_ptr(intrinsics));
      glProgramUniform2i(id, loc::kSizePx, width, height);
      glProgramUniform1f(id, loc::kComputeDepthOffset, config.splat.depth_offset_m);
      glProgramUniform2f(id, loc::kDepthRange, z_lo, z_hi);
      glProgramUniform1f(id, loc::kNear, near_m);
      glProgramUniform1f(id, loc::kPointSplatMax, config.compute.point_splat_max_px);
      glProgramUniform1i(id, loc::kTilesX, tiles_x);
      glProgramUniform1ui(id, loc::kPointTileFlags, static_cast<GLuint>(tiles_x * tiles_y));
      if (!keys64) glProgramUniform1ui(id, loc::kIndexBits, index_bits);
      if (program != &compute_gather) {
        glProgramUniform1f(id, loc::kComputeCullBelowCos, cull_below_cos());
        glProgramUniform1ui(id, loc::kCount, static_cast<GLuint>(count));
        glProgramUniform1i(id, loc::kFootprintMax, config.compute.footprint_max_px);
      }
    }
    const GLuint groups = static_cast<GLuint>((count + kComputeGroup - 1) / kComputeGroup);
    glUseProgram(compute_visibility.id());
    glDispatchCompute(groups, 1, 1);
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_COMMAND_BARRIER_BIT);
    end_pass("visibility");
    // Only the disk surfels, listed by the visibility pass (none for dense clouds).
    glUseProgram(compute_blend.id());
    glBindBuffer(GL_DISPATCH_INDIRECT_BUFFER, disk_list.id());
    glDispatchComputeIndirect(0);
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
    end_pass("blend");

    glUseProgram(compute_gather.id());
    glBindImageTexture(0, color_weight.id(), 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA32F);
    glBindImageTexture(1, normal_depth_weight.id(), 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA32F);
    glBindImageTexture(2, visible_index.id(), 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_R32UI);
    glDispatchCompute(static_cast<GLuint>(tiles_x), static_cast<GLuint>(tiles_y), 1);
    glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT | GL_TEXTURE_UPDATE_BARRIER_BIT);
    end_pass("gather");
  }

  // Resolve tiles [x0, x1) × [y0, y1), GL rows from the bottom.
  struct TileRange {
    int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  };

  // The tiles that can hold a covered or filled pixel: those the projection
  // of the disk box reaches, grown by `margin_px` (a point sprite's half
  // edge, rasterisation rounding). Filled pixels lie between covered ones,
  // so nothing outside is written by the resolve (it is background, which
  // the clear already wrote). Every tile when a corner of the box is not in
  // front of the near plane (its projection would not bound the cloud).
  TileRange resolve_tiles(const PinholeCamera& camera, double margin_px) const {
    const TileRange all{0, 0, tiles_x, tiles_y};
    double u_lo = 1e300, u_hi = -1e300, v_lo = 1e300, v_hi = -1e300;
    for (int corner = 0; corner < 8; ++corner) {
      const glm::dvec3 world((corner & 1) ? disk_box_max.x : disk_box_min.x, (corner & 2) ? disk_box_max.y : disk_box_min.y,
                             (corner & 4) ? disk_box_max.z : disk_box_min.z);
      const glm::dvec3 c = camera.to_camera(world);
      if (!(c.z > static_cast<double>(config.output.near_m))) return all;
      const double u = camera.fx * c.x / c.z + camera.cx, v = camera.fy * c.y / c.z + camera.cy;
      u_lo = std::min(u_lo, u), u_hi = std::max(u_hi, u), v_lo = std::min(v_lo, v), v_hi = std::max(v_hi, v);
    }
    // OpenCV rows count from the top, GL rows (the resolve's) from the bottom.
    const double x_lo = u_lo - margin_px, x_hi = u_hi + margin_px;
    const double y_lo = (height - 1) - v_hi - margin_px, y_hi = (height - 1) - v_lo + margin_px;
    auto tile = [](double px, int tiles) {
      return static_cast<int>(std::clamp(std::floor(px / kTilePx), -1.0, static_cast<double>(tiles)));
    };
    TileRange r{std::max(0, tile(x_lo, tiles_x)), std::max(0, tile(y_lo, tiles_y)),
                std::min(tiles_x, tile(x_hi, tiles_x) + 1), std::min(tiles_y, tile(y_hi, tiles_y) + 1)};
    if (r.x1 <= r.x0 || r.y1 <= r.y0) return TileRange{};
    return r;
  }

  // Sets the resolve's uniforms on program `id` (the main and the fill pass share them).
  void set_resolve_uniforms(GLuint id, const PinholeCamera& camera, bool depth_index) const {
    const auto& shading = config.shading;
    const glm::vec3 light = glm::normalize(shading.light_direction_cam);
    glProgramUniform1i(id, loc::kMaxHole, config.hole_fill.max_hole_px);
    glProgramUniform1f(id, loc::kHoleDepthTolerance, config.hole_fill.depth_tolerance_m);
    glProgramUniform3fv(id, loc::kLight, 1, glm::value_ptr(light));
    glProgramUniform4f(id, loc::kPhong, shading.ambient, shading.diffuse, shading.specular, shading.shininess);
    glProgramUniform4f(id, loc::kResolveIntrinsics, static_cast<float>(camera.fx), static_cast<float>(camera.fy),
                       static_cast<float>(camera.cx), static_cast<float>(camera.cy));
    glProgramUniform1i(id, loc::kHeight, height);
    glProgramUniform1i(id, loc::kCoverageLevel, coverage_level);
    glProgramUniform1i(id, loc::kWriteDepthIndex, depth_index ? 1 : 0);
  }

  void draw_resolve(const PinholeCamera& camera, SplatMethod method, ReadBack outputs) {
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
    const bool unit_weights = method == SplatMethod::kPoints && halo_walk;
    const GLuint id = unit_weights ? resolve_points.id() : resolve.id();
    const bool depth_index = outputs == ReadBack::kColorDepthIndex;
    set_resolve_uniforms(id, camera, depth_index);
    // The resolve writes covered and filled pixels only; the rest is this.
    const glm::vec4 background(srgb_unit(config.output.clear_color_rgb), 0.0f);
    const GLfloat zero = 0.0f;
    const GLuint no_sample = RenderImages::kNoSample;
    glClearTexImage(out_color.id(), 0, GL_RGBA, GL_FLOAT, glm::value_ptr(background));
    if (depth_index) {
      glClearTexImage(out_depth.id(), 0, GL_RED, GL_FLOAT, &zero);
      glClearTexImage(out_index.id(), 0, GL_RED_INTEGER, GL_UNSIGNED_INT, &no_sample);
    }
    if (halo_walk) glNamedBufferSubData(fill_list.id(), 0, sizeof(kFillListHeader), kFillListHeader);
    end_pass("clear");
    if (config.hole_fill.max_hole_px > 0 && coverage_level > 0 && !unit_weights) glGenerateTextureMipmap(color_weight.id());
    end_pass("mipmaps");
    glUseProgram(id);
    glBindTextureUnit(0, color_weight.id());
    glBindTextureUnit(1, normal_depth_weight.id());
    glBindTextureUnit(2, visible_index.id());
    glBindImageTexture(0, out_color.id(), 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_RGBA8);
    glBindImageTexture(1, out_depth.id(), 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_R32F);
    glBindImageTexture(2, out_index.id(), 0, GL_FALSE, 0, GL_WRITE_ONLY, GL_R32UI);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kResolveTiles, resolve_tile_list.id());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kFillList, fill_list.id());
    // Most of a small view is background that the clears above already
    // wrote, and on llvmpipe every dispatched pixel pays for every branch of
    // the shader: only the tiles the cloud can reach are dispatched. Those
    // its points reach where cull_points listed them (at 320×240 a face
    // then leaves out 40 % of the tiles of its projected box), else the
    // tiles of that box (a face leaves out ~60 % of the view's).
    if (unit_weights && resolve_tiles_listed) {
      glProgramUniform1i(id, loc::kTileList, 1);
      if (!resolve_tile_scratch.empty()) glDispatchCompute(static_cast<GLuint>(resolve_tile_scratch.size()), 1, 1);
    } else {
      glProgramUniform1i(id, loc::kTileList, 0);
      const double sprite_half_px = method == SplatMethod::kPoints ? 0.5 * config.points.point_size_px : 0.0;
      TileRange tiles = resolve_tiles(camera, sprite_half_px + 2.0);
      int group_px = kTilePx;
      if (unit_weights) {  // resolve.comp TILE_PX: 16-px work groups, each two 8-px tiles per axis
        group_px = 2 * kTilePx;
        tiles = TileRange{tiles.x0 / 2, tiles.y0 / 2, (tiles.x1 + 1) / 2, (tiles.y1 + 1) / 2};
      }
      glProgramUniform2i(id, loc::kTileOrigin, tiles.x0 * group_px, tiles.y0 * group_px);
      if (tiles.x1 > tiles.x0 && tiles.y1 > tiles.y0)
        glDispatchCompute(static_cast<GLuint>(tiles.x1 - tiles.x0), static_cast<GLuint>(tiles.y1 - tiles.y0), 1);
    }
    if (!halo_walk) {
      glMemoryBarrier(GL_TEXTURE_UPDATE_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT | GL_TEXTURE_FETCH_BARRIER_BIT);
      end_pass("resolve");
      return;
    }
    // The hole pixels the walks listed: one invocation each, as many work
    // groups as the main pass counted into the list's header.
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_COMMAND_BARRIER_BIT | GL_SHADER_IMAGE_ACCESS_BARRIER_BIT);
    end_pass("resolve");
    set_resolve_uniforms(resolve_fill.id(), camera, depth_index);
    glUseProgram(resolve_fill.id());
    glBindBuffer(GL_DISPATCH_INDIRECT_BUFFER, fill_list.id());
    glDispatchComputeIndirect(0);
    glMemoryBarrier(GL_TEXTURE_UPDATE_BARRIER_BIT | GL_FRAMEBUFFER_BARRIER_BIT | GL_TEXTURE_FETCH_BARRIER_BIT);
    end_pass("fill");
  }

  // Host-side arrays of points [first, first + n) in upload layout.
  void upload_range(const Surfels& cloud, std::size_t first, std::size_t n) {
    const glm::u8vec3 missing = to_u8(config.output.missing_color_rgb);
    std::vector<std::uint32_t> packed_normals(n), packed_colors(n);
    for (std::size_t i = 0; i < n; ++i) {
      packed_normals[i] = cloud.has_normals() ? pack_normal(cloud.normals[first + i]) : 0u;
      packed_colors[i] = pack_color(cloud.has_colors() ? cloud.colors[first + i] : missing);
    }
    const auto offset = [&](std::size_t bytes) { return static_cast<GLintptr>(first * bytes); };
    const auto size = [&](std::size_t bytes) { return static_cast<GLsizeiptr>(n * bytes); };
    if (config.culling.back_facing) {  // for cull_points
      std::copy_n(cloud.positions.begin() + static_cast<std::ptrdiff_t>(first), n,
                  host_positions.begin() + static_cast<std::ptrdiff_t>(first));
      std::copy_n(packed_normals.begin(), n, host_normals.begin() + static_cast<std::ptrdiff_t>(first));
    }
    glNamedBufferSubData(positions.id(), offset(sizeof(glm::vec3)), size(sizeof(glm::vec3)), &cloud.positions[first]);
    glNamedBufferSubData(normals.id(), offset(4), size(4), packed_normals.data());
    glNamedBufferSubData(colors.id(), offset(4), size(4), packed_colors.data());
    glNamedBufferSubData(radii_buffer.id(), offset(4), size(4), &radii[first]);
    gl::check(fmt::format("uploading surfels [{}, {})", first, first + n));
  }

  void update_bounds(const Surfels& cloud) {
    const Bounds b = bounds_of(cloud.positions);
    bound_center = b.center();
    float r = 0.0f;
    for (std::size_t i = 0; i < cloud.size(); ++i)
      r = std::max(r, glm::length(cloud.positions[i] - bound_center) + radii[i]);
    bound_radius = r;
    const float grow = radii.empty() ? 0.0f : *std::max_element(radii.begin(), radii.end());
    disk_box_min = b.min - glm::vec3(grow);
    disk_box_max = b.max + glm::vec3(grow);
  }
};

SplatRenderer::SplatRenderer(const RenderConfig& config, const GlInfo& gl) : impl_(std::make_unique<Impl>()) {
  impl_->config = config;
  const bool has64 = gl.shader_int64 && gl.shader_atomic_int64;
  switch (config.compute.atomics) {
    case AtomicWidth::kAuto: impl_->keys64 = has64; break;
    case AtomicWidth::k32: impl_->keys64 = false; break;
    case AtomicWidth::k64:
      if (!has64)
        fail(ErrorCode::kConfig,
             "render.compute.atomics: 64 requested but '{}' lacks GL_ARB_gpu_shader_int64 + "
             "GL_NV_shader_atomic_int64 (use auto or 32)",
             gl.gl_renderer);
      impl_->keys64 = true;
      break;
  }
  impl_->build_programs();
  impl_->build_vertex_arrays();
}

SplatRenderer::~SplatRenderer() = default;

void SplatRenderer::upload(const Surfels& cloud) {
  cloud.validate();
  if (cloud.empty()) precondition_failed("SplatRenderer::upload: the cloud is empty");
  Impl& s = *impl_;
  const std::size_t n = cloud.size();
  const GLuint bits = std::max<GLuint>(1, static_cast<GLuint>(std::bit_width(n - 1)));
  if (!s.keys64 && bits > 24)
    fail(ErrorCode::kInput,
         "SplatRenderer: {} surfels need {} index bits; 32-bit depth+index keys keep at most 24 (16.7M surfels)", n,
         bits);
  s.index_bits = bits;
  if (cloud.has_radii()) {
    s.radii = cloud.radii;
  } else if (n >= 2) {
    s.radii = splat_radii(cloud.positions, s.config.radius);
  } else {
    s.radii.assign(1, s.config.radius.r0_m > 0.0f ? s.config.radius.r0_m * s.config.radius.h_g : 1e-3f);
  }
  s.positions = gl::make_buffer(static_cast<GLsizeiptr>(n * sizeof(glm::vec3)), nullptr);
  s.normals = gl::make_buffer(static_cast<GLsizeiptr>(n * 4), nullptr);
  s.colors = gl::make_buffer(static_cast<GLsizeiptr>(n * 4), nullptr);
  s.radii_buffer = gl::make_buffer(static_cast<GLsizeiptr>(n * 4), nullptr);
  s.disk_list = gl::make_buffer(static_cast<GLsizeiptr>(sizeof(kDiskListHeader) + n * 4), nullptr);
  if (s.config.culling.back_facing) {
    s.visible_points = gl::make_buffer(static_cast<GLsizeiptr>(n * 4), nullptr);
    glVertexArrayElementBuffer(s.points_vao.id(), s.visible_points.id());
    s.host_positions.resize(n);
    s.host_normals.resize(n);
  }
  s.count = n;
  s.upload_range(cloud, 0, n);
  s.bind_buffers_to_vertex_arrays();
  s.update_bounds(cloud);
  s.rendered = false;
}

void SplatRenderer::update(const Surfels& cloud, std::size_t first, std::size_t count) {
  Impl& s = *impl_;
  cloud.validate();
  if (cloud.size() != s.count)
    precondition_failed("SplatRenderer::update: cloud has {} points, {} were uploaded", cloud.size(), s.count);
  if (first > s.count || count > s.count - first)
    precondition_failed("SplatRenderer::update: range [{}, {}) exceeds {} points", first, first + count, s.count);
  if (count == 0) return;
  if (cloud.has_radii()) {
    std::copy_n(cloud.radii.begin() + static_cast<std::ptrdiff_t>(first), count,
                s.radii.begin() + static_cast<std::ptrdiff_t>(first));
  } else if (cloud.size() >= 2) {
    const std::vector<float> all = splat_radii(cloud.positions, s.config.radius);
    std::copy_n(all.begin() + static_cast<std::ptrdiff_t>(first), count,
                s.radii.begin() + static_cast<std::ptrdiff_t>(first));
  }
  s.upload_range(cloud, first, count);
  s.update_bounds(cloud);
}

std::size_t SplatRenderer::size() const noexcept { return impl_->count; }
const std::vector<float>& SplatRenderer::radii() const noexcept { return impl_->radii; }
bool SplatRenderer::uses_64bit_keys() const noexcept { return impl_->keys64; }
std::size_t SplatRenderer::gpu_bytes_per_surfel() const noexcept {
  return sizeof(glm::vec3) + 4 + 4 + 4 + 4;  // + the compute path's disk list entry
}

std::size_t SplatRenderer::gpu_bytes_per_pixel(SplatMethod method) const noexcept {
  // depth 4 + index 4 + colour·w 16 + normal·w,depth·w 16 + resolved colour 4, depth 4, index 4,
  // + the resolve's fill list entry 12.
  const std::size_t targets = 4 + 4 + 16 + 16 + 4 + 4 + 4 + kFillEntryWords * 4;
  if (method != SplatMethod::kCompute) return targets;
  // + keys + fixed-point sums (+ mipmaps of Σ colour·w, ~16/3 bytes, and 2 × 4 bytes per 8×8 tile)
  return targets + (impl_->keys64 ? 8 : 4) + kAccumulationInts * 4;
}

void SplatRenderer::render(const PinholeCamera& camera, SplatMethod method, ReadBack outputs) {
  Impl& s = *impl_;
  if (s.count == 0) precondition_failed("SplatRenderer::render: nothing uploaded");
  if (camera.width < 1 || camera.height < 1)
    precondition_failed("SplatRenderer::render: camera size {}x{} must be positive", camera.width, camera.height);
  if (camera.width != s.width || camera.height != s.height) s.make_targets(camera.width, camera.height);
  s.begin_passes();
  switch (method) {
    case SplatMethod::kSplat: s.draw_splats(camera); break;
    case SplatMethod::kPoints: s.draw_points(camera); break;
    case SplatMethod::kCompute: s.draw_compute(camera); break;
  }
  s.draw_resolve(camera, method, outputs);
  gl::debug_check(fmt::format("rendering {} surfels with method '{}'", s.count, to_string(method)));
  s.rendered = true;
  s.rendered_outputs = outputs;
}

RenderImages SplatRenderer::read_images(ReadBack what) const {
  const Impl& s = *impl_;
  if (!s.rendered) precondition_failed("SplatRenderer::read_images: nothing rendered yet");
  if (what == ReadBack::kColorDepthIndex && s.rendered_outputs == ReadBack::kColor)
    precondition_failed("SplatRenderer::read_images: depth and index asked for, the last render made colour only");
  RenderImages images;
  images.width = s.width;
  images.height = s.height;
  const std::size_t pixels = static_cast<std::size_t>(s.width) * static_cast<std::size_t>(s.height);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  // GL rows count from the bottom; images count from the top.
  auto flip = [&](auto& v) {
    for (int y = 0; y < s.height / 2; ++y)
      std::swap_ranges(v.begin() + static_cast<std::ptrdiff_t>(y) * s.width,
                       v.begin() + static_cast<std::ptrdiff_t>(y + 1) * s.width,
                       v.begin() + static_cast<std::ptrdiff_t>(s.height - 1 - y) * s.width);
  };
  images.color.resize(pixels);
  glGetTextureImage(s.out_color.id(), 0, GL_RGBA, GL_UNSIGNED_BYTE, static_cast<GLsizei>(pixels * 4),
                    images.color.data());
  flip(images.color);
  if (what == ReadBack::kColorDepthIndex) {
    images.depth.resize(pixels);
    glGetTextureImage(s.out_depth.id(), 0, GL_RED, GL_FLOAT, static_cast<GLsizei>(pixels * 4), images.depth.data());
    flip(images.depth);
    images.index.resize(pixels);
    glGetTextureImage(s.out_index.id(), 0, GL_RED_INTEGER, GL_UNSIGNED_INT, static_cast<GLsizei>(pixels * 4),
                      images.index.data());
    flip(images.index);
  }
  gl::check("reading back the rendered images");
  return images;
}

void SplatRenderer::blit_to_window(int width, int height) const {
  const Impl& s = *impl_;
  if (!s.rendered) return;
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
  glNamedFramebufferReadBuffer(s.fbo_resolve.id(), GL_COLOR_ATTACHMENT0);
  glBlitNamedFramebuffer(s.fbo_resolve.id(), 0, 0, 0, s.width, s.height, 0, 0, width, height, GL_COLOR_BUFFER_BIT,
                         GL_NEAREST);
  gl::debug_check("blitting the colour image into the window");
}

void SplatRenderer::finish() const { glFinish(); }

void SplatRenderer::set_pass_timing(PassTiming timing) noexcept { impl_->pass_timing = timing; }
const std::vector<PassTime>& SplatRenderer::last_pass_times() const noexcept { return impl_->pass_times; }

}  // namespace facestream
