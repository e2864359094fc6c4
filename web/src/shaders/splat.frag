#version 300 es
// The per-pixel rules of mvgsr's rasterizer: only inside the 3σ ellipse (dᵀ Σ2d⁻¹ d ≤ 9),
// α = min(0.99, o·exp(power)), skipped below 1/255. Output is premultiplied; the blend state
// (ONE_MINUS_DST_ALPHA, ONE) composites front to back: C += T·α·c, T *= 1 − α.
precision highp float;

uniform float u_height;
uniform float u_max_alpha;
uniform float u_min_alpha;
uniform float u_min_power;  // −cutoff²/2

flat in vec2 v_mean;
flat in vec3 v_conic;
flat in vec4 v_color;

out vec4 o_color;

void main() {
  vec2 px = vec2(gl_FragCoord.x, u_height - gl_FragCoord.y);  // continuous coords, y down
  vec2 d = v_mean - px;
  float power = -0.5 * (v_conic.x * d.x * d.x + v_conic.z * d.y * d.y) - v_conic.y * d.x * d.y;
  if (power < u_min_power) discard;
  float alpha = min(u_max_alpha, v_color.a * exp(power));
  if (alpha < u_min_alpha) discard;
  o_color = vec4(v_color.rgb * alpha, alpha);
}
