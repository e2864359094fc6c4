#version 450 core
// Headlight shading: the camera looks along +z, so |n_z| is the cosine to the light.
in vec3 v_normal_cam;
in vec3 v_colour;
uniform int u_shaded;
uniform int u_vertex_colours;  // 0: uniform light grey, to judge the surface itself
layout(location = 0) out vec4 o_colour;
void main() {
  float s = u_shaded != 0 ? 0.25 + 0.75 * abs(normalize(v_normal_cam).z) : 1.0;
  vec3 base = u_vertex_colours != 0 ? v_colour : vec3(0.8);
  o_colour = vec4(base * s, 1.0);
}
