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
// background tiles return after four fetches.
layout(local_size_x = 8, local_size_y = 8) in;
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

// Walks from `origin` along `step` for at most u_max_hole_px steps; returns
// the number of steps to the first covered pixel in front of `depth_limit`
// (0 if none) and that pixel's surface.
int walk(ivec2 origin, ivec2 step, float depth_limit, out Surface found) {
  ivec2 size = textureSize(t_normal_depth_weight, 0);  // t_color_weight is padded to whole blocks
  for (int k = 1; k <= u_max_hole_px; ++k) {
    ivec2 p = origin + k * step;
    if (any(lessThan(p, ivec2(0))) || any(greaterThanEqual(p, size))) break;
    Surface s = fetch(p);
    if (s.covered && s.depth < depth_limit) {
      found = s;
      return k;
    }
  }
  return 0;
}

void main() {
  ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  ivec2 size = textureSize(t_normal_depth_weight, 0);  // t_color_weight is padded to whole blocks
  if (any(greaterThanEqual(p, size))) return;
  // The tile's own 8×8 box grown by the walk length spans at most two
  // coverage blocks per axis (SplatRenderer picks 2^level ≥ 8 + 2·max_hole_px),
  // so background tiles cost four fetches per pixel and write nothing.
  ivec2 tile_lo = (p >> 3) << 3;
  if (u_max_hole_px > 0 && !coverage_near(tile_lo, tile_lo + 7)) return;
  Surface s = fetch(p);
  if (!s.covered && (u_max_hole_px == 0 || !coverage_near(p, p))) return;
  uint index = s.covered ? texelFetch(t_index, p, 0).r : NO_SAMPLE;

  if (u_max_hole_px > 0) {
    const ivec2 lines[4] = ivec2[4](ivec2(1, 0), ivec2(0, 1), ivec2(1, 1), ivec2(1, -1));
    float depth_limit = s.covered ? s.depth - u_hole_depth_tolerance_m : 1e30;
    int short_lines = 0;
    float weight_sum = 0.0;
    vec3 albedo = vec3(0.0), normal = vec3(0.0);
    float depth = 0.0;
    for (int l = 0; l < 4 && short_lines + (4 - l) >= 2; ++l) {  // stop once 2 short lines are out of reach
      Surface ahead, behind;
      int k_ahead = walk(p, lines[l], depth_limit, ahead);
      if (k_ahead == 0) continue;
      int k_behind = walk(p, -lines[l], depth_limit, behind);
      if (k_behind == 0) continue;
      // Gap width in pixels along this line (diagonal steps are √2 long).
      float gap_px = float(k_ahead + k_behind - 1) * length(vec2(lines[l]));
      if (gap_px > float(u_max_hole_px)) continue;
      ++short_lines;
      float t = float(k_behind) / float(k_ahead + k_behind);  // linear interpolation along the line
      float w = 1.0 / gap_px;
      albedo += w * mix(behind.albedo, ahead.albedo, t);
      normal += w * mix(normalize(behind.normal), normalize(ahead.normal), t);
      depth += w * mix(behind.depth, ahead.depth, t);
      weight_sum += w;
    }
    if (short_lines >= 2) {
      s = Surface(true, albedo / weight_sum, normal / weight_sum, depth / weight_sum);
      index = NO_SAMPLE;
    }
  }

  if (!s.covered) return;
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
  imageStore(o_depth, p, vec4(s.depth));
  imageStore(o_index, p, uvec4(index));
}
