#include "mvgsr/train/multiview.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <memory>
#include <span>
#include <string>
#include <type_traits>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "mvgsr/core/parallel.h"

namespace mvgsr::train {

namespace {

/// Points at or behind this camera z (scene units) are not projected.
constexpr double kMinCameraZ = 1e-9;
/// Centres per parallel work item of the photometric loss (one scratch buffer each).
constexpr std::int64_t kSamplesPerBlock = 256;

/// The fixed matrices of one (reference, neighbour) pair.
struct PairGeometry {
  Mat3 K_r_inv;
  Mat3 R_rel;
  Vec3 t_rel;
  Mat3 M0;       ///< K_n R_rel K_r⁻¹: H = M0 − kn_t (K_r⁻ᵀ N)ᵀ / D
  Vec3 kn_t;     ///< K_n t_rel
  Mat3 kn_rrel;  ///< K_n R_rel
  Mat3 B;        ///< K_r R_relᵀ K_n⁻¹: back-projected neighbour pixel → reference pixel
  Vec3 c;        ///< K_r R_relᵀ t_rel
};

PairGeometry make_pair_geometry(const Camera& ref, const Camera& nb) {
  PairGeometry g;
  const Mat3 K_r = ref.intrinsics.K(), K_n = nb.intrinsics.K();
  g.K_r_inv = K_r.inverse();
  const Mat3 K_n_inv = K_n.inverse();
  g.R_rel = nb.cam_from_world.R * ref.cam_from_world.R.transpose();
  g.t_rel = -g.R_rel * ref.cam_from_world.t + nb.cam_from_world.t;
  g.M0 = K_n * g.R_rel * g.K_r_inv;
  g.kn_t = K_n * g.t_rel;
  g.kn_rrel = K_n * g.R_rel;
  g.B = K_r * g.R_rel.transpose() * K_n_inv;
  g.c = K_r * g.R_rel.transpose() * g.t_rel;
  return g;
}

/// The four pixels and weights of a bilinear sample.
struct Bilinear {
  int x0 = 0, y0 = 0;  ///< top-left tap; the others are +1 in x and/or y
  double fx = 0, fy = 0;
};

/// Taps for continuous coordinates (u, v); false outside [0.5, w − 0.5] × [0.5, h − 0.5]
/// (requires w, h ≥ 2). On the last row/column the tap is moved in by one with weight 1.
inline bool bilinear_taps(double u, double v, int w, int h, Bilinear& b) {
  const double x = u - 0.5, y = v - 0.5;
  if (!(x >= 0 && y >= 0 && x <= w - 1 && y <= h - 1)) return false;  // also rejects NaN
  b.x0 = std::min(static_cast<int>(x), w - 2);
  b.y0 = std::min(static_cast<int>(y), h - 2);
  b.fx = x - b.x0;
  b.fy = y - b.y0;
  return true;
}

/// Forward–backward reprojection of one reference pixel centre and the derivatives of e.
struct Reprojection {
  double error = 0;   ///< e, pixels
  Bilinear taps;      ///< where the neighbour depth was sampled
  double de_dzr = 0;  ///< ∂e/∂Z_r
  double de_dzn = 0;  ///< ∂e/∂(sampled neighbour depth); times the tap weights for each tap
};

/// False when the pixel cannot be reprojected (behind a camera, outside the neighbour, a neighbour
/// depth tap ≤ 0 or not finite). The chain rule is written out inline.
bool reproject(const PairGeometry& g, double px, double py, double zr, const ImageF& nb_depth,
               Reprojection& out) {
  const Vec3 s = g.K_r_inv * Vec3(px, py, 1.0);  // ray with z = 1
  // Neighbour homogeneous pixel U = K_n (R_rel Z_r s + t_rel) = Z_r a + K_n t_rel.
  const Vec3 a = g.kn_rrel * s;
  const Vec3 U = zr * a + g.kn_t;
  if (!(U.z() > kMinCameraZ)) return false;
  const double pnx = U.x() / U.z(), pny = U.y() / U.z();
  Bilinear& t = out.taps;
  if (!bilinear_taps(pnx, pny, nb_depth.width(), nb_depth.height(), t)) return false;
  const double z00 = nb_depth.at(t.x0, t.y0), z10 = nb_depth.at(t.x0 + 1, t.y0);
  const double z01 = nb_depth.at(t.x0, t.y0 + 1), z11 = nb_depth.at(t.x0 + 1, t.y0 + 1);
  if (!(z00 > 0 && z10 > 0 && z01 > 0 && z11 > 0) ||
      !std::isfinite(z00 + z10 + z01 + z11))  // NaN fails the first test, inf the second
    return false;
  const double zn =
      (1 - t.fy) * ((1 - t.fx) * z00 + t.fx * z10) + t.fy * ((1 - t.fx) * z01 + t.fx * z11);
  const double dzn_du = (1 - t.fy) * (z10 - z00) + t.fy * (z11 - z01);
  const double dzn_dv = (1 - t.fx) * (z01 - z00) + t.fx * (z11 - z10);
  // Back in the reference: V = K_r R_relᵀ (Z_n K_n⁻¹ q − t_rel) = Z_n B q − c, q = (p_n, 1).
  const Vec3 q(pnx, pny, 1.0);
  const Vec3 Bq = g.B * q;
  const Vec3 V = zn * Bq - g.c;
  if (!(V.z() > kMinCameraZ)) return false;
  const double rx = V.x() / V.z() - px, ry = V.y() / V.z() - py;
  const double e = std::sqrt(rx * rx + ry * ry);
  out.error = e;
  if (!(e > 0)) {  // |·| has no derivative at 0; use 0 there
    out.de_dzr = out.de_dzn = 0;
    return std::isfinite(e);
  }
  // g_v = ∂e/∂V.
  const double ex = rx / e, ey = ry / e;
  const Vec3 gv(ex / V.z(), ey / V.z(), -(ex * V.x() + ey * V.y()) / (V.z() * V.z()));
  out.de_dzn = gv.dot(Bq);
  // ∂e/∂p_n: through q in V (Z_n B columns 0, 1) and through the sampled depth's slope.
  const Vec3 Btg = g.B.transpose() * gv;
  const double de_dpnx = zn * Btg.x() + out.de_dzn * dzn_du;
  const double de_dpny = zn * Btg.y() + out.de_dzn * dzn_dv;
  // ∂p_n/∂Z_r from U = Z_r a + K_n t_rel.
  const double dpnx_dzr = (a.x() * U.z() - U.x() * a.z()) / (U.z() * U.z());
  const double dpny_dzr = (a.y() * U.z() - U.y() * a.z()) / (U.z() * U.z());
  out.de_dzr = de_dpnx * dpnx_dzr + de_dpny * dpny_dzr;
  return true;
}

/// reproject() without the derivatives (the photometric loss needs e only): the same
/// arithmetic in the same order up to e, so the same e and the same outcome.
bool reprojection_error(const PairGeometry& g, double px, double py, double zr,
                        const ImageF& nb_depth, double& error) {
  const Vec3 s = g.K_r_inv * Vec3(px, py, 1.0);
  const Vec3 a = g.kn_rrel * s;
  const Vec3 U = zr * a + g.kn_t;
  if (!(U.z() > kMinCameraZ)) return false;
  const double pnx = U.x() / U.z(), pny = U.y() / U.z();
  Bilinear t;
  if (!bilinear_taps(pnx, pny, nb_depth.width(), nb_depth.height(), t)) return false;
  const double z00 = nb_depth.at(t.x0, t.y0), z10 = nb_depth.at(t.x0 + 1, t.y0);
  const double z01 = nb_depth.at(t.x0, t.y0 + 1), z11 = nb_depth.at(t.x0 + 1, t.y0 + 1);
  if (!(z00 > 0 && z10 > 0 && z01 > 0 && z11 > 0) || !std::isfinite(z00 + z10 + z01 + z11))
    return false;
  const double zn =
      (1 - t.fy) * ((1 - t.fx) * z00 + t.fx * z10) + t.fy * ((1 - t.fx) * z01 + t.fx * z11);
  const Vec3 Bq = g.B * Vec3(pnx, pny, 1.0);
  const Vec3 V = zn * Bq - g.c;
  if (!(V.z() > kMinCameraZ)) return false;
  const double rx = V.x() / V.z() - px, ry = V.y() / V.z() - py;
  error = std::sqrt(rx * rx + ry * ry);
  return !std::isnan(error);  // as reproject(): an infinite e reprojects (and counts as occluded)
}

#if defined(__AVX512F__) && defined(__AVX512DQ__)
/// reprojection_error() on 8 pixels (xs[0..8)) of reference row y at once, in double: the same
/// formulas and tests, lane by lane (all tests evaluated, their failures combined). Returns the
/// lanes that reproject; e in `error` (meaningless in the others). zr_row: the row's planar
/// depth.
__mmask8 reprojection_error8(const PairGeometry& g, const std::int32_t* xs, int y,
                             const float* zr_row, const ImageF& nb_depth, double* error) {
  const auto c = [](double v) { return _mm512_set1_pd(v); };
  const auto mul = [](__m512d a, __m512d b) { return _mm512_mul_pd(a, b); };
  const auto add = [](__m512d a, __m512d b) { return _mm512_add_pd(a, b); };
  const auto sub = [](__m512d a, __m512d b) { return _mm512_sub_pd(a, b); };
  // r = M (a, b, 1): one row of a 3×3 matrix times (a, b, 1).
  const auto row3 = [&](const Mat3& M, int r, __m512d a, __m512d b) {
    return add(add(mul(c(M(r, 0)), a), mul(c(M(r, 1)), b)), c(M(r, 2)));
  };
  const __m256i xi = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(xs));
  const __m512d px = add(_mm512_cvtepi32_pd(xi), c(0.5));
  const __m512d py = c(y + 0.5);
  const __m512d zr = _mm512_cvtps_pd(_mm256_i32gather_ps(zr_row, xi, 4));
  // s = K_r⁻¹ (px, py, 1); U = Z_r K_n R_rel s + K_n t_rel.
  const __m512d sx = row3(g.K_r_inv, 0, px, py), sy = row3(g.K_r_inv, 1, px, py);
  const __m512d sz = row3(g.K_r_inv, 2, px, py);
  const auto arow = [&](int r) {
    return add(add(mul(c(g.kn_rrel(r, 0)), sx), mul(c(g.kn_rrel(r, 1)), sy)),
               mul(c(g.kn_rrel(r, 2)), sz));
  };
  const __m512d Ux = add(mul(zr, arow(0)), c(g.kn_t.x()));
  const __m512d Uy = add(mul(zr, arow(1)), c(g.kn_t.y()));
  const __m512d Uz = add(mul(zr, arow(2)), c(g.kn_t.z()));
  __mmask8 ok = _mm512_cmp_pd_mask(Uz, c(kMinCameraZ), _CMP_GT_OQ);
  const __m512d pnx = _mm512_div_pd(Ux, Uz), pny = _mm512_div_pd(Uy, Uz);
  // bilinear_taps: inside [0, w − 1] × [0, h − 1] after −0.5 (NaN fails), x0 = min(⌊x⌋, w − 2).
  const int nw = nb_depth.width(), nh = nb_depth.height();
  const __m512d tx = sub(pnx, c(0.5)), ty = sub(pny, c(0.5));
  ok &= _mm512_cmp_pd_mask(tx, c(0), _CMP_GE_OQ) & _mm512_cmp_pd_mask(ty, c(0), _CMP_GE_OQ) &
        _mm512_cmp_pd_mask(tx, c(nw - 1), _CMP_LE_OQ) &
        _mm512_cmp_pd_mask(ty, c(nh - 1), _CMP_LE_OQ);
  // Lanes that failed read tap (0, 0): every load stays in bounds.
  const __m512d txs = _mm512_maskz_mov_pd(ok, tx), tys = _mm512_maskz_mov_pd(ok, ty);
  const __m256i x0 = _mm256_min_epi32(_mm512_cvttpd_epi32(txs), _mm256_set1_epi32(nw - 2));
  const __m256i y0 = _mm256_min_epi32(_mm512_cvttpd_epi32(tys), _mm256_set1_epi32(nh - 2));
  const __m512d fx = sub(txs, _mm512_cvtepi32_pd(x0)), fy = sub(tys, _mm512_cvtepi32_pd(y0));
  const __m256i tap = _mm256_add_epi32(_mm256_mullo_epi32(y0, _mm256_set1_epi32(nw)), x0);
  const float* d = nb_depth.data().data();
  const __m512d z00 = _mm512_cvtps_pd(_mm256_i32gather_ps(d, tap, 4));
  const __m512d z10 = _mm512_cvtps_pd(_mm256_i32gather_ps(d + 1, tap, 4));
  const __m512d z01 = _mm512_cvtps_pd(_mm256_i32gather_ps(d + nw, tap, 4));
  const __m512d z11 = _mm512_cvtps_pd(_mm256_i32gather_ps(d + nw + 1, tap, 4));
  const __m512d zsum = add(add(z00, z10), add(z01, z11));
  ok &= _mm512_cmp_pd_mask(z00, c(0), _CMP_GT_OQ) & _mm512_cmp_pd_mask(z10, c(0), _CMP_GT_OQ) &
        _mm512_cmp_pd_mask(z01, c(0), _CMP_GT_OQ) & _mm512_cmp_pd_mask(z11, c(0), _CMP_GT_OQ) &
        _mm512_cmp_pd_mask(sub(zsum, zsum), c(0), _CMP_EQ_OQ);  // finite
  const __m512d ofx = sub(c(1), fx), ofy = sub(c(1), fy);
  const __m512d zn =
      add(mul(ofy, add(mul(ofx, z00), mul(fx, z10))), mul(fy, add(mul(ofx, z01), mul(fx, z11))));
  // V = Z_n B (p_n, 1) − c, back in the reference.
  const __m512d Vx = sub(mul(zn, row3(g.B, 0, pnx, pny)), c(g.c.x()));
  const __m512d Vy = sub(mul(zn, row3(g.B, 1, pnx, pny)), c(g.c.y()));
  const __m512d Vz = sub(mul(zn, row3(g.B, 2, pnx, pny)), c(g.c.z()));
  ok &= _mm512_cmp_pd_mask(Vz, c(kMinCameraZ), _CMP_GT_OQ);
  const __m512d rx = sub(_mm512_div_pd(Vx, Vz), px), ry = sub(_mm512_div_pd(Vy, Vz), py);
  const __m512d e = _mm512_sqrt_pd(add(mul(rx, rx), mul(ry, ry)));
  ok &= _mm512_cmp_pd_mask(e, e, _CMP_ORD_Q);  // as reproject(): not NaN
  _mm512_storeu_pd(error, e);
  return ok;
}
#endif

/// Grey plane of a 1- or 3-channel image (0.299 R + 0.587 G + 0.114 B), rows in parallel.
std::vector<float> grey_plane(const ImageF& img, int threads) {
  std::vector<float> g(img.pixel_count());
  const auto d = img.data();
  const auto w = static_cast<std::size_t>(img.width());
  const bool rgb = img.channels() == 3;
  parallel_for(
      img.height(), threads,
      [&](std::int64_t y) {
        const std::size_t i0 = static_cast<std::size_t>(y) * w;
        for (std::size_t i = i0; i < i0 + w; ++i)
          g[i] = rgb ? static_cast<float>(0.299 * d[3 * i] + 0.587 * d[3 * i + 1] +
                                          0.114 * d[3 * i + 2])
                     : d[i];
      },
      16);
  return g;
}

Result<void> check_size(const ImageF& img, int w, int h, int channels, const char* what) {
  if (img.width() != w || img.height() != h || img.channels() != channels)
    return fail(ErrorCode::kInconsistent, std::string(what) + " is " + std::to_string(img.width()) +
                                              "x" + std::to_string(img.height()) + "x" +
                                              std::to_string(img.channels()) + ", expected " +
                                              std::to_string(w) + "x" + std::to_string(h) + "x" +
                                              std::to_string(channels));
  return ok();
}

Result<void> check_mask(const ImageU8* m, int w, int h, const char* what) {
  if (m && (m->width() != w || m->height() != h || m->channels() != 1))
    return fail(ErrorCode::kInconsistent, std::string(what) + " does not match its image size");
  return ok();
}

Result<void> check_photo(const MultiViewFrame& f, const char* what) {
  const auto& K = f.camera.intrinsics;
  if (f.image.width() != K.width || f.image.height() != K.height ||
      (f.image.channels() != 1 && f.image.channels() != 3))
    return fail(ErrorCode::kInconsistent,
                std::string(what) + " image must have its camera's size and 1 or 3 channels");
  return check_mask(f.ignore_mask, K.width, K.height, what);
}

/// Reference-side validity of a pixel for both losses (mask, alpha, planar depth).
inline bool reference_pixel_ok(const splat::ForwardOutput& r, const ImageU8* ignore, int x, int y,
                               double min_alpha) {
  if (ignore && ignore->at(x, y)) return false;
  const float z = r.depth.at(x, y);
  return r.alpha.at(x, y) >= min_alpha && z > 0 && std::isfinite(z);
}

/// Per-sample slot of the photometric loss.
enum class SampleStatus : std::uint8_t { kUsed, kOutside, kMasked, kLowVariance, kPoorMatch };
struct SampleSlot {
  double loss = 0;  ///< w (1 − NCC)
  double g_n[3] = {0, 0, 0};
  double g_d = 0;
  SampleStatus status = SampleStatus::kOutside;
};

/// A point count is padded to a multiple of this (16 floats or 8 doubles: one 64-byte vector).
constexpr std::size_t kPad = 16;

/// Offsets of one patch's points, padded to a multiple of kPad with weight-0 copies of the
/// first point, so that every per-point loop runs over whole vectors. T: the kernel's scalar.
template <class T>
struct PatchLayout {
  std::size_t points = 0, padded = 0;  ///< ⌈patch_size / step⌉² real points; padded to kPad
  std::vector<T> dx, dy, weight;  ///< offset from the centre; 1 for a real point, 0 for padding
  std::vector<std::int64_t> ref_offset;  ///< dy · w + dx of each real point (reference grey)

