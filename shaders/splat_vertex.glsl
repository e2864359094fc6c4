#version 450 core
// One instanced quad per visible Gaussian, in back-to-front order (u_order), covering its 3σ box.
layout(std430, binding = 6) readonly buffer Splats { vec4 splats[]; };
layout(std430, binding = 7) readonly buffer Order { uint order[]; };
uniform vec2 u_size;
uniform vec2 u_depth_map;  // ndc z = a − b / z (same as the mesh projection)
flat out vec2 v_centre;
flat out vec4 v_conic;
flat out vec3 v_colour;
void main() {
  uint i = order[gl_InstanceID];
  vec4 box = splats[3u * i];
  v_conic = splats[3u * i + 1u];
  vec4 cz = splats[3u * i + 2u];
  v_colour = cz.rgb;
  v_centre = box.xy;
  vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1)) * 2.0 - 1.0;
  vec2 pixel = box.xy + corner * box.zw;
  vec2 ndc = vec2(2.0 * pixel.x / u_size.x - 1.0, 1.0 - 2.0 * pixel.y / u_size.y);
  float z = clamp(u_depth_map.x - u_depth_map.y / cz.w, -1.0, 1.0);
  gl_Position = box.z > 0.0 ? vec4(ndc, z, 1.0) : vec4(2.0, 2.0, 2.0, 1.0);
}
