// Compute path, last step: the per-pixel blend. Writes the float targets the
// shared resolve reads (same layout as the raster attribute pass), flipping
// rows from OpenCV's top-down order to GL's bottom-up textures.
//
// At each pixel p it combines
//  * the fixed-point sums that disk surfels scattered (compute_splat.comp
//    PASS_BLEND), and
//  * the point surfels that are visible somewhere in the 3×3 neighbourhood
//    of p (the winners of those pixels' keys): each one's disk is
//    intersected with p's pixel ray exactly as a scatter would, so a disk
//    that reaches p counts with its kernel weight there, and p is covered
//    even if no surfel centre fell into it (one-pixel points of a cloud with
//    about one surfel per pixel leave many pixels without a centre).
// The front surface at p is the nearest of its own key and those disks;
// everything within ε of it blends, and the index image names the surfel
// of the front-most disk. Gathering the point surfels' disks from the visible
// neighbours, rather than scattering each one over its footprint, is what
// keeps dense clouds cheap: one atomicMin per point surfel and no atomics
// here (the per-pixel neighbourhood average of Schütz et al. 2021's
// high-quality shading, with the splat kernel as the filter).
// Tiles no surfel reaches (compute_splat.comp flags the others) are skipped:
// their pixels keep the cleared Σw = 0.
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer Positions { float positions[]; };
layout(std430, binding = 1) readonly buffer Normals { uint normals[]; };
layout(std430, binding = 2) readonly buffer Colors { uint colors[]; };
layout(std430, binding = 3) readonly buffer Radii { float radii[]; };
#if PACK64
layout(std430, binding = 4) readonly buffer DepthIndex { uint64_t depth_index[]; };
const uint64_t NO_KEY = 0xFFFFFFFFFFFFFFFFul;
#else
layout(std430, binding = 4) readonly buffer DepthIndex { uint depth_index[]; };
const uint NO_KEY = 0xFFFFFFFFu;
#endif
layout(std430, binding = 5) readonly buffer Accumulation { int accumulation[]; };
layout(std430, binding = 6) readonly buffer TileFlags { uint tile_flags[]; };

layout(binding = 0, rgba32f) uniform writeonly image2D i_color_weight;
layout(binding = 1, rgba32f) uniform writeonly image2D i_normal_depth_weight;
layout(binding = 2, r32ui) uniform writeonly uimage2D i_index;

layout(location = 0) uniform mat4 u_world_to_camera;
layout(location = 1) uniform vec4 u_intrinsics;  // fx, fy, cx, cy (pixels)
layout(location = 2) uniform ivec2 u_size_px;
layout(location = 4) uniform float u_depth_offset_m;
layout(location = 6) uniform vec2 u_depth_range_m;
layout(location = 7) uniform float u_near_m;
layout(location = 9) uniform float u_point_splat_max_px;
layout(location = 10) uniform int u_tiles_x;
layout(location = 11) uniform uint u_point_tile_flags;  // index of the first point-surfel tile flag

#if !PACK64
layout(location = 8) uniform uint u_index_bits;  // ceil(log2(surfel count)), ≤ 24
float depth_levels() { return float((1u << (32u - u_index_bits)) - 1u); }
float key_depth(uint key) {
  return u_depth_range_m.x + float(key >> u_index_bits) / depth_levels() * (u_depth_range_m.y - u_depth_range_m.x);
}
uint key_index(uint key) { return key & ((1u << u_index_bits) - 1u); }
float key_quantum() { return (u_depth_range_m.y - u_depth_range_m.x) / depth_levels(); }
#else
float key_depth(uint64_t key) { return uintBitsToFloat(uint(key >> 32)); }
uint key_index(uint64_t key) { return uint(key & 0xFFFFFFFFul); }
float key_quantum() { return 0.0; }
#endif

