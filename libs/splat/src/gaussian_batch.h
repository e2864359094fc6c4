#pragma once
// Per-Gaussian projection (forward) and its chain rule (backward) for 16 Gaussians at a time, one
// per SIMD lane, in float. The backward recomputes the forward quantities with the same code (so
// every decision — clamp, normal axis and flip, colour clamp — is bit-identical) instead of
// storing them. The brute-force reference (reference.cpp) is written independently in double.

#include <cstddef>
#include <cstdint>

#include "mvgsr/geometry/mesh.h"
#include "mvgsr/splat/rasterizer.h"
#include "simd16.h"

namespace mvgsr::splat::detail {

using simd::F;
using simd::M;

inline constexpr float kShC1 = 0.4886025119029199f;
inline constexpr float kShC2[5] = {1.0925484305920792f, -1.0925484305920792f, 0.31539156525252005f,
                                   -1.0925484305920792f, 0.5462742152960396f};
inline constexpr float kShC3[7] = {-0.5900435899266435f, 2.890611442640554f,   -0.4570457994644658f,
                                   0.3731763325901154f,  -0.4570457994644658f, 1.445305721320277f,
                                   -0.5900435899266435f};

/// The camera in float, with the tangent limits of the mean clamp used in J.
struct CameraF {
  float R[9];  // cam_from_world rotation W, row-major
  float t[3];
  float center[3];  // camera centre in world
  float fx, fy, cx, cy;
  int width, height;
  // tx/tz is clamped to [−lim_x_neg, lim_x_pos]: the frustum widened by 0.15·W/fx on each side
  // (3DGS's 1.3 × tan(fov/2) for a centred principal point).
  float lim_x_neg, lim_x_pos, lim_y_neg, lim_y_pos;
};

/// Everything the forward computes for 16 Gaussians (and the backward recomputes).
struct Batch {
  M valid;  // lane < count, in front of the near plane, unit quaternion defined, Σ2d positive
            // definite
  F tx, ty, tz, inv_tz;
  F txc, tyc;          // mean clamped for J
  M clamp_x, clamp_y;  // lanes where the clamp is active
  F qn[4], qnorm;      // normalised quaternion (w, x, y, z) and the input length
  F R[9];              // Gaussian rotation, row-major
  F s[3];              // scales
  F cov[6];            // Σ: xx xy xz yy yz zz
  F T[6];              // J·W, 2×3 row-major
  F A, B, C;           // Σ2d (dilated)
  F ca, cb, cc;        // conic
  F u, v;
  M axis0, axis1;  // smallest-scale axis is 0 / 1 (else 2)
  M flip;          // the normal was negated to face the camera
  F n[3];          // camera-space normal facing the camera
  F dist;          // −n·t
  F opacity;
  F dir[3], dir_len;  // unit (μ − camera centre) and its length
  F Y[16];            // SH basis at dir (first sh_coeff_count(degree) set)
  F color[3];
  M color_clamped[3];
  /// The SH coefficients project_colour loaded (transposed, [k·3 + c], k below the degree's
  /// count), kept for backward_batch.
  F sh[48];
};

inline void sh_basis(const F& x, const F& y, const F& z, int degree, F* Y) {
  using simd::set1;
  Y[0] = set1(kShC0);
  if (degree < 1) return;
  Y[1] = set1(-kShC1) * y;
  Y[2] = set1(kShC1) * z;
  Y[3] = set1(-kShC1) * x;
  if (degree < 2) return;
  const F xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
  Y[4] = set1(kShC2[0]) * xy;
  Y[5] = set1(kShC2[1]) * yz;
  Y[6] = set1(kShC2[2]) * (set1(2.0f) * zz - xx - yy);
  Y[7] = set1(kShC2[3]) * xz;
  Y[8] = set1(kShC2[4]) * (xx - yy);
  if (degree < 3) return;
  Y[9] = set1(kShC3[0]) * y * (set1(3.0f) * xx - yy);
  Y[10] = set1(kShC3[1]) * xy * z;
  Y[11] = set1(kShC3[2]) * y * (set1(4.0f) * zz - xx - yy);
  Y[12] = set1(kShC3[3]) * z * (set1(2.0f) * zz - set1(3.0f) * xx - set1(3.0f) * yy);
  Y[13] = set1(kShC3[4]) * x * (set1(4.0f) * zz - xx - yy);
  Y[14] = set1(kShC3[5]) * z * (xx - yy);
  Y[15] = set1(kShC3[6]) * x * (xx - set1(3.0f) * yy);
}

/// Σ_k e_k ∇Y_k at (x, y, z), treating x, y, z as independent (the normalisation comes after).
inline void sh_basis_grad(const F& x, const F& y, const F& z, int degree, const F* e, F* g) {
  using simd::set1;
  g[0] = set1(-kShC1) * e[3];
  g[1] = set1(-kShC1) * e[1];
  g[2] = set1(kShC1) * e[2];
  if (degree < 2) return;
  const F xx = x * x, yy = y * y, zz = z * z;
  const F two = set1(2.0f), three = set1(3.0f), four = set1(4.0f), six = set1(6.0f),
          eight = set1(8.0f);
  g[0] = g[0] + set1(kShC2[0]) * y * e[4] + set1(kShC2[2]) * (-two * x) * e[6] +
         set1(kShC2[3]) * z * e[7] + set1(kShC2[4]) * two * x * e[8];
  g[1] = g[1] + set1(kShC2[0]) * x * e[4] + set1(kShC2[1]) * z * e[5] +
         set1(kShC2[2]) * (-two * y) * e[6] + set1(kShC2[4]) * (-two * y) * e[8];
  g[2] = g[2] + set1(kShC2[1]) * y * e[5] + set1(kShC2[2]) * four * z * e[6] +
         set1(kShC2[3]) * x * e[7];
  if (degree < 3) return;
  g[0] = g[0] + set1(kShC3[0]) * six * x * y * e[9] + set1(kShC3[1]) * y * z * e[10] +
         set1(kShC3[2]) * (-two * x * y) * e[11] + set1(kShC3[3]) * (-six * x * z) * e[12] +
         set1(kShC3[4]) * (four * zz - three * xx - yy) * e[13] +
         set1(kShC3[5]) * two * x * z * e[14] + set1(kShC3[6]) * (three * xx - three * yy) * e[15];
  g[1] = g[1] + set1(kShC3[0]) * (three * xx - three * yy) * e[9] + set1(kShC3[1]) * x * z * e[10] +
         set1(kShC3[2]) * (four * zz - xx - three * yy) * e[11] +
         set1(kShC3[3]) * (-six * y * z) * e[12] + set1(kShC3[4]) * (-two * x * y) * e[13] +
         set1(kShC3[5]) * (-two * y * z) * e[14] + set1(kShC3[6]) * (-six * x * y) * e[15];
  g[2] = g[2] + set1(kShC3[1]) * x * y * e[10] + set1(kShC3[2]) * eight * y * z * e[11] +
         set1(kShC3[3]) * (six * zz - three * xx - three * yy) * e[12] +
         set1(kShC3[4]) * eight * x * z * e[13] + set1(kShC3[5]) * (xx - yy) * e[14];
}

/// Loads the SH coefficients of Gaussians [i0, i0 + count) transposed: out[k·3 + c] holds
/// coefficient k, channel c of each lane, for k < nk.
inline void load_sh(const GaussianSet& g, std::size_t i0, int count, int nk, F* out) {
  const int stride = g.coeffs() * 3;
  const int used = nk * 3;
  const float* base = g.sh.data() + i0 * static_cast<std::size_t>(stride);
  for (int b0 = 0; b0 < used; b0 += 16) {
    F m[16];
    const int width = std::min(16, stride - b0);
    for (int l = 0; l < 16; ++l)
      m[l] = l < count ? simd::load_first(base + static_cast<std::size_t>(l) * stride + b0, width)
                       : simd::zero();
    simd::transpose16(m);
    for (int j = 0; j < 16 && b0 + j < used; ++j) out[b0 + j] = m[j];
  }
}

/// Projects Gaussians [i0, i0 + count), count ≤ 16: everything but the colour (the 2D
/// footprint, validity, normal, plane distance, opacity). project_colour completes the batch;
/// the two are split so that a caller can skip the SH work of a batch none of whose Gaussians
/// reaches the image.
inline void project_geometry(const GaussianSet& g, std::size_t i0, int count, const CameraF& cam,
                             float near_plane, Batch& b) {
  using namespace simd;
  F mx, my, mz, l0, l1, l2, qw, qx, qy, qz;
  load_stride3(g.means.data() + 3 * i0, count, mx, my, mz);
  load_stride3(g.log_scales.data() + 3 * i0, count, l0, l1, l2);
  load_stride4(g.quats.data() + 4 * i0, count, qw, qx, qy, qz);
  const F logit = load_first(g.opacity_logits.data() + i0, count);
  const auto wr = [&](int k) { return set1(cam.R[k]); };
  // Camera-space mean.
  b.tx = fmadd(wr(0), mx, fmadd(wr(1), my, fmadd(wr(2), mz, set1(cam.t[0]))));
  b.ty = fmadd(wr(3), mx, fmadd(wr(4), my, fmadd(wr(5), mz, set1(cam.t[1]))));
  b.tz = fmadd(wr(6), mx, fmadd(wr(7), my, fmadd(wr(8), mz, set1(cam.t[2]))));
  M valid = mask_and(first_lanes(count), cmp_gt(b.tz, set1(near_plane)));
  // Keep invalid lanes finite-ish: use tz = 1 there.
  const F tz = select(valid, b.tz, set1(1.0f));
  b.inv_tz = set1(1.0f) / tz;
  // Rotation and scales.
  const F qq = qw * qw + qx * qx + qy * qy + qz * qz;
  b.qnorm = sqrt(qq);
  valid = mask_and(valid, cmp_gt(b.qnorm, set1(1e-12f)));
  const F inv_q = set1(1.0f) / select(valid, b.qnorm, set1(1.0f));
  const F w = qw * inv_q, x = qx * inv_q, y = qy * inv_q, z = qz * inv_q;
  b.qn[0] = w;
  b.qn[1] = x;
  b.qn[2] = y;
  b.qn[3] = z;
  const F one = set1(1.0f), two = set1(2.0f);
  b.R[0] = one - two * (y * y + z * z);
  b.R[1] = two * (x * y - w * z);
  b.R[2] = two * (x * z + w * y);
  b.R[3] = two * (x * y + w * z);
  b.R[4] = one - two * (x * x + z * z);
  b.R[5] = two * (y * z - w * x);
  b.R[6] = two * (x * z - w * y);
  b.R[7] = two * (y * z + w * x);
  b.R[8] = one - two * (x * x + y * y);
  b.s[0] = exp(l0);
  b.s[1] = exp(l1);
  b.s[2] = exp(l2);
  // M = R·diag(s), Σ = M Mᵀ.
  F Mm[9];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Mm[3 * r + c] = b.R[3 * r + c] * b.s[c];
  const auto mm = [&](int r1, int r2) {
    return fmadd(Mm[3 * r1], Mm[3 * r2],
                 fmadd(Mm[3 * r1 + 1], Mm[3 * r2 + 1], Mm[3 * r1 + 2] * Mm[3 * r2 + 2]));
  };
  b.cov[0] = mm(0, 0);
  b.cov[1] = mm(0, 1);
  b.cov[2] = mm(0, 2);
  b.cov[3] = mm(1, 1);
  b.cov[4] = mm(1, 2);
  b.cov[5] = mm(2, 2);
  // J with the mean clamped to the widened frustum, T = J W.
  const F xr = b.tx * b.inv_tz, yr = b.ty * b.inv_tz;
  const M cx_lo = cmp_lt(xr, set1(-cam.lim_x_neg)), cx_hi = cmp_gt(xr, set1(cam.lim_x_pos));
  const M cy_lo = cmp_lt(yr, set1(-cam.lim_y_neg)), cy_hi = cmp_gt(yr, set1(cam.lim_y_pos));
  b.clamp_x = mask_or(cx_lo, cx_hi);
  b.clamp_y = mask_or(cy_lo, cy_hi);
  b.txc = select(cx_lo, set1(-cam.lim_x_neg) * tz, select(cx_hi, set1(cam.lim_x_pos) * tz, b.tx));
  b.tyc = select(cy_lo, set1(-cam.lim_y_neg) * tz, select(cy_hi, set1(cam.lim_y_pos) * tz, b.ty));
  const F inv_tz2 = b.inv_tz * b.inv_tz;
  const F J00 = set1(cam.fx) * b.inv_tz, J02 = -(set1(cam.fx) * b.txc * inv_tz2);
  const F J11 = set1(cam.fy) * b.inv_tz, J12 = -(set1(cam.fy) * b.tyc * inv_tz2);
  for (int c = 0; c < 3; ++c) {
    b.T[c] = fmadd(J00, wr(c), J02 * wr(6 + c));
    b.T[3 + c] = fmadd(J11, wr(3 + c), J12 * wr(6 + c));
  }
  // Σ2d = T Σ Tᵀ + 0.3 I.
  const auto cv = [&](int r, int c) {
    static constexpr int kIdx[9] = {0, 1, 2, 1, 3, 4, 2, 4, 5};
    return b.cov[kIdx[3 * r + c]];
  };
  F P[6];  // T·Σ
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c)
      P[3 * r + c] =
          fmadd(b.T[3 * r], cv(0, c), fmadd(b.T[3 * r + 1], cv(1, c), b.T[3 * r + 2] * cv(2, c)));
  b.A = fmadd(P[0], b.T[0], fmadd(P[1], b.T[1], P[2] * b.T[2])) + set1(kDilation);
  b.B = fmadd(P[0], b.T[3], fmadd(P[1], b.T[4], P[2] * b.T[5]));
  b.C = fmadd(P[3], b.T[3], fmadd(P[4], b.T[4], P[5] * b.T[5])) + set1(kDilation);
  const F det = b.A * b.C - b.B * b.B;
  valid = mask_and(valid, cmp_gt(det, zero()));
  const F inv_det = one / select(valid, det, one);
  b.ca = b.C * inv_det;
  b.cb = -(b.B * inv_det);
  b.cc = b.A * inv_det;
  b.u = fmadd(set1(cam.fx), xr, set1(cam.cx));
  b.v = fmadd(set1(cam.fy), yr, set1(cam.cy));
  valid = mask_and(valid, mask_and(mask_and(finite(b.u), finite(b.v)),
                                   mask_and(finite(b.ca), mask_and(finite(b.cb), finite(b.cc)))));
  b.valid = valid;
  // Normal: the axis of the smallest scale, flipped to face the camera.
  b.axis0 = mask_and(cmp_le(l0, l1), cmp_le(l0, l2));
  b.axis1 = mask_andnot(cmp_le(l1, l2), b.axis0);
  F nw[3];
  for (int r = 0; r < 3; ++r)
    nw[r] = select(b.axis0, b.R[3 * r], select(b.axis1, b.R[3 * r + 1], b.R[3 * r + 2]));
  F nc[3];
  for (int r = 0; r < 3; ++r)
    nc[r] = fmadd(wr(3 * r), nw[0], fmadd(wr(3 * r + 1), nw[1], wr(3 * r + 2) * nw[2]));
  const F ndt = fmadd(nc[0], b.tx, fmadd(nc[1], b.ty, nc[2] * b.tz));
  b.flip = cmp_gt(ndt, zero());
  for (int r = 0; r < 3; ++r) b.n[r] = select(b.flip, -nc[r], nc[r]);
  b.dist = -fmadd(b.n[0], b.tx, fmadd(b.n[1], b.ty, b.n[2] * b.tz));
  b.opacity = one / (one + exp(-logit));
}

