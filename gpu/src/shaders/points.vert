// Baseline: every surfel as one GL_POINTS sprite of a fixed size in pixels.
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec4 a_normal;
layout(location = 2) in vec4 a_color;

layout(location = 0) uniform mat4 u_view;
layout(location = 1) uniform mat4 u_projection;
layout(location = 3) uniform float u_point_size_px;
// Surfels whose normal has a cosine below this with the direction to the eye
// are culled (render.culling); −2 = none.
layout(location = 4) uniform float u_cull_below_cos;

out float v_depth_m;
flat out vec3 v_color_linear;
flat out vec3 v_normal_cv;
flat out uint v_index;

void main() {
  vec3 p = (u_view * vec4(a_position, 1.0)).xyz;
  gl_Position = u_projection * vec4(p, 1.0);
  gl_PointSize = u_point_size_px;
  vec3 n = mat3(u_view) * a_normal.xyz;
  vec3 to_eye = normalize(-p);
  n = dot(n, n) < 0.25 ? to_eye : normalize(n);
  if (dot(n, to_eye) < u_cull_below_cos) {
    gl_Position = vec4(2.0, 2.0, 2.0, 1.0);  // outside the clip volume: the point is dropped
    return;
  }
  if (dot(n, to_eye) < 0.0) n = -n;
  v_depth_m = -p.z;
  v_color_linear = srgb_to_linear(a_color.rgb);
  v_normal_cv = vec3(n.x, -n.y, -n.z);
  v_index = uint(gl_VertexID);
}
