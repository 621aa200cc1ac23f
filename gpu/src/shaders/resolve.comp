// Pass 3, shared by every method: normalisation (Σ a·w / Σ w), image-space
// hole filling, then deferred Phong shading. A compute shader over 8×8
// tiles, so pixels with nothing to do cost one fetch and write nothing: the
// outputs are cleared beforehand (a memset in the driver), and only covered
// pixels and hole candidates are written.
//
// Hole filling is depth based. A pixel is a hole pixel of the front surface
// if along at least two of the four lines through it (horizontal, vertical,
// two diagonals) there is, on *both* sides and within u_max_hole_px, a
// covered pixel that is in front of it: an empty pixel, or one showing a
// surface more than u_hole_depth_tolerance_m behind. Such a pixel is filled
// by interpolating albedo, normal and depth between those pairs (weighted by
// 1 / gap length). A hole wider than u_max_hole_px in every direction is
// left visible, and the background next to a convex silhouette is never
// filled: a line through a point outside a convex shape meets it on one side
// only. Filled pixels have no sample in the index image.
//
// Cost: most pixels are background far from any surface. Level
// u_coverage_level of t_color_weight's mipmaps averages Σw over blocks of
// 2^level ≥ 8 + 2·u_max_hole_px pixels (the texture is padded with zeros to
// whole blocks, so the averages are exact), so the 2×2 blocks around a pixel
// cover its whole search window: if they are all 0 there is nothing to find
// and the walks are skipped. The same test over a whole tile's window lets
// background tiles return after four fetches. SplatRenderer dispatches only
// the tiles the cloud's projected box reaches (u_tile_origin_px).
//
// On llvmpipe every texel fetch costs tens of ALU operations, and a covered
// pixel's walks took ~12 steps of two fetches each. With HALO_WALK (reaches
// up to 24 px, a compile-time size) a work group first copies the depths of
// its tile and of every pixel its walks can reach into shared memory (one or
// two fetches per pixel; 16-px tiles for UNIT_WEIGHTS), the walks read that copy, branch free, and the
// surfaces at a gap's ends are fetched only for a pixel that is filled; a
// covered pixel skips its walks when nothing in the halo lies the tolerance
// in front of it. UNIT_WEIGHTS (the points method: Σw = 1 wherever covered)
// reads a halo pixel's depth in one fetch and takes the tile's coverage
// from the halo itself, so no mipmaps are made. Same rule, same arithmetic,
// same images (tests/gpu: HoleFillingFillsExactlyThePixelsItsRuleNames).
// Work-group tile edge: 8 px (the coverage mipmaps' blocks assume it); 16
// for UNIT_WEIGHTS, which has no mipmaps, so that the halo (TILE_PX +
// 2·reach per side) is fetched 2.25 times per pixel at a 4-px reach, not 4.
//
// On llvmpipe (Mesa 22) a branch does not skip work: both sides of an `if`
// run for every invocation, masked, so a step only some pixels need costs
// what it would cost all of them. Two things follow. (1) Only tiles that can
// hold a covered or filled pixel are dispatched: the tiles the cloud's
// projected box reaches, or (u_tile_list) a list SplatRenderer made from
// the projected points themselves. (2) With HALO_WALK the fill is a second
// dispatch (FILL_PASS): the main pass walks every candidate and appends the
// pixels to fill, with their walk lengths, to a list (FillList); the fill
// pass, one invocation per listed pixel, fetches the surfaces at the gaps'
// ends, interpolates and shades. The sixteen fetches of a fill are thus paid
// by the few filled pixels, not by every pixel of every tile.
#define FILL_GROUP 64  // FILL_PASS work group size; the main pass counts its groups into FillList's header
#if FILL_PASS
#define TILE_PX 1
layout(local_size_x = FILL_GROUP) in;
#else
#if HALO_WALK && UNIT_WEIGHTS
#define TILE_PX 16
#else
#define TILE_PX 8
#endif
layout(local_size_x = TILE_PX, local_size_y = TILE_PX) in;
#endif
layout(binding = 0) uniform sampler2D t_color_weight;         // Σ colour·w (linear), Σ w
layout(binding = 1) uniform sampler2D t_normal_depth_weight;  // Σ normal·w (OpenCV camera), Σ depth·w
layout(binding = 2) uniform usampler2D t_index;