  PatchLayout(int patch_size, int step, int w) {
    const int half = patch_size / 2;
    const int side = (2 * half) / step + 1;
    points = static_cast<std::size_t>(side) * side;
    padded = (points + kPad - 1) / kPad * kPad;
    dx.assign(padded, static_cast<T>(-half)), dy.assign(padded, static_cast<T>(-half));
    weight.assign(padded, T(0));
    ref_offset.assign(points, 0);
    std::size_t k = 0;
    for (int oy = -half; oy <= half; oy += step)
      for (int ox = -half; ox <= half; ox += step, ++k) {
        dx[k] = static_cast<T>(ox), dy[k] = static_cast<T>(oy), weight[k] = T(1);
        ref_offset[k] = static_cast<std::int64_t>(oy) * w + ox;
      }
  }
};

/// The neighbour's grey plane and, when it has an ignore mask, whether any of the four bilinear
/// taps with top-left (x, y) is ignored (one byte per top-left tap, so one load per point).
struct NeighbourTaps {
  const float* grey;
  std::vector<std::uint8_t> masked;  ///< empty without a mask
  int w, h;
};

std::vector<std::uint8_t> tap_mask_image(const ImageU8* m) {
  std::vector<std::uint8_t> out;
  if (!m) return out;
  const int w = m->width(), h = m->height();
  out.assign(static_cast<std::size_t>(w) * h, 0);
  for (int y = 0; y + 1 < h; ++y)
    for (int x = 0; x + 1 < w; ++x)
      out[static_cast<std::size_t>(y) * w + x] =
          (m->at(x, y) | m->at(x + 1, y) | m->at(x, y + 1) | m->at(x + 1, y + 1)) != 0;
  return out;
}

/// Per-point arrays of one patch (structure of arrays, reused across samples).
template <class T>
struct PatchScratch {
  std::vector<T> a, b, gu, gv, pu, pv, inv_z, fx, fy;
  std::vector<std::int32_t> tap, inside;
  explicit PatchScratch(std::size_t n)
      : a(n), b(n), gu(n), gv(n), pu(n), pv(n), inv_z(n), fx(n), fy(n), tap(n), inside(n) {}
};

/// One 64-byte vector of T (GCC vector extension: one AVX-512 register, two AVX2 or four SSE2
/// ones): 16 floats or 8 doubles. The patch sums below run on these with explicit lanes: a plain
/// running sum over the points would not be vectorised without reassociation, and a fixed lane
/// order keeps each sum a function of its inputs alone. Lane totals are summed in double.
// These helpers and ncc_sample are internal and inlined, so the note that a 64-byte vector
// changes the calling convention without AVX-512 (-Wpsabi) does not apply (up to the pop below).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpsabi"
template <class T>
struct VectorOf;
template <>
struct VectorOf<float> {
  using V = float __attribute__((vector_size(64)));
};
template <>
struct VectorOf<double> {
  using V = double __attribute__((vector_size(64)));
};
template <class T>
struct Vec64 {
  using V = typename VectorOf<T>::V;
  static constexpr std::size_t kLanes = 64 / sizeof(T);
  static V load(const T* p) {
    V v;
    std::memcpy(&v, p, sizeof v);
    return v;
  }
  static double total(V v) {
    double s = 0;
    for (std::size_t l = 0; l < kLanes; ++l) s += static_cast<double>(v[l]);
    return s;
  }
};
static_assert(kPad % Vec64<float>::kLanes == 0 && kPad % Vec64<double>::kLanes == 0);

/// The homography rows of one patch with the centre folded in: point k maps to
/// h = (c[0] dx + c[1] dy + c[2], c[3] dx + c[4] dy + c[5], c[6] dx + c[7] dy + c[8]).
template <class T>
struct PatchWarp {
  T c[9];
};

/// Warp every point of the patch, h = H q, (u, v) = (h0, h1) / h2, and sample the neighbour: b,
/// ∂b/∂u, ∂b/∂v, and pu, pv, 1/h2 for the gradient. The bilinear tap is clamped into the image
/// (so that every load is in bounds) and each point's state is kept, so that the first failing
/// point in raster order names the status. Returns kUsed when every point is inside the
/// neighbour and reads no ignored pixel; only then does it sample.
template <class T>
SampleStatus warp_and_sample(const PatchWarp<T>& hw, const NeighbourTaps& nb,
                             const PatchLayout<T>& L, PatchScratch<T>& S) {
  const std::size_t n = L.padded;
  const T h00 = hw.c[0], h01 = hw.c[1], h02 = hw.c[2], h10 = hw.c[3], h11 = hw.c[4];
  const T h12 = hw.c[5], h20 = hw.c[6], h21 = hw.c[7], h22 = hw.c[8];
  const T umax = static_cast<T>(nb.w - 1), vmax = static_cast<T>(nb.h - 1);
  const T min_z = static_cast<T>(kMinCameraZ);
  const std::int32_t x_last = nb.w - 2, y_last = nb.h - 2, nw = nb.w;
  const T* __restrict dxs = L.dx.data();
  const T* __restrict dys = L.dy.data();
  T* __restrict fxs = S.fx.data();
  T* __restrict fys = S.fy.data();
  T* __restrict pus = S.pu.data();
  T* __restrict pvs = S.pv.data();
  T* __restrict izs = S.inv_z.data();
  std::int32_t* __restrict taps = S.tap.data();
  std::int32_t* __restrict inside = S.inside.data();
  std::int32_t outside = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const T ox = dxs[k], oy = dys[k];
    const T hx = h00 * ox + h01 * oy + h02, hy = h10 * ox + h11 * oy + h12;
    const T hz = h20 * ox + h21 * oy + h22;
    const T iz = T(1) / hz;
    const T pu = hx * iz, pv = hy * iz;
    const T u = pu - T(0.5), v = pv - T(0.5);
    // Bitwise &, not &&: no branches in the loop. NaN fails every comparison: outside.
    const std::int32_t in =
        static_cast<std::int32_t>(hz > min_z) & (u >= 0) & (v >= 0) & (u <= umax) & (v <= vmax);
    const T uc = u > 0 ? (u < umax ? u : umax) : T(0);
    const T vc = v > 0 ? (v < vmax ? v : vmax) : T(0);
    std::int32_t x0 = static_cast<std::int32_t>(uc), y0 = static_cast<std::int32_t>(vc);
    x0 = x0 < x_last ? x0 : x_last;
    y0 = y0 < y_last ? y0 : y_last;
    fxs[k] = u - static_cast<T>(x0), fys[k] = v - static_cast<T>(y0);
    pus[k] = pu, pvs[k] = pv, izs[k] = iz;
    taps[k] = y0 * nw + x0;
    inside[k] = in;
    outside += 1 - in;
  }
  std::int32_t masked = 0;
  if (!nb.masked.empty())
    for (std::size_t k = 0; k < n; ++k) masked += nb.masked[static_cast<std::size_t>(S.tap[k])];
  if (outside > 0 || masked > 0) {
    // The status of the first failing point in raster order (padding copies point 0).
    for (std::size_t k = 0; k < L.points; ++k) {
      if (!S.inside[k]) return SampleStatus::kOutside;
      if (!nb.masked.empty() && nb.masked[static_cast<std::size_t>(S.tap[k])])
        return SampleStatus::kMasked;
    }
  }
  const float* __restrict grey = nb.grey;
  T* __restrict bs = S.b.data();
  T* __restrict gus = S.gu.data();
  T* __restrict gvs = S.gv.data();
  std::size_t k0 = 0;
#if defined(__AVX512F__)
  if constexpr (std::is_same_v<T, float>) {
    // GCC leaves the float form of the loop below scalar: the same formulas on 16 lanes, each
    // tap pair (x0, x0 + 1) one 64-bit gather element (the even and odd floats of two 8-lane
    // gathers are the 16 left and the 16 right taps).
    const __m512 one = _mm512_set1_ps(1.f);
    const __m512i even =
        _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    const __m512i odd = _mm512_add_epi32(even, _mm512_set1_epi32(1));
    const float* down = grey + nw;
    for (; k0 + 16 <= n; k0 += 16) {
      const __m256i t_lo = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(taps + k0));
      const __m256i t_hi = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(taps + k0 + 8));
      const __m512 p0 = _mm512_castsi512_ps(_mm512_i32gather_epi64(t_lo, grey, 4));
      const __m512 p1 = _mm512_castsi512_ps(_mm512_i32gather_epi64(t_hi, grey, 4));
      const __m512 q0 = _mm512_castsi512_ps(_mm512_i32gather_epi64(t_lo, down, 4));
      const __m512 q1 = _mm512_castsi512_ps(_mm512_i32gather_epi64(t_hi, down, 4));
      const __m512 g00 = _mm512_permutex2var_ps(p0, even, p1);
      const __m512 g10 = _mm512_permutex2var_ps(p0, odd, p1);
      const __m512 g01 = _mm512_permutex2var_ps(q0, even, q1);
      const __m512 g11 = _mm512_permutex2var_ps(q0, odd, q1);
      const __m512 fx = _mm512_loadu_ps(fxs + k0), fy = _mm512_loadu_ps(fys + k0);
      const __m512 ofx = _mm512_sub_ps(one, fx), ofy = _mm512_sub_ps(one, fy);
      const __m512 top = _mm512_add_ps(_mm512_mul_ps(ofx, g00), _mm512_mul_ps(fx, g10));
      const __m512 bottom = _mm512_add_ps(_mm512_mul_ps(ofx, g01), _mm512_mul_ps(fx, g11));
      const __m512 dv = _mm512_sub_ps(bottom, top);
      _mm512_storeu_ps(bs + k0, _mm512_add_ps(top, _mm512_mul_ps(fy, dv)));
      _mm512_storeu_ps(gus + k0, _mm512_add_ps(_mm512_mul_ps(ofy, _mm512_sub_ps(g10, g00)),
                                               _mm512_mul_ps(fy, _mm512_sub_ps(g11, g01))));
      _mm512_storeu_ps(gvs + k0, dv);
    }
  }