/// The colour of a batch project_geometry projected: SH at the view direction.
inline void project_colour(const GaussianSet& g, std::size_t i0, int count, const CameraF& cam,
                           int degree, Batch& b) {
  using namespace simd;
  F mx, my, mz;
  load_stride3(g.means.data() + 3 * i0, count, mx, my, mz);
  const F one = set1(1.0f);
  const M valid = b.valid;
  const F dx = mx - set1(cam.center[0]), dy = my - set1(cam.center[1]),
          dz = mz - set1(cam.center[2]);
  b.dir_len = sqrt(dx * dx + dy * dy + dz * dz);
  const F inv_len = one / select(valid, b.dir_len, one);
  b.dir[0] = dx * inv_len;
  b.dir[1] = dy * inv_len;
  b.dir[2] = dz * inv_len;
  sh_basis(b.dir[0], b.dir[1], b.dir[2], degree, b.Y);
  const int nk = sh_coeff_count(degree);
  load_sh(g, i0, count, nk, b.sh);
  for (int c = 0; c < 3; ++c) {
    F acc = set1(0.5f);
    for (int k = 0; k < nk; ++k) acc = fmadd(b.Y[k], b.sh[3 * k + c], acc);
    b.color_clamped[c] = cmp_lt(acc, zero());
    b.color[c] = max(acc, zero());
  }
}