layout(location = 0) uniform int u_max_hole_px;                // 0 disables hole filling
layout(location = 1) uniform float u_hole_depth_tolerance_m;
layout(location = 2) uniform vec3 u_light_direction_cv;        // unit, towards the light, OpenCV camera
layout(location = 3) uniform vec4 u_phong;                     // ambient, diffuse, specular, shininess
layout(location = 5) uniform vec4 u_intrinsics;                // fx, fy, cx, cy (pixels)
layout(location = 6) uniform int u_height_px;
layout(location = 7) uniform int u_coverage_level;
layout(location = 9) uniform bool u_write_depth_index;         // false: colour only (o_depth, o_index untouched)
layout(location = 8) uniform ivec2 u_tile_origin_px;          // first dispatched tile (multiple of TILE_PX): tiles the cloud cannot reach are not dispatched
layout(location = 10) uniform bool u_tile_list;                // true: work group i resolves the tile TileList.tiles[i], not u_tile_origin_px + its id

// The tiles to resolve when u_tile_list: x | y << 16, in TILE_PX units.
layout(std430, binding = 8) readonly buffer TileList { uint tiles[]; };

#if HALO_WALK
// Pixels to fill, appended by the main pass, read by FILL_PASS. The header
// is the fill pass's indirect dispatch (groups of FILL_GROUP, counted up as
// entries are added) and the entry count; SplatRenderer resets it to
// {0, 1, 1, 0} before each frame. Entry i: words 3i (x | y << 16), 3i + 1
// (k_ahead of lines 0..3, 8 bits each, 0 = not a short line) and 3i + 2
// (k_behind, likewise).
layout(std430, binding = 9) buffer FillList {
  uint fill_groups_x, fill_groups_y, fill_groups_z, fill_count;
  uint fill_entries[];
};
#endif

// Cleared to (clear colour, alpha 0), 0 and NO_SAMPLE before this pass.
layout(binding = 0, rgba8) uniform writeonly image2D o_color;   // sRGB, alpha = 1 where a surface is shown
layout(binding = 1, r32f) uniform writeonly image2D o_depth;    // OpenCV camera z, metres; 0 = nothing
layout(binding = 2, r32ui) uniform writeonly uimage2D o_index;  // visible surfel or NO_SAMPLE

struct Surface {
  bool covered;
  vec3 albedo;  // linear
  vec3 normal;  // OpenCV camera coordinates, not normalised after interpolation
  float depth;  // metres
};

Surface fetch(ivec2 p) {
  Surface s;
  vec4 a = texelFetch(t_color_weight, p, 0);
  s.covered = a.w > 1e-6;
  if (!s.covered) return Surface(false, vec3(0.0), vec3(0.0), 0.0);
  vec4 b = texelFetch(t_normal_depth_weight, p, 0);
  s.albedo = a.rgb / a.w;
  s.normal = b.xyz / a.w;
  s.depth = b.w / a.w;
  return s;
}

// True if some pixel within u_max_hole_px (Chebyshev) of the pixel box
// [p_lo, p_hi] is covered; the box spans at most 2 blocks per axis.
bool coverage_near(ivec2 p_lo, ivec2 p_hi) {
  ivec2 blocks = textureSize(t_color_weight, u_coverage_level);
  ivec2 lo = clamp((p_lo - u_max_hole_px) >> u_coverage_level, ivec2(0), blocks - 1);
  ivec2 hi = clamp((p_hi + u_max_hole_px) >> u_coverage_level, ivec2(0), blocks - 1);
  float sum = texelFetch(t_color_weight, lo, u_coverage_level).w + texelFetch(t_color_weight, hi, u_coverage_level).w +
              texelFetch(t_color_weight, ivec2(lo.x, hi.y), u_coverage_level).w +
              texelFetch(t_color_weight, ivec2(hi.x, lo.y), u_coverage_level).w;
  return sum > 0.0;
}