#endif
  for (std::size_t k = k0; k < n; ++k) {
    const std::int32_t t = taps[k];
    const T g00 = grey[t], g10 = grey[t + 1], g01 = grey[t + nw], g11 = grey[t + nw + 1];
    const T fx = fxs[k], fy = fys[k];
    const T top = (1 - fx) * g00 + fx * g10;
    const T bottom = (1 - fx) * g01 + fx * g11;
    bs[k] = top + fy * (bottom - top);
    gus[k] = (1 - fy) * (g10 - g00) + fy * (g11 - g01);
    gvs[k] = bottom - top;
  }
  return SampleStatus::kUsed;
}

/// Warp, NCC and gradient of one patch centred on reference pixel (x, y). T is the per-point
/// arithmetic (float in training; double is the reference path, MultiViewOptions::
/// double_precision); the homography, the patch statistics after the lane totals and the
/// gradient's last step are double either way.
template <class T>
SampleSlot ncc_sample(const PairGeometry& g, const splat::ForwardOutput& rr, const float* ref_grey,
                      const NeighbourTaps& nb, const PatchLayout<T>& L, int x, int y, double weight,
                      const MultiViewOptions& options, PatchScratch<T>& S) {
  using W = Vec64<T>;
  using V = typename W::V;
  constexpr std::size_t kLanes = W::kLanes;
  SampleSlot slot;
  const double D = rr.distance.at(x, y);
  const Vec3 N(rr.normal.at(x, y, 0), rr.normal.at(x, y, 1), rr.normal.at(x, y, 2));
  const Vec3 m = g.K_r_inv.transpose() * N;  // N·(K_r⁻¹ q) = m·q
  const Mat3 H = g.M0 - g.kn_t * m.transpose() / D;
  const double cx = x + 0.5, cy = y + 0.5;
  const std::size_t n = L.padded;
  PatchWarp<T> hw;
  for (int r = 0; r < 3; ++r) {
    hw.c[3 * r] = static_cast<T>(H(r, 0));
    hw.c[3 * r + 1] = static_cast<T>(H(r, 1));
    hw.c[3 * r + 2] = static_cast<T>(H(r, 2) + H(r, 0) * cx + H(r, 1) * cy);
  }
  slot.status = warp_and_sample(hw, nb, L, S);
  if (slot.status != SampleStatus::kUsed) return slot;
  // The reference patch at the layout's offsets (padding copies point 0).
  const std::int64_t centre = static_cast<std::int64_t>(y) * rr.alpha.width() + x;
  const float* ref = ref_grey + centre;
  T* __restrict as = S.a.data();
  const T* __restrict bs = S.b.data();
  const T* __restrict gus = S.gu.data();
  const T* __restrict gvs = S.gv.data();
  const T* __restrict pus = S.pu.data();
  const T* __restrict pvs = S.pv.data();
  const T* __restrict izs = S.inv_z.data();
  const T* __restrict dxs = L.dx.data();
  const T* __restrict dys = L.dy.data();
  const std::int64_t* __restrict offs = L.ref_offset.data();
  for (std::size_t k = 0; k < L.points; ++k) as[k] = ref[offs[k]];
  for (std::size_t k = L.points; k < n; ++k) as[k] = as[0];
  const double inv_p = 1.0 / static_cast<double>(L.points);
  const T* wk = L.weight.data();
  V va{}, vb{};
  for (std::size_t k = 0; k < n; k += kLanes) {
    const V w8 = W::load(wk + k);
    va += w8 * W::load(as + k);
    vb += w8 * W::load(bs + k);
  }
  const T mean_a = static_cast<T>(W::total(va) * inv_p);
  const T mean_b = static_cast<T>(W::total(vb) * inv_p);
  // NCC of the mean-free patches.
  V vaa{}, vbb{}, vab{};
  for (std::size_t k = 0; k < n; k += kLanes) {
    const V w8 = W::load(wk + k), a = W::load(as + k) - mean_a, b = W::load(bs + k) - mean_b;
    vaa += w8 * a * a;
    vbb += w8 * b * b;
    vab += w8 * a * b;
  }
  const double saa = W::total(vaa), sbb = W::total(vbb), sab = W::total(vab);
  if (saa * inv_p < options.min_patch_variance || sbb * inv_p < options.min_patch_variance)
    return slot.status = SampleStatus::kLowVariance, slot;
  const double sigma = std::sqrt(saa * sbb);
  const double ncc = sab / sigma;
  if (1 - ncc > options.max_ncc_loss) return slot.status = SampleStatus::kPoorMatch, slot;
  slot.loss = weight * (1 - ncc);
  // ∂loss/∂b_j = −w (a'_j / σ − NCC b'_j / Σb'²) (the mean subtraction drops out because
  // Σ a' = Σ b' = 0). Through (u, v) = (h0, h1) / h2 to h_j = H q_j:
  //   γ_j = ∂loss/∂h_j = (∂u, ∂v, −(∂u·u + ∂v·v)) / h2,
  // then to N and D through h = M0 q − kn_t (m·q) / D with kn_t = K_n t_rel, m = K_r⁻ᵀ N:
  //   ∂h/∂N = −kn_t (K_r⁻¹ q)ᵀ / D, ∂h/∂D = kn_t (m·q) / D².
  // With c_j = γ_j·kn_t and Q = Σ c_j q_j: ∂loss/∂N = −K_r⁻¹ Q / D, ∂loss/∂D = m·Q / D².
  const T ka = static_cast<T>(-weight / sigma), kb = static_cast<T>(weight * ncc / sbb);
  const T tx = static_cast<T>(g.kn_t.x()), ty = static_cast<T>(g.kn_t.y());
  const T tz = static_cast<T>(g.kn_t.z());
  V vc{}, vcx{}, vcy{};
  for (std::size_t k = 0; k < n; k += kLanes) {
    const V dl = ka * (W::load(as + k) - mean_a) + kb * (W::load(bs + k) - mean_b);
    const V du = dl * W::load(gus + k), dv = dl * W::load(gvs + k);
    const V c = W::load(wk + k) * W::load(izs + k) *
                (du * (tx - W::load(pus + k) * tz) + dv * (ty - W::load(pvs + k) * tz));
    vc += c;
    vcx += c * W::load(dxs + k);
    vcy += c * W::load(dys + k);
  }
  const double sum_c = W::total(vc), sum_c_dx = W::total(vcx), sum_c_dy = W::total(vcy);
  const Vec3 Q(sum_c * cx + sum_c_dx, sum_c * cy + sum_c_dy, sum_c);
  const Vec3 gN = -(g.K_r_inv * Q) / D;
  slot.g_n[0] = gN.x();
  slot.g_n[1] = gN.y();
  slot.g_n[2] = gN.z();
  slot.g_d = m.dot(Q) / (D * D);
  slot.status = SampleStatus::kUsed;
  return slot;
}
#pragma GCC diagnostic pop

