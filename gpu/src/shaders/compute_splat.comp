// Compute-shader splatting after Schütz, Kerbl, Wimmer, "Rendering Point
// Clouds with Compute Shaders and Vertex Order Optimization" (EGSR 2021),
// extended from one-pixel points to the same normal-oriented disks as the
// raster path. Each invocation takes one surfel.
//
// Two kinds of surfel, by projected radius rho (pixels):
//  * point surfels (rho ≤ u_point_splat_max_px, the common case for dense
//    clouds): as in Schütz et al., one atomicMin of (depth, index) at the
//    pixel nearest the centre, nothing else. Their disks are blended later by
//    compute_gather.comp, which evaluates, at every pixel, the disks of the
//    visible surfels of its 3×3 neighbourhood: a gather without atomics.
//  * disk surfels (larger): the footprint loop of the pixel rays that can
//    meet the disk, in two passes:
//      PASS_VISIBILITY: atomicMin of (depth, index) per pixel, so the nearest
//                       disk wins and its index is known without a second
//                       buffer; the surfel is appended to the disk list;
//      PASS_BLEND:      run over the disk list only (indirect dispatch):
//                       adds colour·w, w and normal·w in fixed point to the
//                       pixel when the disk is within ε of the winning depth.
//                       (Taking the winning surfel's normal instead saves
//                       three of the seven atomics but shows the per-surfel
//                       normal noise of the scan as mottled skin.)
// PASS_VISIBILITY also flags the 8×8 tiles a surfel can reach, so the gather
// skips empty tiles, and runs its 3×3 point-surfel taps only where a point
// surfel is in reach: disk surfels flag their footprint's tiles, point
// surfels (in a second array) the tiles of their pixel's 3×3 window.
//
// Packing: with 64-bit atomics (GL_NV_shader_atomic_int64) the key is
// floatBitsToUint(depth) << 32 | index, exact. Without them (llvmpipe) it is
// 32 bits: the depth quantised over the cloud's depth range in this view in
// the high 32 - index_bits bits, the index in the low index_bits bits.

layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Positions { float positions[]; };  // x y z per surfel, world
layout(std430, binding = 1) readonly buffer Normals { uint normals[]; };       // 2_10_10_10 snorm
layout(std430, binding = 2) readonly buffer Colors { uint colors[]; };         // RGBA8 sRGB
layout(std430, binding = 3) readonly buffer Radii { float radii[]; };          // metres
#if PACK64
layout(std430, binding = 4) buffer DepthIndex { uint64_t depth_index[]; };
#else
layout(std430, binding = 4) buffer DepthIndex { uint depth_index[]; };
#endif
// Per pixel 8 ints: Σ r·w, Σ g·w, Σ b·w (linear, ×1023), Σ w (×255),
// Σ nx·w, Σ ny·w, Σ nz·w (×511), unused. Disk surfels only.
layout(std430, binding = 5) buffer Accumulation { int accumulation[]; };
// Per 8×8 tile, 1 if a disk surfel's footprint reaches it, else 0; then per
// tile, 1 if a point surfel's 3×3 gather window reaches it, else 0.
layout(std430, binding = 6) buffer TileFlags { uint tile_flags[]; };
// The disk list: glDispatchComputeIndirect arguments (groups of 128 disks),
// the number of disks, then their surfel indices.
layout(std430, binding = 7) buffer DiskList {
  uint disk_groups_x, disk_groups_y, disk_groups_z;
  uint disk_count;
  uint disks[];
};

layout(location = 0) uniform mat4 u_world_to_camera;  // OpenCV [R | t]
layout(location = 1) uniform vec4 u_intrinsics;       // fx, fy, cx, cy (pixels)
layout(location = 2) uniform ivec2 u_size_px;
layout(location = 3) uniform uint u_count;
layout(location = 4) uniform float u_depth_offset_m;   // ε: blending tolerance behind the front disk
layout(location = 5) uniform int u_footprint_max_px;   // largest footprint radius looped over
layout(location = 6) uniform vec2 u_depth_range_m;     // 32-bit packing: depth quantised over [near, far]
layout(location = 7) uniform float u_near_m;
layout(location = 9) uniform float u_point_splat_max_px;  // point surfels: projected radius up to this
layout(location = 10) uniform int u_tiles_x;              // 8×8 tiles per image row
layout(location = 11) uniform uint u_point_tile_flags;    // index of the first point-surfel tile flag
layout(location = 12) uniform float u_cull_below_cos;     // render.culling: normal·to-eye below this is dropped; −2 = none

#if !PACK64
layout(location = 8) uniform uint u_index_bits;  // ceil(log2(surfel count)), ≤ 24
float depth_levels() { return float((1u << (32u - u_index_bits)) - 1u); }
uint pack_key(float depth, uint index) {
  float t = clamp((depth - u_depth_range_m.x) / (u_depth_range_m.y - u_depth_range_m.x), 0.0, 1.0);
  return (uint(t * depth_levels() + 0.5) << u_index_bits) | index;
}
float key_depth(uint key) {
  return u_depth_range_m.x + float(key >> u_index_bits) / depth_levels() * (u_depth_range_m.y - u_depth_range_m.x);
}
// One quantisation step: depths closer than this may share a key.
float key_quantum() { return (u_depth_range_m.y - u_depth_range_m.x) / depth_levels(); }
#else
uint64_t pack_key(float depth, uint index) { return (uint64_t(floatBitsToUint(depth)) << 32) | uint64_t(index); }
float key_depth(uint64_t key) { return uintBitsToFloat(uint(key >> 32)); }
float key_quantum() { return 0.0; }
#endif