#if HALO_WALK
// The tile's pixels and every pixel its walks can reach, HALO_HOLE_PX
// (= u_max_hole_px) around it: each pixel's depth, or kUncovered. Loaded
// once per tile with one or two fetches per halo pixel, the walks then read
// it instead of fetching textures (on llvmpipe a texel fetch costs what
// tens of shared-memory reads do, and a covered pixel's walks take ~12 steps).
const int kHalo = TILE_PX + 2 * HALO_HOLE_PX;
const float kUncovered = 3.0e38;  // never in front of any depth limit (≤ 1e30)
shared float halo_depth[kHalo * kHalo];
shared uint halo_nearest;  // floatBitsToUint of the least depth in the halo (positive floats order as uints)

void load_halo(ivec2 tile_lo) {
  ivec2 size = textureSize(t_normal_depth_weight, 0);
  float nearest = kUncovered;
  for (uint i = gl_LocalInvocationIndex; i < uint(kHalo * kHalo); i += uint(TILE_PX * TILE_PX)) {
    ivec2 q = tile_lo - HALO_HOLE_PX + ivec2(int(i) % kHalo, int(i) / kHalo);
    float d = kUncovered;
    if (all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, size))) {
#if UNIT_WEIGHTS
      // Σw is exactly 1 where covered, so Σ depth·w is the depth, and 0
      // (cleared) where not: depths are ≥ the near plane.
      float z = texelFetch(t_normal_depth_weight, q, 0).w;
      if (z > 0.0) d = z;
#else
      vec4 a = texelFetch(t_color_weight, q, 0);
      if (a.w > 1e-6) d = texelFetch(t_normal_depth_weight, q, 0).w / a.w;  // as fetch()
#endif
    }
    halo_depth[i] = d;
    nearest = min(nearest, d);
  }
  atomicMin(halo_nearest, floatBitsToUint(nearest));
}

// Walks from `origin` along `step` for at most u_max_hole_px steps; returns
// the number of steps to the first covered pixel in front of `depth_limit`
// (0 if none). Pixels outside the image are uncovered in the halo.
int walk(ivec2 origin, ivec2 step, float depth_limit, ivec2 halo_lo) {
  ivec2 q0 = origin - halo_lo;
  int found = 0;
  for (int k = HALO_HOLE_PX; k >= 1; --k) {  // nearest last: it wins
    ivec2 q = q0 + k * step;
    found = halo_depth[q.y * kHalo + q.x] < depth_limit ? k : found;
  }
  return found;
}
#else
// Walks from `origin` along `step` for at most u_max_hole_px steps; returns
// the number of steps to the first covered pixel in front of `depth_limit`
// (0 if none).
int walk(ivec2 origin, ivec2 step, float depth_limit, ivec2 halo_lo) {
  ivec2 size = textureSize(t_normal_depth_weight, 0);  // t_color_weight is padded to whole blocks
  for (int k = 1; k <= u_max_hole_px; ++k) {
    ivec2 p = origin + k * step;
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, size))) break;
    Surface s = fetch(p);
    if (s.covered && s.depth < depth_limit) return k;
  }
  return 0;
}
#endif

// Adds to the sums the surface interpolated across the gap along `line`
// between the covered pixels k_ahead steps ahead and k_behind behind,
// weighted by 1 / gap length in pixels (diagonal steps are √2 long).
void add_line(ivec2 p, ivec2 line, int k_ahead, int k_behind, inout vec3 albedo, inout vec3 normal, inout float depth,
              inout float weight_sum) {
  Surface ahead = fetch(p + k_ahead * line), behind = fetch(p - k_behind * line);
  float gap_px = float(k_ahead + k_behind - 1) * length(vec2(line));
  float t = float(k_behind) / float(k_ahead + k_behind);  // linear interpolation along the line
  float w = 1.0 / gap_px;
  albedo += w * mix(behind.albedo, ahead.albedo, t);
  normal += w * mix(normalize(behind.normal), normalize(ahead.normal), t);
  depth += w * mix(behind.depth, ahead.depth, t);
  weight_sum += w;
}

