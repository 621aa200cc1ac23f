// Surface splatting, visibility and attribute passes (Botsch, Hornung,
// Zwicker, Kobbelt, "High-quality surface splatting on today's GPUs", 2005).
// One object-space disk per surfel, drawn as an instanced quad: the disk
// lies in the surfel's tangent plane, so its depth is exact at every pixel
// and perspective foreshortening comes from the rasteriser.
layout(location = 0) in vec3 a_position;  // world, metres
layout(location = 1) in vec4 a_normal;    // world, unit length; (0,0,0) = no normal
layout(location = 2) in vec4 a_color;     // sRGB in [0, 1]
layout(location = 3) in float a_radius;   // disk radius, metres (eq. 6)

layout(location = 0) uniform mat4 u_view;        // world → GL eye space
layout(location = 1) uniform mat4 u_projection;  // GL eye → clip, matches the OpenCV K
// Visibility pass: every disk is pushed ε metres away from the eye along its
// view ray, so the attribute pass (depth test LEQUAL, no depth writes) keeps
// all disks within ε behind the front surface. Attribute pass: 0.
layout(location = 2) uniform float u_depth_offset_m;
// Surfels whose normal has a cosine below this with the direction to the eye
// are culled (render.culling); −2 = none.
layout(location = 4) uniform float u_cull_below_cos;

out vec2 v_local;             // position on the disk in radii (|v_local| ≤ 1 inside)
out float v_depth_m;          // OpenCV camera z of this point on the disk, metres
flat out vec3 v_color_linear;
flat out vec3 v_normal_cv;    // OpenCV camera coordinates, turned towards the camera
flat out uint v_index;        // surfel index

void main() {
  vec3 p = (u_view * vec4(a_position, 1.0)).xyz;
  vec3 to_eye = normalize(-p);
  vec3 n = mat3(u_view) * a_normal.xyz;
  if (dot(n, n) < 0.25) {
    n = to_eye;  // no normal: the disk faces the camera
  } else {
    n = normalize(n);
    if (dot(n, to_eye) < u_cull_below_cos) {
      gl_Position = vec4(2.0, 2.0, 2.0, 1.0);  // every corner outside the clip volume: the quad is dropped
      return;
    }
    if (dot(n, to_eye) < 0.0) n = -n;  // two-sided: the visibility pass resolves occlusion
  }
  vec3 helper = abs(n.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
  vec3 u = normalize(cross(n, helper));
  vec3 v = cross(n, u);
  // Triangle-strip corners 0..3 = (-1,-1), (1,-1), (-1,1), (1,1).
  vec2 corner = vec2((gl_VertexID & 1) == 0 ? -1.0 : 1.0, (gl_VertexID & 2) == 0 ? -1.0 : 1.0);
  vec3 q = p + a_radius * (corner.x * u + corner.y * v);
  v_depth_m = -q.z;
  q += normalize(q) * u_depth_offset_m;
  gl_Position = u_projection * vec4(q, 1.0);
  v_local = corner;
  v_color_linear = srgb_to_linear(a_color.rgb);
  v_normal_cv = vec3(n.x, -n.y, -n.z);  // GL eye (y up, z back) → OpenCV (y down, z forward)
  v_index = uint(gl_InstanceID);
}
