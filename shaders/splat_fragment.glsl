#version 450 core
// α = min(0.99, o·G) inside the 3σ ellipse, skipped below 1/255; premultiplied output for
// back-to-front "over" blending (GL_ONE, GL_ONE_MINUS_SRC_ALPHA): rgb = Σ w c + T·background.
uniform vec2 u_size;
flat in vec2 v_centre;
flat in vec4 v_conic;
flat in vec3 v_colour;
layout(location = 0) out vec4 o_colour;
void main() {
  // Continuous pixel coordinates of this fragment's centre, image row 0 at the top.
  vec2 d = vec2(gl_FragCoord.x, u_size.y - gl_FragCoord.y) - v_centre;
  float m = v_conic.x * d.x * d.x + 2.0 * v_conic.y * d.x * d.y + v_conic.z * d.y * d.y;
  if (m > 9.0) discard;
  float alpha = min(0.99, v_conic.w * exp(-0.5 * m));
  if (alpha < 1.0 / 255.0) discard;
  o_colour = vec4(v_colour * alpha, alpha);
}