// Deferred Phong shading of the surface s at pixel p into o_color, and its
// depth and sample index into o_depth and o_index (if u_write_depth_index).
void shade_and_store(ivec2 p, Surface s, uint index) {
  // OpenCV pixel of this fragment (GL rows count from the bottom).
  vec2 uv = vec2(float(p.x), float(u_height_px - 1 - p.y));
  vec3 position = s.depth * vec3((uv - u_intrinsics.zw) / u_intrinsics.xy, 1.0);
  vec3 to_eye = normalize(-position);
  vec3 n = dot(s.normal, s.normal) > 1e-12 ? normalize(s.normal) : to_eye;
  vec3 h = normalize(u_light_direction_cv + to_eye);
  float diffuse = max(dot(n, u_light_direction_cv), 0.0);
  float specular = diffuse > 0.0 ? pow(max(dot(n, h), 0.0), u_phong.w) : 0.0;
  vec3 lit = s.albedo * (u_phong.x + u_phong.y * diffuse) + vec3(u_phong.z * specular);
  imageStore(o_color, p, vec4(linear_to_srgb(lit), 1.0));
  if (u_write_depth_index) {
    imageStore(o_depth, p, vec4(s.depth));
    imageStore(o_index, p, uvec4(index));
  }
}

const ivec2 kLines[4] = ivec2[4](ivec2(1, 0), ivec2(0, 1), ivec2(1, 1), ivec2(1, -1));

// The surface a hole pixel p is filled with: the gaps along the short lines
// (k_ahead[l] > 0; k_ahead and k_behind steps to their ends) interpolated
// and averaged, weighted by 1 / gap length.
Surface filled_surface(ivec2 p, int k_ahead[4], int k_behind[4]) {
  float weight_sum = 0.0;
  vec3 albedo = vec3(0.0), normal = vec3(0.0);
  float depth = 0.0;
  for (int l = 0; l < 4; ++l) {
    if (k_ahead[l] == 0) continue;
    add_line(p, kLines[l], k_ahead[l], k_behind[l], albedo, normal, depth, weight_sum);
  }
  return Surface(true, albedo / weight_sum, normal / weight_sum, depth / weight_sum);
}

