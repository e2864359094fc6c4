#version 450 core
// Per-Gaussian projection for the GL splat path: the same EWA projection, clamp, 0.3 px dilation,
// 3σ box and colour rules as the CPU rasterizer (libs/splat/src/gaussian_batch.h), and the
// viewer's mode colours (libs/view/src/modes.cpp). One invocation per Gaussian writes three vec4s:
// (u, v, half-width, half-height) in pixels (0 = culled), (conic a, b, c, opacity),
// (r, g, b, camera z).
layout(local_size_x = 128) in;

layout(std430, binding = 0) readonly buffer Means { float means[]; };
layout(std430, binding = 1) readonly buffer Scales { float log_scales[]; };
layout(std430, binding = 2) readonly buffer Quats { vec4 quats[]; };  // w x y z
layout(std430, binding = 3) readonly buffer Opacity { float opacity_logits[]; };
layout(std430, binding = 4) readonly buffer Sh { float sh[]; };       // K·3 per Gaussian
layout(std430, binding = 5) readonly buffer Tags { vec4 tags[]; };    // count, near, selected, 0
layout(std430, binding = 6) writeonly buffer Splats { vec4 splats[]; };

uniform uint u_count;
uniform mat3 u_R;        // cam_from_world rotation (column-major GL matrix of R)
uniform vec3 u_t;
uniform vec3 u_center;   // camera centre in world
uniform vec4 u_intr;     // fx fy cx cy
uniform vec2 u_size;     // width height
uniform vec4 u_lim;      // lim_x_neg lim_x_pos lim_y_neg lim_y_pos
uniform float u_near;
uniform int u_sh_k;      // coefficients stored per channel
uniform int u_sh_active; // coefficients evaluated
uniform int u_mode;
uniform vec2 u_depth_range;
uniform vec2 u_size_range;
uniform float u_contribution_cap;
uniform int u_show_selection;

const float C0 = 0.28209479177387814;
const float C1 = 0.4886025119029199;
const float C2[5] = float[](1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                            -1.0925484305920792, 0.5462742152960396);
const float C3[7] = float[](-0.5900435899266435, 2.890611442640554, -0.4570457994644658,
                            0.3731763325901154, -0.4570457994644658, 1.445305721320277,
                            -0.5900435899266435);

vec3 turbo(float t) {
  t = clamp(t, 0.0, 1.0);
  const vec4 r4 = vec4(0.13572138, 4.61539260, -42.66032258, 132.13108234);
  const vec4 g4 = vec4(0.09140261, 2.19418839, 4.84296658, -14.18503333);
  const vec4 b4 = vec4(0.10667330, 12.64194608, -60.58204836, 110.36276771);
  const vec2 r2 = vec2(-152.94239396, 59.28637943);
  const vec2 g2 = vec2(4.27729857, 2.82956604);
  const vec2 b2 = vec2(-89.90310912, 27.34824973);
  vec4 v4 = vec4(1.0, t, t * t, t * t * t);
  vec2 v2 = v4.zw * v4.z;
  return clamp(vec3(dot(v4, r4) + dot(v2, r2), dot(v4, g4) + dot(v2, g2),
                    dot(v4, b4) + dot(v2, b2)), 0.0, 1.0);
}

vec3 coeff(uint base, int k) {
  uint o = base + uint(3 * k);
  return vec3(sh[o], sh[o + 1u], sh[o + 2u]);
}