/// Pass 2 of the photometric loss: every drawn centre's sample, in T arithmetic. Every slot is
/// owned by its sample.
template <class T>
std::vector<SampleSlot> ncc_samples(const PairGeometry& g, const splat::ForwardOutput& rr,
                                    const float* ref_grey, const NeighbourTaps& taps,
                                    std::span<const std::int32_t> centres,
                                    std::span<const double> error, int w,
                                    const MultiViewOptions& options) {
  const PatchLayout<T> layout(options.patch_size, options.patch_step, w);
  std::vector<SampleSlot> slots(centres.size());
  const auto n_samples = static_cast<std::int64_t>(centres.size());
  const std::int64_t n_blocks = (n_samples + kSamplesPerBlock - 1) / kSamplesPerBlock;
  parallel_for(n_blocks, options.threads, [&](std::int64_t block) {
    PatchScratch<T> scratch(layout.padded);
    const std::int64_t end = std::min(n_samples, (block + 1) * kSamplesPerBlock);
    for (std::int64_t s = block * kSamplesPerBlock; s < end; ++s) {
      const int idx = centres[static_cast<std::size_t>(s)];
      const int x = idx % w, y = idx / w;
      const double weight = 1.0 / (1.0 + error[static_cast<std::size_t>(s)]);
      slots[static_cast<std::size_t>(s)] =
          ncc_sample<T>(g, rr, ref_grey, taps, layout, x, y, weight, options, scratch);
    }
  });
  return slots;
}

}  // namespace