// Flags the tiles of pixel box [lo, hi] (clamped to the image) in the disk
// (point_surfel false) or the point-surfel flags.
void flag_tiles(ivec2 lo, ivec2 hi, bool point_surfel) {
  uint offset = point_surfel ? u_point_tile_flags : 0u;
  ivec2 t_lo = max(lo, ivec2(0)) >> 3, t_hi = min(hi, u_size_px - 1) >> 3;
  for (int ty = t_lo.y; ty <= t_hi.y; ++ty)
    for (int tx = t_lo.x; tx <= t_hi.x; ++tx) {
      uint t = offset + uint(ty * u_tiles_x + tx);
      if (tile_flags[t] == 0u) tile_flags[t] = 1u;  // benign race: every writer writes 1
    }
}

void main() {
#if PASS_BLEND
  if (gl_GlobalInvocationID.x >= disk_count) return;
  uint i = disks[gl_GlobalInvocationID.x];
#else
  uint i = gl_GlobalInvocationID.x;
  if (i >= u_count) return;
#endif
  vec3 p = (u_world_to_camera * vec4(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2], 1.0)).xyz;
  if (p.z <= u_near_m) return;
  vec3 n = mat3(u_world_to_camera) * unpack_snorm_10_10_10(normals[i]);
  n = dot(n, n) < 0.25 ? -normalize(p) : normalize(n);
  if (dot(n, -normalize(p)) < u_cull_below_cos) return;
  float radius = radii[i];
  vec2 fxy = u_intrinsics.xy, cxy = u_intrinsics.zw;
  vec2 centre = fxy * p.xy / p.z + cxy;  // OpenCV pixel (pixel centres at integers)
  ivec2 nearest = ivec2(floor(centre + 0.5));
  // Projected radius: pixels whose centres can lie on the disk (bounding sphere).
  float rho = radius * max(fxy.x, fxy.y) / max(p.z - radius, u_near_m);

#if PASS_VISIBILITY
  if (rho <= u_point_splat_max_px) {
    if (any(lessThan(nearest, ivec2(-1))) || any(greaterThan(nearest, u_size_px))) return;
    flag_tiles(nearest - 1, nearest + 1, true);
    if (any(lessThan(nearest, ivec2(0))) || any(greaterThanEqual(nearest, u_size_px))) return;
    atomicMin(depth_index[uint(nearest.y * u_size_px.x + nearest.x)], pack_key(p.z, i));
    return;
  }
#endif

  if (dot(n, p) > 0.0) n = -n;  // towards the camera

  rho = min(rho, float(u_footprint_max_px));
  ivec2 lo = max(ivec2(ceil(centre - rho)), ivec2(0));
  ivec2 hi = min(ivec2(floor(centre + rho)), u_size_px - 1);
  if (any(lessThan(nearest, ivec2(0))) || any(greaterThanEqual(nearest, u_size_px))) {
    if (any(greaterThan(lo, hi))) return;
  } else {
    // The nearest pixel always takes part, so a disk smaller than a pixel
    // still lands (Schütz et al.'s one-pixel points).
    lo = min(lo, nearest);
    hi = max(hi, nearest);
  }
#if PASS_VISIBILITY
  flag_tiles(lo, hi, false);
  uint slot = atomicAdd(disk_count, 1u);
  disks[slot] = i;
  if ((slot & 127u) == 0u) atomicAdd(disk_groups_x, 1u);  // one more group of 128 for PASS_BLEND
#endif
  float n_dot_p = dot(n, p);
  float inv_r2 = 1.0 / max(radius * radius, 1e-20);
#if PASS_BLEND
  vec3 color = srgb_to_linear(unpackUnorm4x8(colors[i]).rgb);
  ivec3 color_q = ivec3(color * 1023.0 + 0.5);
  ivec3 normal_q = ivec3(round(vec3(n.x, n.y, n.z) * 511.0));
#endif
  for (int y = lo.y; y <= hi.y; ++y) {
    for (int x = lo.x; x <= hi.x; ++x) {
      vec3 ray = vec3((vec2(x, y) - cxy) / fxy, 1.0);
      float denom = dot(n, ray);
      bool is_nearest = x == nearest.x && y == nearest.y;
      float depth = p.z, r2 = 1.0;
      if (abs(denom) > 1e-6) {
        depth = n_dot_p / denom;  // the ray meets the disk plane at depth·ray
        vec3 d = depth * ray - p;
        r2 = dot(d, d) * inv_r2;
      }
      if (r2 > 1.0 || depth <= u_near_m) {
        if (!is_nearest) continue;
        depth = p.z;
        r2 = 1.0;
      }
      uint pixel = uint(y * u_size_px.x + x);
#if PASS_VISIBILITY
      atomicMin(depth_index[pixel], pack_key(depth, i));
#else
      float front = key_depth(depth_index[pixel]);
      if (depth > front + u_depth_offset_m + key_quantum()) continue;
      int w = max(int(splat_kernel(r2) * 255.0 + 0.5), is_nearest ? 1 : 0);
      if (w == 0) continue;
      uint base = 8u * pixel;
      atomicAdd(accumulation[base + 0u], color_q.r * w);
      atomicAdd(accumulation[base + 1u], color_q.g * w);
      atomicAdd(accumulation[base + 2u], color_q.b * w);
      atomicAdd(accumulation[base + 3u], w);
      atomicAdd(accumulation[base + 4u], normal_q.x * w);
      atomicAdd(accumulation[base + 5u], normal_q.y * w);
      atomicAdd(accumulation[base + 6u], normal_q.z * w);
#endif
    }
  }
}