vec3 sh_colour(uint i, vec3 mean) {
  uint base = i * uint(u_sh_k * 3);
  vec3 c = C0 * coeff(base, 0);
  if (u_sh_active > 1) {
    vec3 d = normalize(mean - u_center);
    float x = d.x, y = d.y, z = d.z;
    c += -C1 * y * coeff(base, 1) + C1 * z * coeff(base, 2) - C1 * x * coeff(base, 3);
    if (u_sh_active > 4) {
      float xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
      c += C2[0] * xy * coeff(base, 4) + C2[1] * yz * coeff(base, 5) +
           C2[2] * (2.0 * zz - xx - yy) * coeff(base, 6) + C2[3] * xz * coeff(base, 7) +
           C2[4] * (xx - yy) * coeff(base, 8);
      if (u_sh_active > 9) {
        c += C3[0] * y * (3.0 * xx - yy) * coeff(base, 9) + C3[1] * xy * z * coeff(base, 10) +
             C3[2] * y * (4.0 * zz - xx - yy) * coeff(base, 11) +
             C3[3] * z * (2.0 * zz - 3.0 * xx - 3.0 * yy) * coeff(base, 12) +
             C3[4] * x * (4.0 * zz - xx - yy) * coeff(base, 13) +
             C3[5] * z * (xx - yy) * coeff(base, 14) +
             C3[6] * x * (xx - 3.0 * yy) * coeff(base, 15);
      }
    }
  }
  return c + 0.5;  // unclamped: the selection tint blends before the clamp (modes.cpp)
}

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= u_count) return;
  splats[3u * i] = vec4(0.0);
  vec3 mean = vec3(means[3u * i], means[3u * i + 1u], means[3u * i + 2u]);
  vec3 t = u_R * mean + u_t;
  if (!(t.z > u_near)) return;
  vec4 q = quats[i];
  float qn = length(q);
  if (!(qn > 1e-12)) return;
  q /= qn;
  float w = q.x, x = q.y, y = q.z, z = q.w;
  mat3 Rq = mat3(1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y),
                 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x),
                 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y));
  vec3 ls = vec3(log_scales[3u * i], log_scales[3u * i + 1u], log_scales[3u * i + 2u]);
  mat3 M = Rq * mat3(exp(ls.x), 0.0, 0.0, 0.0, exp(ls.y), 0.0, 0.0, 0.0, exp(ls.z));
  mat3 cov = M * transpose(M);
  float xr = t.x / t.z, yr = t.y / t.z;
  float txc = clamp(xr, -u_lim.x, u_lim.y) * t.z;
  float tyc = clamp(yr, -u_lim.z, u_lim.w) * t.z;
  float fx = u_intr.x, fy = u_intr.y;
  // J (2×3) as the first two columns of a GL mat3 (column-major: J[col][row]).
  mat3 J = mat3(fx / t.z, 0.0, 0.0, 0.0, fy / t.z, 0.0, -fx * txc / (t.z * t.z),
                -fy * tyc / (t.z * t.z), 0.0);
  mat3 T = J * u_R;
  mat3 S = T * cov * transpose(T);
  float A = S[0][0] + 0.3, B = S[1][0], C = S[1][1] + 0.3;
  float det = A * C - B * B;
  if (!(det > 0.0)) return;
  float u = fx * xr + u_intr.z, v = fy * yr + u_intr.w;
  float ex = 3.0 * sqrt(A), ey = 3.0 * sqrt(C);
  // Off-screen boxes are culled (the CPU rasterizer's 3σ box test, on pixel centres).
  if (u + ex < 0.5 || u - ex > u_size.x - 0.5 || v + ey < 0.5 || v - ey > u_size.y - 0.5) return;
  float opacity = 1.0 / (1.0 + exp(-opacity_logits[i]));
  vec4 tg = tags[i];
  vec3 colour;
  bool selected = u_show_selection != 0 && tg.z > 0.5;
  if (u_mode == 0) {
    colour = sh_colour(i, mean);
    colour = max(selected ? 0.5 * colour + 0.5 * vec3(1.0, 0.55, 0.1) : colour, vec3(0.0));
    selected = false;  // tinted already
  } else if (u_mode == 1) {
    colour = turbo((t.z - u_depth_range.x) / max(u_depth_range.y - u_depth_range.x, 1e-6));
  } else if (u_mode == 2) {
    int k = 0;
    if (ls.y < ls[k]) k = 1;
    if (ls.z < ls[k]) k = 2;
    vec3 n = u_R * Rq[k];
    if (dot(n, t) > 0.0) n = -n;
    colour = 0.5 * (n + 1.0);
  } else if (u_mode == 3) {
    colour = turbo(opacity);
  } else if (u_mode == 4) {
    float s = max(ls.x, max(ls.y, ls.z)) / log(10.0);
    colour = turbo((s - u_size_range.x) / max(u_size_range.y - u_size_range.x, 1e-6));
  } else if (u_mode == 5) {
    vec3 dim = 0.35 * max(coeff(i * uint(u_sh_k * 3), 0) * C0 + 0.5, vec3(0.0));
    colour = tg.x < 0.0 ? vec3(0.5)
           : tg.x < 0.5 ? dim
                        : turbo(0.9 - 0.8 * (min(tg.x, u_contribution_cap) - 1.0) /
                                                max(u_contribution_cap - 1.0, 1.0));
  } else {
    vec3 dim = 0.35 * max(coeff(i * uint(u_sh_k * 3), 0) * C0 + 0.5, vec3(0.0));
    colour = tg.y > 0.5 ? vec3(1.0, 0.1, 0.1) : dim;
  }
  if (selected) colour = 0.5 * colour + 0.5 * vec3(1.0, 0.55, 0.1);
  splats[3u * i] = vec4(u, v, ex, ey);
  splats[3u * i + 1u] = vec4(C / det, -B / det, A / det, opacity);
  splats[3u * i + 2u] = vec4(colour, t.z);
}