#if FILL_PASS
// One listed hole pixel per invocation (the main pass found its gaps).
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= fill_count) return;
  uint xy = fill_entries[3u * i], ahead = fill_entries[3u * i + 1u], behind = fill_entries[3u * i + 2u];
  ivec2 p = ivec2(int(xy & 0xFFFFu), int(xy >> 16));
  int k_ahead[4], k_behind[4];
  for (int l = 0; l < 4; ++l) {
    k_ahead[l] = int((ahead >> uint(8 * l)) & 0xFFu);
    k_behind[l] = int((behind >> uint(8 * l)) & 0xFFu);
  }
  shade_and_store(p, filled_surface(p, k_ahead, k_behind), NO_SAMPLE);
}
#else
void main() {
  // This invocation's pixel: its tile's corner, from the list or the range.
  ivec2 tile_lo;
  if (u_tile_list) {
    uint t = tiles[gl_WorkGroupID.x];
    tile_lo = ivec2(int(t & 0xFFFFu), int(t >> 16)) * TILE_PX;
  } else {
    tile_lo = u_tile_origin_px + ivec2(gl_WorkGroupID.xy) * TILE_PX;
  }
  ivec2 p = tile_lo + ivec2(gl_LocalInvocationID.xy);
  ivec2 size = textureSize(t_normal_depth_weight, 0);  // t_color_weight is padded to whole blocks
  // The tile's own 8×8 box grown by the walk length spans at most two
  // coverage blocks per axis (SplatRenderer picks 2^level ≥ 8 + 2·max_hole_px),
  // so background tiles cost four fetches per pixel and write nothing.
  ivec2 halo_lo = tile_lo - u_max_hole_px;
#if HALO_WALK && UNIT_WEIGHTS
  // One fetch per halo pixel tells coverage too: a tile with nothing in
  // its halo returns (the whole group), with no mipmaps to make or read.
  if (gl_LocalInvocationIndex == 0u) halo_nearest = floatBitsToUint(kUncovered);
  barrier();
  load_halo(tile_lo);
  barrier();
  if (halo_nearest == floatBitsToUint(kUncovered)) return;  // the same for the whole group
  if (any(greaterThanEqual(p, size))) return;
  Surface s = fetch(p);
#elif HALO_WALK
  if (!coverage_near(tile_lo, tile_lo + 7)) return;  // the same for the whole work group
  if (gl_LocalInvocationIndex == 0u) halo_nearest = floatBitsToUint(kUncovered);
  barrier();
  load_halo(tile_lo);
  barrier();  // every invocation of the group reaches it: the test above is per tile
  if (any(greaterThanEqual(p, size))) return;
  Surface s = fetch(p);
  if (!s.covered && !coverage_near(p, p)) return;
#else
  if (u_max_hole_px > 0 && !coverage_near(tile_lo, tile_lo + 7)) return;
  if (any(greaterThanEqual(p, size))) return;
  Surface s = fetch(p);
  if (!s.covered && (u_max_hole_px == 0 || !coverage_near(p, p))) return;
#endif
  uint index = s.covered && u_write_depth_index ? texelFetch(t_index, p, 0).r : NO_SAMPLE;

#if HALO_WALK
  // A covered pixel is only seen through a hole if some pixel the walks
  // reach lies in front of it by the tolerance: none does where the whole
  // halo is within the tolerance behind it (most of a smooth surface).
  bool may_be_hole = !s.covered || uintBitsToFloat(halo_nearest) < s.depth - u_hole_depth_tolerance_m;
  if (may_be_hole) {
    // Every line's walks, branch free (HALO_HOLE_PX is a constant, so they
    // unroll into straight SIMD code). A pixel with two short lines is
    // listed for FILL_PASS, which fetches the surfaces at the gaps' ends.
    float depth_limit = s.covered ? s.depth - u_hole_depth_tolerance_m : 1e30;
    int k_ahead[4], k_behind[4];
    int short_count = 0;
    uint ahead_bits = 0u, behind_bits = 0u;
    for (int l = 0; l < 4; ++l) {
      k_ahead[l] = walk(p, kLines[l], depth_limit, halo_lo);
      k_behind[l] = walk(p, -kLines[l], depth_limit, halo_lo);
      bool short_line = k_ahead[l] > 0 && k_behind[l] > 0 &&
                        float(k_ahead[l] + k_behind[l] - 1) * length(vec2(kLines[l])) <= float(u_max_hole_px);
      if (short_line) {
        ahead_bits |= uint(k_ahead[l]) << uint(8 * l);
        behind_bits |= uint(k_behind[l]) << uint(8 * l);
      }
      short_count += short_line ? 1 : 0;
    }
    if (short_count >= 2) {
      uint slot = atomicAdd(fill_count, 1u);
      if (slot % uint(FILL_GROUP) == 0u) atomicAdd(fill_groups_x, 1u);  // a new fill work group begins
      fill_entries[3u * slot] = uint(p.x) | (uint(p.y) << 16);
      fill_entries[3u * slot + 1u] = ahead_bits;
      fill_entries[3u * slot + 2u] = behind_bits;
      return;
    }
  }
#else
  if (u_max_hole_px > 0) {
    float depth_limit = s.covered ? s.depth - u_hole_depth_tolerance_m : 1e30;
    int short_lines = 0;
    int k_ahead[4], k_behind[4];
    for (int l = 0; l < 4; ++l) k_ahead[l] = 0;
    for (int l = 0; l < 4 && short_lines + (4 - l) >= 2; ++l) {  // stop once 2 short lines are out of reach
      int ahead = walk(p, kLines[l], depth_limit, halo_lo);
      if (ahead == 0) continue;
      int behind = walk(p, -kLines[l], depth_limit, halo_lo);
      if (behind == 0) continue;
      // Gap width in pixels along this line (diagonal steps are √2 long).
      float gap_px = float(ahead + behind - 1) * length(vec2(kLines[l]));
      if (gap_px > float(u_max_hole_px)) continue;
      ++short_lines;
      k_ahead[l] = ahead;
      k_behind[l] = behind;
    }
    if (short_lines >= 2) {
      s = filled_surface(p, k_ahead, k_behind);
      index = NO_SAMPLE;
    }
  }
#endif
  if (!s.covered) return;
  shade_and_store(p, s, index);
}
#endif
