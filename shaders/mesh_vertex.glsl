#version 450 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_colour;
uniform mat4 u_clip_from_world;
uniform mat3 u_R;
out vec3 v_normal_cam;
out vec3 v_colour;
void main() {
  v_normal_cam = u_R * a_normal;
  v_colour = a_colour;
  gl_Position = u_clip_from_world * vec4(a_position, 1.0);
}