void main() {
  ivec2 uv = ivec2(gl_GlobalInvocationID.xy);
  if (any(greaterThanEqual(uv, u_size_px))) return;
  // Disk flags, then point-surfel flags (compute_splat.comp flag_tiles).
  uint tile = uint((uv.y >> 3) * u_tiles_x + (uv.x >> 3));
  bool point_taps = tile_flags[u_point_tile_flags + tile] != 0u;
  if (!point_taps && tile_flags[tile] == 0u) return;  // nothing reaches this tile
  uint pixel = uint(uv.y * u_size_px.x + uv.x);
  float front = 1e30;
  uint index = NO_SAMPLE;
  float key_front = 1e30;
#if PACK64
  uint64_t own_key = depth_index[pixel];
#else
  uint own_key = depth_index[pixel];
#endif
  if (own_key != NO_KEY) {
    key_front = key_depth(own_key);
    front = key_front;
    index = key_index(own_key);
  }

  // Point surfels visible in the 3×3 neighbourhood, each once, with the
  // depth and kernel weight of its disk at this pixel. Loops have constant
  // trip counts and arrays constant indices, so after unrolling they live
  // in registers (llvmpipe spills dynamically indexed arrays to memory: the
  // first version, with a variable candidate count, was ~1.7× slower). A
  // variant that loaded each 8×8 tile's 10×10 apron of winners into shared
  // memory once (behind a barrier) measured the same on llvmpipe (154 vs
  // 167 CPU ms at 1,004k points), so the simpler direct loads stay.
  vec2 fxy = u_intrinsics.xy, cxy = u_intrinsics.zw;
  vec3 ray = vec3((vec2(uv) - cxy) / fxy, 1.0);
  uint tap_index[9];
  vec3 tap_normal[9];
  float tap_depth[9], tap_w[9];
  // Tiles that only disk surfels reach (sparse clouds) skip the taps: no
  // point surfel is visible within one pixel of theirs.
  if (point_taps) {
    for (int t = 0; t < 9; ++t) {
      ivec2 q = uv + ivec2(t % 3 - 1, t / 3 - 1);
      tap_index[t] = NO_SAMPLE;
      if (t == 4) {  // this pixel's key, loaded above
        if (own_key != NO_KEY) tap_index[t] = index;
        continue;
      }
      if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, u_size_px))) continue;
#if PACK64
      uint64_t key = depth_index[uint(q.y * u_size_px.x + q.x)];
#else
      uint key = depth_index[uint(q.y * u_size_px.x + q.x)];
#endif
      if (key == NO_KEY) continue;
      tap_index[t] = key_index(key);
    }
    for (int t = 0; t < 9; ++t) {
      tap_w[t] = 0.0;
      tap_depth[t] = 1e30;
      tap_normal[t] = vec3(0.0);
      uint j = tap_index[t];
      bool seen = j == NO_SAMPLE;
      for (int u = 0; u < t; ++u) seen = seen || tap_index[u] == j;
      if (seen) continue;
      vec3 c = (u_world_to_camera * vec4(positions[3 * j], positions[3 * j + 1], positions[3 * j + 2], 1.0)).xyz;
      float radius = radii[j];
      if (radius * max(fxy.x, fxy.y) / max(c.z - radius, u_near_m) > u_point_splat_max_px) continue;  // a disk surfel
      vec3 nj = mat3(u_world_to_camera) * unpack_snorm_10_10_10(normals[j]);
      nj = dot(nj, nj) < 0.25 ? -normalize(c) : normalize(nj);
      if (dot(nj, c) > 0.0) nj = -nj;  // towards the camera, as the scatter orients it
      float denom = dot(nj, ray);
      float depth = c.z, r2 = 1.0;
      if (abs(denom) > 1e-6) {
        depth = dot(nj, c) / denom;
        vec3 d = depth * ray - c;
        r2 = dot(d, d) / max(radius * radius, 1e-20);
      }
      bool own = t == 4;
      if (r2 > 1.0 || depth <= u_near_m) {
        if (!own) continue;
        depth = c.z;  // a surfel always lands on its own pixel (as in the scatter)
        r2 = 1.0;
      }
      tap_w[t] = max(splat_kernel(r2), own ? 1.0 / 255.0 : 0.0);
      tap_depth[t] = depth;
      tap_normal[t] = nj;
      if (tap_w[t] > 0.0 && depth < front) {
        front = depth;
        index = j;
      }
    }
  }

  float tolerance = u_depth_offset_m + key_quantum();
  vec3 color = vec3(0.0), normal = vec3(0.0);
  float weight = 0.0;
  uint base = 8u * pixel;
  // Disk surfels' sums, unless a point surfel's disk is ε in front of them.
  if (key_front <= front + tolerance) {
    int w = accumulation[base + 3u];
    if (w > 0) {
      weight = float(w) / 255.0;
      color = vec3(accumulation[base], accumulation[base + 1u], accumulation[base + 2u]) / (1023.0 * 255.0);
      normal = vec3(accumulation[base + 4u], accumulation[base + 5u], accumulation[base + 6u]) / (511.0 * 255.0);
    }
  }
  if (point_taps) {
    for (int t = 0; t < 9; ++t) {
      if (tap_w[t] <= 0.0 || tap_depth[t] > front + tolerance) continue;
      color += tap_w[t] * srgb_to_linear(unpackUnorm4x8(colors[tap_index[t]]).rgb);
      normal += tap_w[t] * tap_normal[t];
      weight += tap_w[t];
    }
  }
  if (weight <= 0.0) return;
  ivec2 texel = ivec2(uv.x, u_size_px.y - 1 - uv.y);
  imageStore(i_color_weight, texel, vec4(color, weight));
  imageStore(i_normal_depth_weight, texel, vec4(normal, front * weight));
  imageStore(i_index, texel, uvec4(index));
}