Mat3 plane_homography(const Camera& reference, const Camera& neighbour, const Vec3& normal,
                      double distance) {
  const Mat3 R_rel = neighbour.cam_from_world.R * reference.cam_from_world.R.transpose();
  const Vec3 t_rel = -R_rel * reference.cam_from_world.t + neighbour.cam_from_world.t;
  return neighbour.intrinsics.K() * (R_rel - t_rel * normal.transpose() / distance) *
         reference.intrinsics.K().inverse();
}

Result<ImageF> reprojection_error_map(const Camera& reference_camera, const ImageF& reference_depth,
                                      const Camera& neighbour_camera, const ImageF& neighbour_depth,
                                      int threads) {
  const int w = reference_camera.intrinsics.width, h = reference_camera.intrinsics.height;
  const int nw = neighbour_camera.intrinsics.width, nh = neighbour_camera.intrinsics.height;
  MVGSR_TRY_VOID(check_size(reference_depth, w, h, 1, "reference depth map"));
  MVGSR_TRY_VOID(check_size(neighbour_depth, nw, nh, 1, "neighbour depth map"));
  if (nw < 2 || nh < 2) return fail(ErrorCode::kInconsistent, "neighbour image is below 2x2");
  const PairGeometry g = make_pair_geometry(reference_camera, neighbour_camera);
  ImageF out(w, h, 1, -1.f);
  parallel_for(h, threads, [&](std::int64_t yi) {
    const int y = static_cast<int>(yi);
    for (int x = 0; x < w; ++x) {
      const float z = reference_depth.at(x, y);
      if (!(z > 0) || !std::isfinite(z)) continue;
      Reprojection rp;
      if (reproject(g, x + 0.5, y + 0.5, z, neighbour_depth, rp))
        out.at(x, y) = static_cast<float>(rp.error);
    }
  });
  return out;
}