/// project_geometry then project_colour.
inline void project_batch(const GaussianSet& g, std::size_t i0, int count, const CameraF& cam,
                          float near_plane, int degree, Batch& b) {
  project_geometry(g, i0, count, cam, near_plane, b);
  project_colour(g, i0, count, cam, degree, b);
}

/// Per-Gaussian sums over pixels produced by the backward blend kernel (lanes = Gaussians).
struct BatchSums {
  F s_dx, s_dy, s_xx, s_xy, s_yy;  // Σ ∂L/∂power · (dx, dy, dx², dx·dy, dy²), dx = u − px
  F abs_u, abs_v;                  // Σ |∂L_p/∂u|, Σ |∂L_p/∂v|
  F d_og;                          // Σ ∂L/∂(o·G) · G
  F d_color[3], d_normal[3], d_dist, d_depth;
};

/// Parameter gradients of a batch (lanes = Gaussians); SH as [k·3 + c].
struct BatchGrads {
  F mean[3], log_scale[3], quat[4], logit, mean2d[2], mean2d_abs[2];
  F sh[48];
};

/// Chain rule from the pixel sums to the parameters for a projected batch. Invalid lanes are zero.
inline void backward_batch(const CameraF& cam, int degree, const Batch& b, const BatchSums& s,
                           BatchGrads& out) {
  using namespace simd;
  const F zero_v = zero(), half = set1(0.5f), two = set1(2.0f);
  const auto wr = [&](int k) { return set1(cam.R[k]); };
  // Conic and mean gradients; ∂power/∂u = −(a dx + b dy).
  const F dL_du = -(fmadd(b.ca, s.s_dx, b.cb * s.s_dy));
  const F dL_dv = -(fmadd(b.cb, s.s_dx, b.cc * s.s_dy));
  const F ga = -(half * s.s_xx), gb = -s.s_xy, gc = -(half * s.s_yy);
  out.mean2d[0] = dL_du;
  out.mean2d[1] = dL_dv;
  out.mean2d_abs[0] = s.abs_u;
  out.mean2d_abs[1] = s.abs_v;
  // ∂L/∂Σ2d = −K G_K K with K the conic and G_K = [[ga, gb/2], [gb/2, gc]] (full-matrix form).
  const F gb2 = half * gb;
  const F KG00 = fmadd(b.ca, ga, b.cb * gb2), KG01 = fmadd(b.ca, gb2, b.cb * gc);
  const F KG10 = fmadd(b.cb, ga, b.cc * gb2), KG11 = fmadd(b.cb, gb2, b.cc * gc);
  const F g00 = -fmadd(KG00, b.ca, KG01 * b.cb);
  const F g01 = -fmadd(KG00, b.cb, KG01 * b.cc);
  const F g11 = -fmadd(KG10, b.cb, KG11 * b.cc);
  // U = G2·T (2×3); ∂L/∂Σ = Tᵀ U; ∂L/∂T = 2 U Σ.
  F U[6];
  for (int c = 0; c < 3; ++c) {
    U[c] = fmadd(g00, b.T[c], g01 * b.T[3 + c]);
    U[3 + c] = fmadd(g01, b.T[c], g11 * b.T[3 + c]);
  }
  F G3[9];
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) G3[3 * j + k] = fmadd(b.T[j], U[k], b.T[3 + j] * U[3 + k]);
  static constexpr int kIdx[9] = {0, 1, 2, 1, 3, 4, 2, 4, 5};
  F GT[6];
  for (int r = 0; r < 2; ++r)
    for (int k = 0; k < 3; ++k)
      GT[3 * r + k] =
          two * fmadd(U[3 * r], b.cov[kIdx[k]],
                      fmadd(U[3 * r + 1], b.cov[kIdx[3 + k]], U[3 * r + 2] * b.cov[kIdx[6 + k]]));
  // ∂L/∂J = ∂L/∂T · Wᵀ: entries (0,0), (0,2), (1,1), (1,2).
  const auto gj = [&](int r, int c) {
    return fmadd(GT[3 * r], wr(3 * c),
                 fmadd(GT[3 * r + 1], wr(3 * c + 1), GT[3 * r + 2] * wr(3 * c + 2)));
  };
  const F GJ00 = gj(0, 0), GJ02 = gj(0, 2), GJ11 = gj(1, 1), GJ12 = gj(1, 2);
  const F fx = set1(cam.fx), fy = set1(cam.fy);
  const F inv_tz = b.inv_tz, inv_tz2 = inv_tz * inv_tz, inv_tz3 = inv_tz2 * inv_tz;
  F dt[3];
  dt[0] = dL_du * fx * inv_tz + select(b.clamp_x, zero_v, -(GJ02 * fx * inv_tz2));
  dt[1] = dL_dv * fy * inv_tz + select(b.clamp_y, zero_v, -(GJ12 * fy * inv_tz2));
  // J02 = −fx·txc/tz²: txc = tx (∂/∂tz = 2 fx tx/tz³) or txc = L·tz (∂/∂tz = fx L/tz² = fx
  // txc/tz³).
  const F kx = select(b.clamp_x, set1(1.0f), two), ky = select(b.clamp_y, set1(1.0f), two);
  dt[2] = -(dL_du * fx * b.tx * inv_tz2) - dL_dv * fy * b.ty * inv_tz2 - GJ00 * fx * inv_tz2 -
          GJ11 * fy * inv_tz2 + GJ02 * fx * b.txc * inv_tz3 * kx + GJ12 * fy * b.tyc * inv_tz3 * ky;
  // Normal, plane distance d = −n·t, expected depth t_z.
  const F t3[3] = {b.tx, b.ty, b.tz};
  F dn[3];
  for (int r = 0; r < 3; ++r) {
    dn[r] = s.d_normal[r] - s.d_dist * t3[r];
    dt[r] = dt[r] - s.d_dist * b.n[r];
  }
  dt[2] = dt[2] + s.d_depth;
  // Σ = M Mᵀ, M = R diag(s): ∂L/∂M = 2 G3 M.
  F Mm[9], GM[9];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) Mm[3 * r + c] = b.R[3 * r + c] * b.s[c];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      GM[3 * r + c] =
          two * fmadd(G3[3 * r], Mm[c], fmadd(G3[3 * r + 1], Mm[3 + c], G3[3 * r + 2] * Mm[6 + c]));
  F GR[9];
  for (int c = 0; c < 3; ++c) {
    out.log_scale[c] =
        fmadd(b.R[c], GM[c], fmadd(b.R[3 + c], GM[3 + c], b.R[6 + c] * GM[6 + c])) * b.s[c];
    for (int r = 0; r < 3; ++r) GR[3 * r + c] = GM[3 * r + c] * b.s[c];
  }
  // The normal is ±(column `axis` of R) in camera space: ∂L/∂R[:, axis] += ±Wᵀ ∂L/∂n.
  F gn[3];
  for (int r = 0; r < 3; ++r) {
    const F wt = fmadd(wr(r), dn[0], fmadd(wr(3 + r), dn[1], wr(6 + r) * dn[2]));
    gn[r] = select(b.flip, -wt, wt);
  }
  const M axis2 = mask_not(mask_or(b.axis0, b.axis1));
  for (int r = 0; r < 3; ++r) {
    GR[3 * r] = GR[3 * r] + zero_unless(b.axis0, gn[r]);
    GR[3 * r + 1] = GR[3 * r + 1] + zero_unless(b.axis1, gn[r]);
    GR[3 * r + 2] = GR[3 * r + 2] + zero_unless(axis2, gn[r]);
  }
  // Rotation → unit quaternion → raw quaternion.
  const F w = b.qn[0], x = b.qn[1], y = b.qn[2], z = b.qn[3];
  const auto G = [&](int r, int c) { return GR[3 * r + c]; };
  F gq[4];
  gq[0] =
      two * (-(z * G(0, 1)) + y * G(0, 2) + z * G(1, 0) - x * G(1, 2) - y * G(2, 0) + x * G(2, 1));
  gq[1] = two * (y * G(0, 1) + z * G(0, 2) + y * G(1, 0) - two * x * G(1, 1) - w * G(1, 2) +
                 z * G(2, 0) + w * G(2, 1) - two * x * G(2, 2));
  gq[2] = two * (-(two * y * G(0, 0)) + x * G(0, 1) + w * G(0, 2) + x * G(1, 0) + z * G(1, 2) -
                 w * G(2, 0) + z * G(2, 1) - two * y * G(2, 2));
  gq[3] = two * (-(two * z * G(0, 0)) - w * G(0, 1) + x * G(0, 2) + w * G(1, 0) -
                 two * z * G(1, 1) + y * G(1, 2) + x * G(2, 0) + y * G(2, 1));
  const F qdot = fmadd(w, gq[0], fmadd(x, gq[1], fmadd(y, gq[2], z * gq[3])));
  const F inv_q = set1(1.0f) / select(b.valid, b.qnorm, set1(1.0f));
  for (int k = 0; k < 4; ++k) out.quat[k] = (gq[k] - b.qn[k] * qdot) * inv_q;
  out.logit = s.d_og * b.opacity * (set1(1.0f) - b.opacity);
  // Mean: camera-space part, then the SH view direction.
  F dmu[3];
  for (int r = 0; r < 3; ++r)
    dmu[r] = fmadd(wr(r), dt[0], fmadd(wr(3 + r), dt[1], wr(6 + r) * dt[2]));
  const int nk = sh_coeff_count(degree);
  F gcol[3];
  for (int c = 0; c < 3; ++c) gcol[c] = select(b.color_clamped[c], zero_v, s.d_color[c]);
  for (int k = 0; k < 48; ++k) out.sh[k] = zero_v;
  for (int k = 0; k < nk; ++k)
    for (int c = 0; c < 3; ++c) out.sh[3 * k + c] = b.Y[k] * gcol[c];
  if (degree > 0) {
    F e[16];
    const F* sh = b.sh;  // project_colour's load
    for (int k = 0; k < nk; ++k)
      e[k] = fmadd(gcol[0], sh[3 * k], fmadd(gcol[1], sh[3 * k + 1], gcol[2] * sh[3 * k + 2]));
    F gd[3];
    sh_basis_grad(b.dir[0], b.dir[1], b.dir[2], degree, e, gd);
    const F ddot = fmadd(b.dir[0], gd[0], fmadd(b.dir[1], gd[1], b.dir[2] * gd[2]));
    const F inv_len = set1(1.0f) / select(b.valid, b.dir_len, set1(1.0f));
    for (int r = 0; r < 3; ++r) dmu[r] = dmu[r] + (gd[r] - b.dir[r] * ddot) * inv_len;
  }
  // Zero the invalid lanes (culled Gaussians, lanes past the end).
  const M v = b.valid;
  for (int r = 0; r < 3; ++r) {
    out.mean[r] = zero_unless(v, dmu[r]);
    out.log_scale[r] = zero_unless(v, out.log_scale[r]);
  }
  for (int k = 0; k < 4; ++k) out.quat[k] = zero_unless(v, out.quat[k]);
  out.logit = zero_unless(v, out.logit);
  for (int k = 0; k < 2; ++k) {
    out.mean2d[k] = zero_unless(v, out.mean2d[k]);
    out.mean2d_abs[k] = zero_unless(v, out.mean2d_abs[k]);
  }
  for (int k = 0; k < 3 * nk; ++k) out.sh[k] = zero_unless(v, out.sh[k]);
}

}  // namespace mvgsr::splat::detail
