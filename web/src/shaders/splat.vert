#version 300 es
// One Gaussian per instance, projected exactly as mvgsr's rasterizer does it
// (libs/splat/include/mvgsr/splat/rasterizer.h): camera-space mean t = W μ + t_cw, Jacobian with
// the mean clamped to the frustum ± 15 % of the image, Σ2d = J W Σ Wᵀ Jᵀ + 0.3 I, mean in
// continuous pixel coordinates (y down, pixel centres at +0.5), colour max(SH(dir) + 0.5, 0).
// The quad spans the 3σ ellipse along its eigenvectors; the fragment shader cuts it exactly.
precision highp float;
precision highp int;
precision highp sampler2D;

uniform sampler2D u_center;  // xyz, opacity (sigmoid)
uniform sampler2D u_cov_a;   // Σ00 Σ01 Σ02 Σ11 (world)
uniform sampler2D u_cov_b;   // Σ12 Σ22
uniform sampler2D u_sh;      // u_sh_texels texels per Gaussian: coefficient k, channel c at k·3 + c
uniform int u_width_log2;    // data textures are 2^u_width_log2 texels wide
uniform int u_sh_texels;
uniform int u_sh_degree;     // active degree
uniform vec3 u_r0, u_r1, u_r2;  // rows of cam_from_world R
uniform vec3 u_t;
uniform vec3 u_cam_center;
uniform vec4 u_K;            // fx fy cx cy
uniform vec2 u_size;         // width height (pixels)
uniform vec4 u_lim;          // frustum clamp of x/z and y/z: −x, +x, −y, +y
uniform float u_near;
uniform float u_dilation;
uniform float u_cutoff;      // σ of the ellipse (3)

in vec2 a_corner;            // (±1, ±1)
in uint a_index;

flat out vec2 v_mean;
flat out vec3 v_conic;
flat out vec4 v_color;

ivec2 texel(int i) {
  return ivec2(i & ((1 << u_width_log2) - 1), i >> u_width_log2);
}

vec4 g_sh[12];
vec3 coeff(int k) {
  int f = 3 * k;
  return vec3(g_sh[f >> 2][f & 3], g_sh[(f + 1) >> 2][(f + 1) & 3], g_sh[(f + 2) >> 2][(f + 2) & 3]);
}

vec3 sh_color(int i, vec3 d) {
  for (int q = 0; q < u_sh_texels; ++q) g_sh[q] = texelFetch(u_sh, texel(i * u_sh_texels + q), 0);
  vec3 c = 0.28209479177387814 * coeff(0);
  if (u_sh_degree >= 1) {
    float x = d.x, y = d.y, z = d.z;
    c += -0.4886025119029199 * y * coeff(1) + 0.4886025119029199 * z * coeff(2) -
         0.4886025119029199 * x * coeff(3);
    if (u_sh_degree >= 2) {
      float xx = x * x, yy = y * y, zz = z * z;
      c += 1.0925484305920792 * x * y * coeff(4) - 1.0925484305920792 * y * z * coeff(5) +
           0.31539156525252005 * (2.0 * zz - xx - yy) * coeff(6) -
           1.0925484305920792 * x * z * coeff(7) + 0.5462742152960396 * (xx - yy) * coeff(8);
      if (u_sh_degree >= 3) {
        c += -0.5900435899266435 * y * (3.0 * xx - yy) * coeff(9) +
             2.890611442640554 * x * y * z * coeff(10) -
             0.4570457994644658 * y * (4.0 * zz - xx - yy) * coeff(11) +
             0.3731763325901154 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * coeff(12) -
             0.4570457994644658 * x * (4.0 * zz - xx - yy) * coeff(13) +
             1.445305721320277 * z * (xx - yy) * coeff(14) -
             0.5900435899266435 * x * (xx - 3.0 * yy) * coeff(15);
      }
    }
  }
  return max(c + 0.5, vec3(0.0));
}

void main() {
  int i = int(a_index);
  vec4 center = texelFetch(u_center, texel(i), 0);
  vec3 mu = center.xyz;
  vec3 t = vec3(dot(u_r0, mu), dot(u_r1, mu), dot(u_r2, mu)) + u_t;
  if (t.z <= u_near) {
    gl_Position = vec4(0.0, 0.0, 2.0, 1.0);  // behind the near plane: clipped
    return;
  }
  vec4 ca = texelFetch(u_cov_a, texel(i), 0);
  vec2 cb = texelFetch(u_cov_b, texel(i), 0).xy;
  mat3 S = mat3(ca.x, ca.y, ca.z, ca.y, ca.w, cb.x, ca.z, cb.x, cb.y);
  float xr = t.x / t.z, yr = t.y / t.z;
  float txc = clamp(xr, -u_lim.x, u_lim.y) * t.z;
  float tyc = clamp(yr, -u_lim.z, u_lim.w) * t.z;
  // Rows of J·W.
  vec3 m0 = (u_K.x / t.z) * u_r0 - (u_K.x * txc / (t.z * t.z)) * u_r2;
  vec3 m1 = (u_K.y / t.z) * u_r1 - (u_K.y * tyc / (t.z * t.z)) * u_r2;
  vec3 s0 = S * m0, s1 = S * m1;
  float a = dot(m0, s0) + u_dilation;
  float b = dot(m0, s1);
  float c = dot(m1, s1) + u_dilation;
  float det = a * c - b * b;
  if (!(det > 0.0)) {
    gl_Position = vec4(0.0, 0.0, 2.0, 1.0);
    return;
  }
  v_conic = vec3(c / det, -b / det, a / det);
  v_mean = vec2(u_K.x * xr + u_K.z, u_K.y * yr + u_K.w);
  v_color = vec4(sh_color(i, normalize(mu - u_cam_center)), center.w);
  // Eigenvectors of Σ2d: the 3σ ellipse has semi-axes cutoff·sqrt(λ) along them.
  float mid = 0.5 * (a + c);
  float disc = sqrt(max(mid * mid - det, 0.0));
  float l1 = mid + disc, l2 = max(mid - disc, 1e-6);
  vec2 e1 = abs(b) > 1e-9 ? normalize(vec2(b, l1 - a)) : (a >= c ? vec2(1.0, 0.0) : vec2(0.0, 1.0));
  vec2 e2 = vec2(-e1.y, e1.x);
  // One pixel of margin: the fragment shader's ellipse test decides, the quad only must cover it.
  vec2 p = v_mean + a_corner.x * (u_cutoff * sqrt(l1) + 1.0) * e1 +
           a_corner.y * (u_cutoff * sqrt(l2) + 1.0) * e2;
  gl_Position = vec4(2.0 * p.x / u_size.x - 1.0, 1.0 - 2.0 * p.y / u_size.y, 0.0, 1.0);
}