Result<void> MultiViewOptions::validate() const {
  if (patch_size < 3 || patch_size > 63 || patch_size % 2 == 0)
    return fail(ErrorCode::kInvalidArgument, "patch_size must be odd, 3..63");
  if (patch_step < 1 || patch_step >= patch_size)
    return fail(ErrorCode::kInvalidArgument, "patch_step must be in 1..patch_size - 1");
  if (max_samples < 1) return fail(ErrorCode::kInvalidArgument, "max_samples must be >= 1");
  if (!(sample_share > 0 && sample_share <= 1))
    return fail(ErrorCode::kInvalidArgument, "sample_share must be in (0, 1]");
  if (!(max_reprojection_error_px > 0) || !std::isfinite(max_reprojection_error_px))
    return fail(ErrorCode::kInvalidArgument, "max_reprojection_error_px must be > 0 and finite");
  if (!(min_alpha >= 0 && min_alpha <= 1))
    return fail(ErrorCode::kInvalidArgument, "min_alpha must be in [0, 1]");
  if (!(max_ncc_loss > 0 && max_ncc_loss <= 2))
    return fail(ErrorCode::kInvalidArgument, "max_ncc_loss must be in (0, 2]");
  if (!(min_patch_variance > 0) || !std::isfinite(min_patch_variance))
    return fail(ErrorCode::kInvalidArgument, "min_patch_variance must be > 0 and finite");
  if (threads < 0) return fail(ErrorCode::kInvalidArgument, "threads must be >= 0");
  return ok();
}

