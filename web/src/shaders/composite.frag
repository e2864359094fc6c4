#version 300 es
// rgb = Σ T·α·c + T·background, the accumulation buffer holding (Σ T·α·c, 1 − T).
precision highp float;
uniform sampler2D u_accum;
uniform vec3 u_background;
in vec2 v_uv;
out vec4 o_color;
void main() {
  vec4 acc = texelFetch(u_accum, ivec2(gl_FragCoord.xy), 0);
  o_color = vec4(acc.rgb + (1.0 - acc.a) * u_background, 1.0);
}
