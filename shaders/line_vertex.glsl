#version 450 core
layout(location = 0) in vec3 a_position;
layout(location = 1) in vec3 a_colour;
uniform mat4 u_clip_from_world;
out vec3 v_colour;
void main() {
  v_colour = a_colour;
  gl_Position = u_clip_from_world * vec4(a_position, 1.0);
}