Result<MultiViewLoss> multiview_photometric_loss(const MultiViewFrame& reference,
                                                 const splat::ForwardOutput& reference_render,
                                                 const MultiViewFrame& neighbour,
                                                 const ImageF& neighbour_depth, Rng& rng,
                                                 const MultiViewOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  MVGSR_TRY_VOID(check_photo(reference, "reference"));
  MVGSR_TRY_VOID(check_photo(neighbour, "neighbour"));
  const int w = reference.image.width(), h = reference.image.height();
  const int nw = neighbour.image.width(), nh = neighbour.image.height();
  const auto& rr = reference_render;
  MVGSR_TRY_VOID(check_size(rr.normal, w, h, 3, "reference normal map"));
  MVGSR_TRY_VOID(check_size(rr.distance, w, h, 1, "reference distance map"));
  MVGSR_TRY_VOID(check_size(rr.depth, w, h, 1, "reference depth map"));
  MVGSR_TRY_VOID(check_size(rr.alpha, w, h, 1, "reference alpha map"));
  MVGSR_TRY_VOID(check_size(neighbour_depth, nw, nh, 1, "neighbour depth map"));
  const int half = options.patch_size / 2;
  if (w < options.patch_size || h < options.patch_size)
    return fail(ErrorCode::kInconsistent, "reference image is smaller than the patch");
  if (nw < 2 || nh < 2) return fail(ErrorCode::kInconsistent, "neighbour image is below 2x2");

  const PairGeometry g = make_pair_geometry(reference.camera, neighbour.camera);
  const std::vector<float> ref_grey = grey_plane(reference.image, options.threads);
  const std::vector<float> nb_grey = grey_plane(neighbour.image, options.threads);
  const ImageU8* ref_mask = reference.ignore_mask;
  const ImageU8* nb_mask = neighbour.ignore_mask;

  // Ignored reference pixels per patch in O(1): an integral image of the mask.
  std::vector<std::int32_t> mask_sum;
  if (ref_mask) {
    mask_sum.assign(static_cast<std::size_t>(w + 1) * (h + 1), 0);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        mask_sum[static_cast<std::size_t>(y + 1) * (w + 1) + x + 1] =
            (ref_mask->at(x, y) ? 1 : 0) + mask_sum[static_cast<std::size_t>(y) * (w + 1) + x + 1] +
            mask_sum[static_cast<std::size_t>(y + 1) * (w + 1) + x] -
            mask_sum[static_cast<std::size_t>(y) * (w + 1) + x];
  }
  const auto patch_masked = [&](int x, int y) {
    if (!ref_mask) return false;
    const auto at = [&](int xx, int yy) {
      return mask_sum[static_cast<std::size_t>(yy) * (w + 1) + xx];
    };
    return at(x + half + 1, y + half + 1) - at(x - half, y + half + 1) -
               at(x + half + 1, y - half) + at(x - half, y - half) !=
           0;
  };

  // Pass 1, per pixel: the reference tests, cheap, on every pixel.
  enum : std::uint8_t { kNone, kValid, kUnprojectable, kOccluded, kCandidate };
  std::vector<std::uint8_t> state(static_cast<std::size_t>(w) * h, kNone);
  std::vector<std::array<std::size_t, 4>> row_counts(static_cast<std::size_t>(h), {0, 0, 0, 0});
  parallel_for(h, options.threads, [&](std::int64_t yi) {
    const int y = static_cast<int>(yi);
    if (y < half || y + half >= h) return;
    std::size_t n = 0;
    for (int x = half; x + half < w; ++x) {
      if (!reference_pixel_ok(rr, ref_mask, x, y, options.min_alpha)) continue;
      const double D = rr.distance.at(x, y);
      const Vec3 N(rr.normal.at(x, y, 0), rr.normal.at(x, y, 1), rr.normal.at(x, y, 2));
      if (!(D > 0) || !std::isfinite(D) || !N.allFinite() || N.squaredNorm() == 0) continue;
      if (patch_masked(x, y)) continue;
      state[static_cast<std::size_t>(y) * w + x] = kValid;
      ++n;
    }
    row_counts[static_cast<std::size_t>(y)][0] = n;
  });
  std::size_t n_valid = 0;
  for (const auto& rc : row_counts) n_valid += rc[0];

  MultiViewLoss out;
  MultiViewCounts& cnt = out.counts;
  cnt.reference_valid = n_valid;
  const auto share_cap = static_cast<std::size_t>(
      std::ceil(options.sample_share * static_cast<double>(w) * static_cast<double>(h)));
  const std::size_t cap = std::min(options.max_samples, std::max<std::size_t>(1, share_cap));

  // Pass 2, per examined pixel: the reprojection test, which makes a valid pixel a candidate.
  // The centres are a uniform subset of min(candidates, cap) candidates, as if every valid pixel
  // were tested and the subset drawn from all candidates, but only as many valid pixels are
  // reprojected as the draw needs. Rounds examine more valid pixels until at least cap
  // candidates are known or every valid pixel is: in a round each valid pixel not yet examined
  // joins with the same probability q (sized by the candidate rate so far), decided by a hash of
  // its index and the round's key from `rng` (so rows run in parallel, in memory order, and the
  // result does not depend on the thread count). Since every candidate is treated alike, a
  // uniform cap-subset of the examined candidates (below) is a uniform cap-subset of all of
  // them. When there are at most cap valid pixels, all are examined and `rng` is not used.
  // Read only at candidates, so not initialised (a full-size fill cost more than the draw).
  const std::unique_ptr<double[]> error = std::make_unique_for_overwrite<double[]>(state.size());
  std::size_t examined = 0;
  std::vector<std::size_t> row_candidates(static_cast<std::size_t>(h) + 1, 0);  // [y + 1]
  while (examined < n_valid && (examined == 0 || cnt.candidates < cap)) {
    const std::size_t need = cap - cnt.candidates, left = n_valid - examined;
    // Candidates per examined pixel so far (2/3 before the first round), with margin.
    const double rate =
        examined == 0
            ? 2.0 / 3
            : std::max(0.02, static_cast<double>(cnt.candidates) / static_cast<double>(examined));
    const double q =
        n_valid <= cap ? 1.0
                       : (1.1 * static_cast<double>(need) / rate + 256) / static_cast<double>(left);
    // q ≥ 0.75 examines the rest (the next round would, near enough).
    const bool all = q >= 0.75;
    const std::uint64_t key = all ? 0 : rng.next_u64();
    const std::uint64_t threshold = all ? 0 : static_cast<std::uint64_t>(std::ldexp(q, 64));
    parallel_for(h, options.threads, [&](std::int64_t yi) {
      const int y = static_cast<int>(yi);
      // Counted in locals, stored once: neighbouring rows' counts share a cache line, and the
      // threads take neighbouring rows.
      std::array<std::size_t, 4> rc = {0, 0, 0, 0};
      const std::size_t row = static_cast<std::size_t>(y) * w;
      // The row's pixels of this round, compacted without branches (the hash test is a coin
      // flip); 8 spare slots pad the last vector.
      std::vector<std::int32_t> xs(static_cast<std::size_t>(w) + 8);
      std::size_t n = 0;
      for (int x = 0; x < w; ++x) {
        const bool drawn = all | (Rng::mix(key + (row + x) * 0x9E3779B97F4A7C15ull) < threshold);
        xs[n] = x;
        n += static_cast<std::size_t>((state[row + x] == kValid) & drawn);
      }
      rc[0] = n;
      const auto classify = [&](int x, bool reprojected, double e) {
        std::uint8_t& st = state[row + static_cast<std::size_t>(x)];
        if (!reprojected) {
          st = kUnprojectable;
          ++rc[1];
          return;
        }
        error[row + static_cast<std::size_t>(x)] = e;
        const bool occluded = e > options.max_reprojection_error_px;
        st = occluded ? kOccluded : kCandidate;
        ++rc[occluded ? 2 : 3];
      };
      std::size_t k = 0;
#if defined(__AVX512F__) && defined(__AVX512DQ__)
      if (!options.double_precision) {  // the reference path stays scalar
        for (std::size_t j = n; j < n + 8; ++j) xs[j] = n > 0 ? xs[0] : 0;
        alignas(64) double e8[8];
        const float* zr_row = rr.depth.row(y).data();
        for (; k < n; k += 8) {
          const __mmask8 ok = reprojection_error8(g, xs.data() + k, y, zr_row, neighbour_depth, e8);
          for (std::size_t l = 0; l < 8 && k + l < n; ++l)
            classify(xs[k + l], (ok >> l) & 1, e8[l]);
        }
      }
#endif
      for (; k < n; ++k) {
        double e = 0;
        const bool reprojected =
            reprojection_error(g, xs[k] + 0.5, y + 0.5, rr.depth.at(xs[k], y), neighbour_depth, e);
        classify(xs[k], reprojected, e);
      }
      row_counts[static_cast<std::size_t>(y)] = rc;
    });
    for (std::size_t y = 0; y < row_counts.size(); ++y) {
      const auto& rc = row_counts[y];
      examined += rc[0];
      cnt.unprojectable += rc[1];
      cnt.occluded += rc[2];
      cnt.candidates += rc[3];
      row_candidates[y + 1] += rc[3];
    }
  }
  // The examined candidates in memory order, row by row in parallel.
  std::vector<std::size_t> row_offset(row_candidates.size(), 0);
  for (std::size_t y = 0; y + 1 < row_offset.size(); ++y)
    row_offset[y + 1] = row_offset[y] + row_candidates[y + 1];
  std::vector<std::int32_t> centres(cnt.candidates);
  parallel_for(h, options.threads, [&](std::int64_t y) {
    std::size_t k = row_offset[static_cast<std::size_t>(y)];
    const std::size_t row = static_cast<std::size_t>(y) * w;
    for (int x = 0; x < w; ++x)
      if (state[row + x] == kCandidate) centres[k++] = static_cast<std::int32_t>(row + x);
  });
  if (centres.size() > cap) {
    // Selection sampling (Knuth's Algorithm S): each candidate in turn is kept with probability
    // (still needed) / (still to see), which draws a uniform subset of exactly `cap`, in
    // memory order for the sampling pass, in one pass and without a sort.
    const std::size_t total = centres.size();
    std::size_t kept = 0;
    for (std::size_t i = 0; i < total && kept < cap; ++i)
      if (rng.uniform() * static_cast<double>(total - i) < static_cast<double>(cap - kept))
        centres[kept++] = centres[i];
    centres.resize(kept);
  }
  cnt.sampled = centres.size();
  std::vector<double> centre_error(centres.size());
  for (std::size_t k = 0; k < centres.size(); ++k)
    centre_error[k] = error[static_cast<std::size_t>(centres[k])];
  cnt.examined = examined;

  // Pass 3, per sample: warp, NCC, gradient.
  const NeighbourTaps taps{nb_grey.data(), tap_mask_image(nb_mask), nw, nh};
  const std::vector<SampleSlot> slots =
      options.double_precision
          ? ncc_samples<double>(g, rr, ref_grey.data(), taps, centres, centre_error, w, options)
          : ncc_samples<float>(g, rr, ref_grey.data(), taps, centres, centre_error, w, options);

  // Serial reduction in sample order (bit-identical for any thread count).
  double sum = 0;
  for (std::size_t s = 0; s < slots.size(); ++s) {
    switch (slots[s].status) {
      case SampleStatus::kUsed:
        ++cnt.used;
        sum += slots[s].loss;
        break;
      case SampleStatus::kOutside:
        ++cnt.outside;
        break;
      case SampleStatus::kMasked:
        ++cnt.masked;
        break;
      case SampleStatus::kLowVariance:
        ++cnt.low_variance;
        break;
      case SampleStatus::kPoorMatch:
        ++cnt.poor_match;
        break;
    }
  }
  if (cnt.used == 0) return out;
  const double inv_n = 1.0 / static_cast<double>(cnt.used);
  out.value = sum * inv_n;
  out.used_centres.reserve(cnt.used);
  out.grad_normal.reserve(cnt.used);
  out.grad_distance.reserve(cnt.used);
  for (std::size_t s = 0; s < slots.size(); ++s) {
    const SampleSlot& slot = slots[s];
    if (slot.status != SampleStatus::kUsed) continue;
    out.used_centres.push_back(centres[s]);
    out.grad_normal.push_back({static_cast<float>(slot.g_n[0] * inv_n),
                               static_cast<float>(slot.g_n[1] * inv_n),
                               static_cast<float>(slot.g_n[2] * inv_n)});
    out.grad_distance.push_back(static_cast<float>(slot.g_d * inv_n));
  }
  return out;
}

Result<void> MultiViewLoss::add_gradients(ImageF& grad_normal_map, ImageF& grad_distance_map,
                                          float weight) const {
  const int w = grad_normal_map.width(), h = grad_normal_map.height();
  if (grad_normal_map.channels() != 3 || grad_distance_map.width() != w ||
      grad_distance_map.height() != h || grad_distance_map.channels() != 1)
    return fail(ErrorCode::kInconsistent,
                "multi-view gradients: the maps must be w x h x 3 (normal) and w x h x 1");
  const auto pixels = static_cast<std::int64_t>(w) * h;
  for (const std::int32_t i : used_centres)
    if (i < 0 || i >= pixels)
      return fail(ErrorCode::kInconsistent, "multi-view gradients: a centre lies outside the " +
                                                std::to_string(w) + "x" + std::to_string(h) +
                                                " maps");
  auto gn = grad_normal_map.data();
  auto gd = grad_distance_map.data();
  for (std::size_t k = 0; k < used_centres.size(); ++k) {
    const auto i = static_cast<std::size_t>(used_centres[k]);
    for (int c = 0; c < 3; ++c)
      gn[3 * i + static_cast<std::size_t>(c)] += weight * grad_normal[k][c];
    gd[i] += weight * grad_distance[k];
  }
  return ok();
}

Result<GeometricLoss> multiview_geometric_loss(const Camera& reference_camera,
                                               const splat::ForwardOutput& reference_render,
                                               const ImageU8* reference_ignore,
                                               const Camera& neighbour_camera,
                                               const ImageF& neighbour_depth,
                                               const MultiViewOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  const int w = reference_camera.intrinsics.width, h = reference_camera.intrinsics.height;
  const int nw = neighbour_camera.intrinsics.width, nh = neighbour_camera.intrinsics.height;
  const auto& rr = reference_render;
  MVGSR_TRY_VOID(check_size(rr.depth, w, h, 1, "reference depth map"));
  MVGSR_TRY_VOID(check_size(rr.alpha, w, h, 1, "reference alpha map"));
  MVGSR_TRY_VOID(check_mask(reference_ignore, w, h, "reference ignore mask"));
  MVGSR_TRY_VOID(check_size(neighbour_depth, nw, nh, 1, "neighbour depth map"));
  if (nw < 2 || nh < 2) return fail(ErrorCode::kInconsistent, "neighbour image is below 2x2");

  const PairGeometry g = make_pair_geometry(reference_camera, neighbour_camera);
  struct Slot {
    bool used = false;
    double we = 0;  ///< w e
    double w = 0;   ///< exp(−e)
    Reprojection rp;
  };
  std::vector<Slot> slots(static_cast<std::size_t>(w) * h);
  parallel_for(h, options.threads, [&](std::int64_t yi) {
    const int y = static_cast<int>(yi);
    for (int x = 0; x < w; ++x) {
      if (!reference_pixel_ok(rr, reference_ignore, x, y, options.min_alpha)) continue;
      Slot& s = slots[static_cast<std::size_t>(y) * w + x];
      if (!reproject(g, x + 0.5, y + 0.5, rr.depth.at(x, y), neighbour_depth, s.rp)) continue;
      if (s.rp.error > options.max_reprojection_error_px) continue;
      s.used = true;
      s.w = std::exp(-s.rp.error);
      s.we = s.w * s.rp.error;
    }
  });

  GeometricLoss out;
  out.error = ImageF(w, h, 1);
  out.grad_reference_depth = ImageF(w, h, 1);
  out.grad_neighbour_depth = ImageF(nw, nh, 1);
  double sum = 0;
  for (const Slot& s : slots) {
    if (!s.used) continue;
    ++out.used;
    sum += s.we;
  }
  if (out.used == 0) return out;
  const double inv_n = 1.0 / static_cast<double>(out.used);
  out.value = sum * inv_n;
  // Neighbour taps are shared between reference pixels: accumulate serially in pixel order, in
  // double, then store.
  std::vector<double> acc(static_cast<std::size_t>(nw) * nh, 0.0);
  for (std::size_t i = 0; i < slots.size(); ++i) {
    const Slot& s = slots[i];
    if (!s.used) continue;
    out.error.data()[i] = static_cast<float>(s.rp.error);
    out.grad_reference_depth.data()[i] = static_cast<float>(s.w * s.rp.de_dzr * inv_n);
    const Bilinear& t = s.rp.taps;
    const double k = s.w * s.rp.de_dzn * inv_n;
    const std::size_t i00 = static_cast<std::size_t>(t.y0) * nw + t.x0;
    acc[i00] += k * (1 - t.fx) * (1 - t.fy);
    acc[i00 + 1] += k * t.fx * (1 - t.fy);
    acc[i00 + nw] += k * (1 - t.fx) * t.fy;
    acc[i00 + nw + 1] += k * t.fx * t.fy;
  }
  for (std::size_t i = 0; i < acc.size(); ++i)
    out.grad_neighbour_depth.data()[i] = static_cast<float>(acc[i]);
  return out;
}

}  // namespace mvgsr::train
