#pragma once
// 16-lane float vectors for the blend kernels: one lane per pixel of a 16-pixel tile row.
//
// Three implementations of the same small vocabulary, each in its own inline namespace (so a test
// can build two of them into one binary and compare them): AVX-512 intrinsics when the build
// targets it (__AVX512F__); AVX2 + FMA intrinsics, a vector as two 8-lane halves, when it targets
// x86-64-v3 (__AVX2__, __FMA__); otherwise plain 16-element arrays whose element loops the
// compiler vectorises for whatever ISA the build targets (SSE2, NEON). MVGSR_SIMD_PORTABLE forces
// the portable one. Written by hand rather than with xsimd because the kernels need exactly 16
// lanes on every ISA (one tile row), AVX-512 write-masks for the per-pixel state, and a cheap
// exp2; the operation set is tiny. All paths compute the same formulas; they may differ in the
// last bits (FMA vs separate multiply-add, the order of a horizontal sum), never in decisions
// that matter across a forward/backward pair, because forward and backward use the same functions.
//
// Conventions: fmadd(a, b, c) = a·b + c, fnmadd(a, b, c) = c − a·b. Masks select lanes; masked
// compares return (mask AND compare).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <utility>

#if (defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))) && \
    !defined(MVGSR_SIMD_PORTABLE)
#include <immintrin.h>
#elif defined(__SSE__)
#include <xmmintrin.h>
#endif

namespace mvgsr::splat::simd {

inline constexpr int kLanes = 16;

// Coefficients of 2^r on [−0.5, 0.5], degree 5, relative error 1.6e-7 in float (a weighted least
// squares fit iterated to near minimax; computed once, see the splat tests' exp2 check).
inline constexpr float kExp2C1 = 6.931469775e-01f;
inline constexpr float kExp2C2 = 2.402224197e-01f;
inline constexpr float kExp2C3 = 5.550733770e-02f;
inline constexpr float kExp2C4 = 9.671520395e-03f;
inline constexpr float kExp2C5 = 1.326474610e-03f;

#if defined(__AVX512F__) && !defined(MVGSR_SIMD_PORTABLE)

inline namespace avx512 {

inline constexpr const char* kIsa = "avx512";

struct F {
  __m512 v;
};
using M = __mmask16;

inline F set1(float x) {
  return {_mm512_set1_ps(x)};
}
inline F zero() {
  return {_mm512_setzero_ps()};
}
inline F load(const float* p) {
  return {_mm512_loadu_ps(p)};
}
inline void store(float* p, F a) {
  _mm512_storeu_ps(p, a.v);
}
inline F iota() {
  return {_mm512_set_ps(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0)};
}
inline F operator+(F a, F b) {
  return {_mm512_add_ps(a.v, b.v)};
}
inline F operator-(F a, F b) {
  return {_mm512_sub_ps(a.v, b.v)};
}
inline F operator*(F a, F b) {
  return {_mm512_mul_ps(a.v, b.v)};
}
inline F operator/(F a, F b) {
  return {_mm512_div_ps(a.v, b.v)};
}
inline F fmadd(F a, F b, F c) {
  return {_mm512_fmadd_ps(a.v, b.v, c.v)};
}
inline F fnmadd(F a, F b, F c) {
  return {_mm512_fnmadd_ps(a.v, b.v, c.v)};
}
// Full-mask forms with an explicit pass-through: GCC 12 warns (-Wuninitialized, PR105593) about
// the _mm512_undefined_ps() inside the unmasked intrinsics.
inline F min(F a, F b) {
  return {_mm512_mask_min_ps(a.v, 0xFFFF, a.v, b.v)};
}
inline F max(F a, F b) {
  return {_mm512_mask_max_ps(a.v, 0xFFFF, a.v, b.v)};
}
inline F abs(F a) {
  return {_mm512_abs_ps(a.v)};
}

inline M all_lanes() {
  return 0xFFFF;
}
inline M first_lanes(int n) {
  return n >= 16 ? M(0xFFFF) : M((1u << n) - 1u);
}
inline M cmp_ge(F a, F b) {
  return _mm512_cmp_ps_mask(a.v, b.v, _CMP_GE_OQ);
}
inline M cmp_ge(M k, F a, F b) {
  return _mm512_mask_cmp_ps_mask(k, a.v, b.v, _CMP_GE_OQ);
}
inline M cmp_gt(M k, F a, F b) {
  return _mm512_mask_cmp_ps_mask(k, a.v, b.v, _CMP_GT_OQ);
}
inline M cmp_lt(M k, F a, F b) {
  return _mm512_mask_cmp_ps_mask(k, a.v, b.v, _CMP_LT_OQ);
}
// Mask logic through the k-register intrinsics: plain integer operators make GCC move masks to
// general registers and back (kmovw), which costs several cycles each on AMD cores.
inline M mask_and(M a, M b) {
  return _kand_mask16(a, b);
}
inline M mask_andnot(M a, M b) {
  return _kandn_mask16(b, a);
}  // a AND NOT b
inline bool none(M k) {
  return _kortestz_mask16_u8(k, k) != 0;
}
inline int popcount(M k) {
  return __builtin_popcount(static_cast<unsigned>(k));
}

inline F select(M k, F if_true, F if_false) {
  return {_mm512_mask_blend_ps(k, if_false.v, if_true.v)};
}
inline F zero_unless(M k, F a) {
  return {_mm512_maskz_mov_ps(k, a.v)};
}

/// 2^x in the lanes of k (x ≥ −126 there), 0 elsewhere.
inline F exp2_masked(M k, F x) {
  const __m512 n =
      _mm512_mask_roundscale_ps(x.v, 0xFFFF, x.v, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m512 r = _mm512_sub_ps(x.v, n);
  __m512 p = _mm512_fmadd_ps(_mm512_set1_ps(kExp2C5), r, _mm512_set1_ps(kExp2C4));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kExp2C3));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kExp2C2));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(kExp2C1));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f));
  return {_mm512_maskz_scalef_ps(k, p, n)};
}

inline float reduce_add(F a) {
  return _mm512_reduce_add_ps(a.v);
}
inline float reduce_max(F a) {
  return _mm512_reduce_max_ps(a.v);
}

/// out[j] = Σ_lanes v[j] for j in 0..15, by a fixed butterfly of lane permutations.
inline void transpose_sum(const F (&v)[16], float* out) {
  // Level 1: for the pair (v[2j], v[2j+1]), lanes 0..7 hold v[2j] folded in half, 8..15 v[2j+1].
  const __m512i lo8 = _mm512_set_epi32(23, 22, 21, 20, 19, 18, 17, 16, 7, 6, 5, 4, 3, 2, 1, 0);
  const __m512i hi8 =
      _mm512_set_epi32(31, 30, 29, 28, 27, 26, 25, 24, 15, 14, 13, 12, 11, 10, 9, 8);
  __m512 a[8];
  for (int j = 0; j < 8; ++j)
    a[j] = _mm512_add_ps(_mm512_permutex2var_ps(v[2 * j].v, lo8, v[2 * j + 1].v),
                         _mm512_permutex2var_ps(v[2 * j].v, hi8, v[2 * j + 1].v));
  // Level 2: each 8-lane half folds into 4 lanes, interleaving a[2j] and a[2j+1] in groups of 4.
  const __m512i lo4 = _mm512_set_epi32(27, 26, 25, 24, 11, 10, 9, 8, 19, 18, 17, 16, 3, 2, 1, 0);
  const __m512i hi4 = _mm512_set_epi32(31, 30, 29, 28, 15, 14, 13, 12, 23, 22, 21, 20, 7, 6, 5, 4);
  __m512 b[4];
  for (int j = 0; j < 4; ++j)
    b[j] = _mm512_add_ps(_mm512_permutex2var_ps(a[2 * j], lo4, a[2 * j + 1]),
                         _mm512_permutex2var_ps(a[2 * j], hi4, a[2 * j + 1]));
  // Level 3: groups of 4 fold into 2.
  const __m512i lo2 = _mm512_set_epi32(29, 28, 13, 12, 25, 24, 9, 8, 21, 20, 5, 4, 17, 16, 1, 0);
  const __m512i hi2 = _mm512_set_epi32(31, 30, 15, 14, 27, 26, 11, 10, 23, 22, 7, 6, 19, 18, 3, 2);
  __m512 c[2];
  for (int j = 0; j < 2; ++j)
    c[j] = _mm512_add_ps(_mm512_permutex2var_ps(b[2 * j], lo2, b[2 * j + 1]),
                         _mm512_permutex2var_ps(b[2 * j], hi2, b[2 * j + 1]));
  // Level 4: pairs fold into 1.
  const __m512i lo1 = _mm512_set_epi32(30, 14, 28, 12, 26, 10, 24, 8, 22, 6, 20, 4, 18, 2, 16, 0);
  const __m512i hi1 = _mm512_set_epi32(31, 15, 29, 13, 27, 11, 25, 9, 23, 7, 21, 5, 19, 3, 17, 1);
  const __m512 d = _mm512_add_ps(_mm512_permutex2var_ps(c[0], lo1, c[1]),
                                 _mm512_permutex2var_ps(c[0], hi1, c[1]));
  // The butterfly leaves the sum of v[k] in the lane whose index is k with its 4 bits reversed
  // (each level's pair choice becomes one bit of the lane, in the opposite order); undo that.
  alignas(64) float tmp[16];
  _mm512_store_ps(tmp, d);
  for (int k = 0; k < 16; ++k) {
    const int lane = ((k & 1) << 3) | ((k & 2) << 1) | ((k & 4) >> 1) | ((k & 8) >> 3);
    out[k] = tmp[lane];
  }
}

// --- Additions for the per-Gaussian batch code (16 Gaussians per vector). ---
inline F operator-(F a) {
  return {_mm512_sub_ps(_mm512_setzero_ps(), a.v)};
}
inline F sqrt(F a) {
  return {_mm512_mask_sqrt_ps(a.v, 0xFFFF, a.v)};
}
inline F ceil(F a) {
  return {_mm512_mask_roundscale_ps(a.v, 0xFFFF, a.v, _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC)};
}
inline F floor(F a) {
  return {_mm512_mask_roundscale_ps(a.v, 0xFFFF, a.v, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC)};
}
inline M cmp_gt(F a, F b) {
  return _mm512_cmp_ps_mask(a.v, b.v, _CMP_GT_OQ);
}
inline M cmp_lt(F a, F b) {
  return _mm512_cmp_ps_mask(a.v, b.v, _CMP_LT_OQ);
}
inline M cmp_le(F a, F b) {
  return _mm512_cmp_ps_mask(a.v, b.v, _CMP_LE_OQ);
}
inline M cmp_le(M k, F a, F b) {
  return _mm512_mask_cmp_ps_mask(k, a.v, b.v, _CMP_LE_OQ);
}
/// Lanes that are finite (not NaN or ±inf).
inline M finite(F a) {
  return _mm512_cmp_ps_mask(_mm512_abs_ps(a.v), _mm512_set1_ps(3.4028235e38f), _CMP_LE_OQ);
}
inline M mask_or(M a, M b) {
  return _kor_mask16(a, b);
}
inline M mask_not(M a) {
  return _knot_mask16(a);
}
inline bool lane_set(M k, int l) {
  return (k >> l) & 1u;
}
inline std::uint32_t mask_bits(M k) {
  return k;
}
/// Non-temporal store of a full, 64-byte aligned line (no read for ownership).
inline void stream(float* p, F a) {
  _mm512_stream_ps(p, a.v);
}
/// Orders earlier non-temporal stores before later stores (other threads read them next).
inline void stream_fence() {
  _mm_sfence();
}
inline M mask_from_bits(std::uint32_t bits) {
  return static_cast<M>(bits);
}
inline F load_first(const float* p, int n) {
  return {_mm512_maskz_loadu_ps(first_lanes(n), p)};
}
inline void store_first(float* p, F a, int n) {
  _mm512_mask_storeu_ps(p, first_lanes(n), a.v);
}
inline float lane(F a, int l) {
  alignas(64) float t[16];
  _mm512_store_ps(t, a.v);
  return t[l];
}

/// e^x for x in about [−87, 88] (2^(x·log2 e) by exp2_masked).
inline F exp(F x) {
  const F y = min(max(x * set1(1.4426950408889634f), set1(-126.0f)), set1(126.0f));
  return exp2_masked(all_lanes(), y);
}

/// In-place 16×16 transpose: m[j] lane l ↔ m[l] lane j.
inline void transpose16(F (&m)[16]) {
  __m512 t[16], r[16];
  for (int i = 0; i < 16; ++i) r[i] = m[i].v;
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 4; ++i) {
    r[4 * i] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0x44);
    r[4 * i + 1] = _mm512_shuffle_ps(t[4 * i], t[4 * i + 2], 0xEE);
    r[4 * i + 2] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0x44);
    r[4 * i + 3] = _mm512_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0xEE);
  }
  for (int h = 0; h < 2; ++h)
    for (int i = 0; i < 4; ++i) {
      t[8 * h + i] = _mm512_shuffle_f32x4(r[8 * h + i], r[8 * h + 4 + i], 0x88);
      t[8 * h + 4 + i] = _mm512_shuffle_f32x4(r[8 * h + i], r[8 * h + 4 + i], 0xDD);
    }
  for (int i = 0; i < 8; ++i) {
    r[i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0x88);
    r[8 + i] = _mm512_shuffle_f32x4(t[i], t[8 + i], 0xDD);
  }
  for (int i = 0; i < 16; ++i) m[i].v = r[i];
}

/// De-interleaves `count` (≤ 16) consecutive xyz triples at p into x, y, z (zero past count).
inline void load_stride3(const float* p, int count, F& x, F& y, F& z) {
  const int total = 3 * count;
  const __m512 a = _mm512_maskz_loadu_ps(first_lanes(total), p);
  const __m512 b = _mm512_maskz_loadu_ps(first_lanes(std::max(0, total - 16)), p + 16);
  const __m512 c = _mm512_maskz_loadu_ps(first_lanes(std::max(0, total - 32)), p + 32);
  F* out[3] = {&x, &y, &z};
  for (int k = 0; k < 3; ++k) {
    alignas(64) std::int32_t i1[16], i2[16];
    for (int l = 0; l < 16; ++l) {
      const int e = 3 * l + k;
      i1[l] = e < 32 ? e : 0;
      i2[l] = e < 32 ? l : 16 + (e - 32);
    }
    const __m512 ab = _mm512_permutex2var_ps(a, _mm512_load_si512(i1), b);
    out[k]->v = _mm512_permutex2var_ps(ab, _mm512_load_si512(i2), c);
  }
}

/// De-interleaves `count` (≤ 16) consecutive quadruples at p (zero past count).
inline void load_stride4(const float* p, int count, F& w, F& x, F& y, F& z) {
  const int total = 4 * count;
  const __m512 a = _mm512_maskz_loadu_ps(first_lanes(total), p);
  const __m512 b = _mm512_maskz_loadu_ps(first_lanes(std::max(0, total - 16)), p + 16);
  const __m512 c = _mm512_maskz_loadu_ps(first_lanes(std::max(0, total - 32)), p + 32);
  const __m512 d = _mm512_maskz_loadu_ps(first_lanes(std::max(0, total - 48)), p + 48);
  F* out[4] = {&w, &x, &y, &z};
  for (int k = 0; k < 4; ++k) {
    alignas(64) std::int32_t i1[16];
    for (int l = 0; l < 16; ++l) i1[l] = (4 * l + k) & 31;
    const __m512i idx = _mm512_load_si512(i1);
    out[k]->v = _mm512_mask_blend_ps(0xFF00, _mm512_permutex2var_ps(a, idx, b),
                                     _mm512_permutex2var_ps(c, idx, d));
  }
}

/// log2(x) for positive normal x (relative error ~1e-7): exponent and mantissa in [√½, √2), then
/// the atanh series of ln m = 2·atanh((m − 1)/(m + 1)).
inline F log2(F x) {
  __m512 e = _mm512_getexp_ps(x.v);
  __m512 m = _mm512_getmant_ps(x.v, _MM_MANT_NORM_1_2, _MM_MANT_SIGN_src);
  const __mmask16 big = _mm512_cmp_ps_mask(m, _mm512_set1_ps(1.41421356f), _CMP_GT_OQ);
  m = _mm512_mask_mul_ps(m, big, m, _mm512_set1_ps(0.5f));
  e = _mm512_mask_add_ps(e, big, e, _mm512_set1_ps(1.0f));
  const __m512 f =
      _mm512_div_ps(_mm512_sub_ps(m, _mm512_set1_ps(1.0f)), _mm512_add_ps(m, _mm512_set1_ps(1.0f)));
  const __m512 f2 = _mm512_mul_ps(f, f);
  __m512 p = _mm512_fmadd_ps(f2, _mm512_set1_ps(1.0f / 9.0f), _mm512_set1_ps(1.0f / 7.0f));
  p = _mm512_fmadd_ps(p, f2, _mm512_set1_ps(1.0f / 5.0f));
  p = _mm512_fmadd_ps(p, f2, _mm512_set1_ps(1.0f / 3.0f));
  p = _mm512_fmadd_ps(p, f2, _mm512_set1_ps(1.0f));
  const __m512 ln_m = _mm512_mul_ps(_mm512_mul_ps(f, p), _mm512_set1_ps(2.0f));
  return {_mm512_fmadd_ps(ln_m, _mm512_set1_ps(1.4426950408889634f), e)};
}

/// Writes the indices i < n with any bit of (bits << shift) set in masks[i] to out, in order,
/// and returns their count; out must have room for n + 16 (whole vectors are stored).
inline int compress_indices(const std::uint16_t* masks, int n, int shift, unsigned bits,
                            std::uint32_t* out) {
  int count = 0;
  __m512i idx = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
  const __m512i sixteen = _mm512_set1_epi32(16);
  const __m512i b = _mm512_set1_epi32(static_cast<int>((bits << shift) & 0xFFFFu));
  for (int i = 0; i < n; i += 16) {
    const __mmask16 valid = first_lanes(n - i);
    const __m512i m = _mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(valid, masks + i));
    const __mmask16 k = _mm512_test_epi32_mask(m, b);
    // Register-form compress (the memory form is microcoded on some cores), then a full store.
    _mm512_storeu_si512(out + count, _mm512_maskz_compress_epi32(k, idx));
    count += __builtin_popcount(static_cast<unsigned>(k));
    idx = _mm512_add_epi32(idx, sixteen);
  }
  return count;
}

}  // namespace avx512

#elif defined(__AVX2__) && defined(__FMA__) && !defined(MVGSR_SIMD_PORTABLE)

// AVX2 + FMA (x86-64-v3: Intel Haswell and later, AMD Zen 1–3): one 16-lane vector is two 8-lane
// halves, a mask is two all-ones/zero lane vectors (what AVX2 compares return). Without this path
// such CPUs ran the portable loops, which GCC 12 vectorises poorly (masks as int arrays, selects
// lane by lane): 10× slower forward on a Zen 3 (`mvgsr-bench train`, README).
inline namespace avx2 {

inline constexpr const char* kIsa = "avx2";

struct F {
  __m256 lo, hi;
};
struct M {
  __m256 lo, hi;
};

inline F set1(float x) {
  const __m256 v = _mm256_set1_ps(x);
  return {v, v};
}
inline F zero() {
  return {_mm256_setzero_ps(), _mm256_setzero_ps()};
}
inline F load(const float* p) {
  return {_mm256_loadu_ps(p), _mm256_loadu_ps(p + 8)};
}
inline void store(float* p, F a) {
  _mm256_storeu_ps(p, a.lo);
  _mm256_storeu_ps(p + 8, a.hi);
}
inline F iota() {
  return {_mm256_set_ps(7, 6, 5, 4, 3, 2, 1, 0), _mm256_set_ps(15, 14, 13, 12, 11, 10, 9, 8)};
}
inline F operator+(F a, F b) {
  return {_mm256_add_ps(a.lo, b.lo), _mm256_add_ps(a.hi, b.hi)};
}
inline F operator-(F a, F b) {
  return {_mm256_sub_ps(a.lo, b.lo), _mm256_sub_ps(a.hi, b.hi)};
}
inline F operator*(F a, F b) {
  return {_mm256_mul_ps(a.lo, b.lo), _mm256_mul_ps(a.hi, b.hi)};
}
inline F operator/(F a, F b) {
  return {_mm256_div_ps(a.lo, b.lo), _mm256_div_ps(a.hi, b.hi)};
}
inline F fmadd(F a, F b, F c) {
  return {_mm256_fmadd_ps(a.lo, b.lo, c.lo), _mm256_fmadd_ps(a.hi, b.hi, c.hi)};
}
inline F fnmadd(F a, F b, F c) {
  return {_mm256_fnmadd_ps(a.lo, b.lo, c.lo), _mm256_fnmadd_ps(a.hi, b.hi, c.hi)};
}
inline F min(F a, F b) {
  return {_mm256_min_ps(a.lo, b.lo), _mm256_min_ps(a.hi, b.hi)};
}
inline F max(F a, F b) {
  return {_mm256_max_ps(a.lo, b.lo), _mm256_max_ps(a.hi, b.hi)};
}
inline F abs(F a) {
  const __m256 sign = _mm256_set1_ps(-0.0f);
  return {_mm256_andnot_ps(sign, a.lo), _mm256_andnot_ps(sign, a.hi)};
}

inline M all_lanes() {
  const __m256 ones = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
  return {ones, ones};
}
inline M first_lanes(int n) {
  const __m256i k = _mm256_set1_epi32(n);
  return {
      _mm256_castsi256_ps(_mm256_cmpgt_epi32(k, _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0))),
      _mm256_castsi256_ps(_mm256_cmpgt_epi32(k, _mm256_set_epi32(15, 14, 13, 12, 11, 10, 9, 8)))};
}
template <int kPredicate>
inline M compare(F a, F b) {
  return {_mm256_cmp_ps(a.lo, b.lo, kPredicate), _mm256_cmp_ps(a.hi, b.hi, kPredicate)};
}
inline M mask_and(M a, M b) {
  return {_mm256_and_ps(a.lo, b.lo), _mm256_and_ps(a.hi, b.hi)};
}
inline M mask_andnot(M a, M b) {  // a AND NOT b
  return {_mm256_andnot_ps(b.lo, a.lo), _mm256_andnot_ps(b.hi, a.hi)};
}
inline M cmp_ge(F a, F b) {
  return compare<_CMP_GE_OQ>(a, b);
}
inline M cmp_ge(M k, F a, F b) {
  return mask_and(k, compare<_CMP_GE_OQ>(a, b));
}
inline M cmp_gt(M k, F a, F b) {
  return mask_and(k, compare<_CMP_GT_OQ>(a, b));
}
inline M cmp_lt(M k, F a, F b) {
  return mask_and(k, compare<_CMP_LT_OQ>(a, b));
}
inline std::uint32_t mask_bits(M k) {
  return static_cast<std::uint32_t>(_mm256_movemask_ps(k.lo)) |
         (static_cast<std::uint32_t>(_mm256_movemask_ps(k.hi)) << 8);
}
inline bool none(M k) {
  return _mm256_testz_ps(k.lo, k.lo) && _mm256_testz_ps(k.hi, k.hi);
}
inline int popcount(M k) {
  return __builtin_popcount(mask_bits(k));
}

inline F select(M k, F if_true, F if_false) {
  return {_mm256_blendv_ps(if_false.lo, if_true.lo, k.lo),
          _mm256_blendv_ps(if_false.hi, if_true.hi, k.hi)};
}
inline F zero_unless(M k, F a) {
  return {_mm256_and_ps(k.lo, a.lo), _mm256_and_ps(k.hi, a.hi)};
}

namespace half {
// 2^x for one half, x clamped to [−126, 127] (so every lane's exponent bits are valid).
inline __m256 exp2_half(__m256 x) {
  x = _mm256_min_ps(_mm256_max_ps(x, _mm256_set1_ps(-126.0f)), _mm256_set1_ps(127.0f));
  const __m256 n = _mm256_round_ps(x, _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  const __m256 r = _mm256_sub_ps(x, n);
  __m256 p = _mm256_fmadd_ps(_mm256_set1_ps(kExp2C5), r, _mm256_set1_ps(kExp2C4));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kExp2C3));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kExp2C2));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(kExp2C1));
  p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f));
  const __m256i bits =
      _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(p, _mm256_castsi256_ps(bits));
}
// Sum of the 8 lanes of a in a fixed order: l + (l+4), then + (l+2), then + (l+1).
inline float hsum(__m256 a) {
  __m128 s = _mm_add_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));  // l + (l+4)
  s = _mm_add_ps(s, _mm_movehl_ps(s, s));                                         // + (l+2)
  s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 1));                                     // + (l+1)
  return _mm_cvtss_f32(s);
}
inline float hmax(__m256 a) {
  __m128 s = _mm_max_ps(_mm256_castps256_ps128(a), _mm256_extractf128_ps(a, 1));
  s = _mm_max_ps(s, _mm_movehl_ps(s, s));
  s = _mm_max_ss(s, _mm_shuffle_ps(s, s, 1));
  return _mm_cvtss_f32(s);
}
// In-place transpose of the 8×8 block r[0..7].
inline void transpose8(__m256 (&r)[8]) {
  __m256 t[8], u[8];
  for (int i = 0; i < 4; ++i) {
    t[2 * i] = _mm256_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm256_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int i = 0; i < 2; ++i) {
    u[4 * i] = _mm256_shuffle_ps(t[4 * i], t[4 * i + 2], 0x44);
    u[4 * i + 1] = _mm256_shuffle_ps(t[4 * i], t[4 * i + 2], 0xEE);
    u[4 * i + 2] = _mm256_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0x44);
    u[4 * i + 3] = _mm256_shuffle_ps(t[4 * i + 1], t[4 * i + 3], 0xEE);
  }
  for (int i = 0; i < 4; ++i) {
    r[i] = _mm256_permute2f128_ps(u[i], u[4 + i], 0x20);
    r[4 + i] = _mm256_permute2f128_ps(u[i], u[4 + i], 0x31);
  }
}
}  // namespace half

/// 2^x in the lanes of k (x ≥ −126 there), 0 elsewhere.
inline F exp2_masked(M k, F x) {
  return zero_unless(k, {half::exp2_half(x.lo), half::exp2_half(x.hi)});
}

// Same pairwise order as the portable path: l + (l+8), then + (l+4), + (l+2), + (l+1).
inline float reduce_add(F a) {
  return half::hsum(_mm256_add_ps(a.lo, a.hi));
}
inline float reduce_max(F a) {
  return half::hmax(_mm256_max_ps(a.lo, a.hi));
}

/// out[j] = Σ_lanes v[j] for j in 0..15: halves added, then an 8×8 transpose per 8 vectors and
/// a vertical sum.
inline void transpose_sum(const F (&v)[16], float* out) {
  for (int g = 0; g < 2; ++g) {
    __m256 r[8];
    for (int j = 0; j < 8; ++j) r[j] = _mm256_add_ps(v[8 * g + j].lo, v[8 * g + j].hi);
    half::transpose8(r);
    const __m256 s =
        _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(r[0], r[4]), _mm256_add_ps(r[2], r[6])),
                      _mm256_add_ps(_mm256_add_ps(r[1], r[5]), _mm256_add_ps(r[3], r[7])));
    _mm256_storeu_ps(out + 8 * g, s);
  }
}

// --- Additions for the per-Gaussian batch code (16 Gaussians per vector). ---
inline F operator-(F a) {
  const __m256 sign = _mm256_set1_ps(-0.0f);
  return {_mm256_xor_ps(a.lo, sign), _mm256_xor_ps(a.hi, sign)};
}
inline F sqrt(F a) {
  return {_mm256_sqrt_ps(a.lo), _mm256_sqrt_ps(a.hi)};
}
inline F ceil(F a) {
  return {_mm256_ceil_ps(a.lo), _mm256_ceil_ps(a.hi)};
}
inline F floor(F a) {
  return {_mm256_floor_ps(a.lo), _mm256_floor_ps(a.hi)};
}
inline M cmp_gt(F a, F b) {
  return compare<_CMP_GT_OQ>(a, b);
}
inline M cmp_lt(F a, F b) {
  return compare<_CMP_LT_OQ>(a, b);
}
inline M cmp_le(F a, F b) {
  return compare<_CMP_LE_OQ>(a, b);
}
inline M cmp_le(M k, F a, F b) {
  return mask_and(k, compare<_CMP_LE_OQ>(a, b));
}
/// Lanes that are finite (not NaN or ±inf).
inline M finite(F a) {
  return compare<_CMP_LE_OQ>(abs(a), set1(3.4028235e38f));
}
inline M mask_or(M a, M b) {
  return {_mm256_or_ps(a.lo, b.lo), _mm256_or_ps(a.hi, b.hi)};
}
inline M mask_not(M a) {
  const M ones = all_lanes();
  return {_mm256_xor_ps(a.lo, ones.lo), _mm256_xor_ps(a.hi, ones.hi)};
}
inline bool lane_set(M k, int l) {
  return (mask_bits(k) >> l) & 1u;
}
/// Non-temporal store of a full, 64-byte aligned line (no read for ownership).
inline void stream(float* p, F a) {
  _mm256_stream_ps(p, a.lo);
  _mm256_stream_ps(p + 8, a.hi);
}
/// Orders earlier non-temporal stores before later stores (other threads read them next).
inline void stream_fence() {
  _mm_sfence();
}
inline M mask_from_bits(std::uint32_t bits) {
  const __m256i b = _mm256_set1_epi32(static_cast<int>(bits));
  const __m256i lo = _mm256_set_epi32(128, 64, 32, 16, 8, 4, 2, 1);
  const __m256i hi = _mm256_slli_epi32(lo, 8);
  return {_mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(b, lo), lo)),
          _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(b, hi), hi))};
}
// Masked moves only where a half is partial: AMD's VMASKMOVPS store is microcoded (Zen 2/3:
// about one per 12 cycles, against one plain store per cycle), and most calls move whole vectors.
inline F load_first(const float* p, int n) {
  if (n >= 16) return {_mm256_loadu_ps(p), _mm256_loadu_ps(p + 8)};
  const M k = first_lanes(n);  // masked-off lanes are not read (no fault past the end)
  if (n >= 8) return {_mm256_loadu_ps(p), _mm256_maskload_ps(p + 8, _mm256_castps_si256(k.hi))};
  return {_mm256_maskload_ps(p, _mm256_castps_si256(k.lo)), _mm256_setzero_ps()};
}
inline void store_first(float* p, F a, int n) {
  if (n >= 16) {
    _mm256_storeu_ps(p, a.lo);
    _mm256_storeu_ps(p + 8, a.hi);
    return;
  }
  const M k = first_lanes(n);
  if (n >= 8) {
    _mm256_storeu_ps(p, a.lo);
    _mm256_maskstore_ps(p + 8, _mm256_castps_si256(k.hi), a.hi);
  } else {
    _mm256_maskstore_ps(p, _mm256_castps_si256(k.lo), a.lo);
  }
}
inline float lane(F a, int l) {
  alignas(32) float t[16];
  store(t, a);
  return t[l];
}

/// e^x for x in about [−87, 88] (2^(x·log2 e) by exp2_masked).
inline F exp(F x) {
  const F y = min(max(x * set1(1.4426950408889634f), set1(-126.0f)), set1(126.0f));
  return exp2_masked(all_lanes(), y);
}

/// In-place 16×16 transpose: m[j] lane l ↔ m[l] lane j, as four 8×8 blocks.
inline void transpose16(F (&m)[16]) {
  __m256 a[8], b[8], c[8], d[8];  // rows 0–7 lo / hi, rows 8–15 lo / hi
  for (int i = 0; i < 8; ++i) {
    a[i] = m[i].lo;
    b[i] = m[i].hi;
    c[i] = m[8 + i].lo;
    d[i] = m[8 + i].hi;
  }
  half::transpose8(a);
  half::transpose8(b);
  half::transpose8(c);
  half::transpose8(d);
  for (int i = 0; i < 8; ++i) {
    m[i] = {a[i], c[i]};
    m[8 + i] = {b[i], d[i]};
  }
}

/// De-interleaves `count` (≤ 16) consecutive xyz triples at p into x, y, z (zero past count).
inline void load_stride3(const float* p, int count, F& x, F& y, F& z) {
  alignas(32) float t[3][16] = {};
  for (int l = 0; l < count; ++l)
    for (int k = 0; k < 3; ++k) t[k][l] = p[3 * l + k];
  x = load(t[0]);
  y = load(t[1]);
  z = load(t[2]);
}

/// De-interleaves `count` (≤ 16) consecutive quadruples at p (zero past count).
inline void load_stride4(const float* p, int count, F& w, F& x, F& y, F& z) {
  alignas(32) float t[4][16] = {};
  for (int l = 0; l < count; ++l)
    for (int k = 0; k < 4; ++k) t[k][l] = p[4 * l + k];
  w = load(t[0]);
  x = load(t[1]);
  y = load(t[2]);
  z = load(t[3]);
}

/// log2(x) for positive normal x (relative error ~1e-7); the method of the AVX-512 form, with the
/// exponent and mantissa taken from the bits.
inline F log2(F x) {
  const auto one = [](__m256 v) {
    const __m256i bits = _mm256_castps_si256(v);
    __m256 e = _mm256_sub_ps(
        _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32(bits, 23), _mm256_set1_epi32(255))),
        _mm256_set1_ps(127.0f));
    __m256 m = _mm256_castsi256_ps(_mm256_or_si256(
        _mm256_and_si256(bits, _mm256_set1_epi32(0x7FFFFF)), _mm256_set1_epi32(0x3F800000)));
    const __m256 big = _mm256_cmp_ps(m, _mm256_set1_ps(1.41421356f), _CMP_GT_OQ);
    m = _mm256_blendv_ps(m, _mm256_mul_ps(m, _mm256_set1_ps(0.5f)), big);
    e = _mm256_add_ps(e, _mm256_and_ps(big, _mm256_set1_ps(1.0f)));
    const __m256 f = _mm256_div_ps(_mm256_sub_ps(m, _mm256_set1_ps(1.0f)),
                                   _mm256_add_ps(m, _mm256_set1_ps(1.0f)));
    const __m256 f2 = _mm256_mul_ps(f, f);
    __m256 p = _mm256_fmadd_ps(f2, _mm256_set1_ps(1.0f / 9.0f), _mm256_set1_ps(1.0f / 7.0f));
    p = _mm256_fmadd_ps(p, f2, _mm256_set1_ps(1.0f / 5.0f));
    p = _mm256_fmadd_ps(p, f2, _mm256_set1_ps(1.0f / 3.0f));
    p = _mm256_fmadd_ps(p, f2, _mm256_set1_ps(1.0f));
    const __m256 ln_m = _mm256_mul_ps(_mm256_mul_ps(f, p), _mm256_set1_ps(2.0f));
    return _mm256_fmadd_ps(ln_m, _mm256_set1_ps(1.4426950408889634f), e);
  };
  return {one(x.lo), one(x.hi)};
}

/// Writes the indices i < n with any bit of (bits << shift) set in masks[i] to out, in order,
/// and returns their count; out must have room for n + 16. Branch-free: every index is stored,
/// the count advances only past the selected ones.
inline int compress_indices(const std::uint16_t* masks, int n, int shift, unsigned bits,
                            std::uint32_t* out) {
  int count = 0;
  const unsigned b = (bits << shift) & 0xFFFFu;
  for (int i = 0; i < n; ++i) {
    out[count] = static_cast<std::uint32_t>(i);
    count += (masks[i] & b) != 0;
  }
  return count;
}

}  // namespace avx2

#else  // portable

inline namespace portable {

inline constexpr const char* kIsa = "portable";

struct F {
  float v[16];
};
struct M {
  std::int32_t m[16];
};

inline F set1(float x) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = x;
  return r;
}
inline F zero() {
  return set1(0.0f);
}
inline F load(const float* p) {
  F r;
  std::memcpy(r.v, p, sizeof(r.v));
  return r;
}
inline void store(float* p, F a) {
  std::memcpy(p, a.v, sizeof(a.v));
}
inline F iota() {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = static_cast<float>(l);
  return r;
}
#define MVGSR_SIMD_BINOP(op)                                \
  inline F operator op(F a, F b) {                          \
    F r;                                                    \
    for (int l = 0; l < 16; ++l) r.v[l] = a.v[l] op b.v[l]; \
    return r;                                               \
  }
MVGSR_SIMD_BINOP(+)
MVGSR_SIMD_BINOP(-)
MVGSR_SIMD_BINOP(*)
MVGSR_SIMD_BINOP(/)
#undef MVGSR_SIMD_BINOP
// Not fused: the splat target builds with -ffp-contract=off so these stay two roundings on every
// ISA (std::fma would be a library call where the target has no FMA).
inline F fmadd(F a, F b, F c) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = a.v[l] * b.v[l] + c.v[l];
  return r;
}
inline F fnmadd(F a, F b, F c) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = c.v[l] - a.v[l] * b.v[l];
  return r;
}
inline F min(F a, F b) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = a.v[l] < b.v[l] ? a.v[l] : b.v[l];
  return r;
}
inline F max(F a, F b) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = a.v[l] > b.v[l] ? a.v[l] : b.v[l];
  return r;
}
inline F abs(F a) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = a.v[l] < 0.0f ? -a.v[l] : a.v[l];
  return r;
}

inline M all_lanes() {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = -1;
  return r;
}
inline M first_lanes(int n) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = l < n ? -1 : 0;
  return r;
}
inline M cmp_ge(F a, F b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = a.v[l] >= b.v[l] ? -1 : 0;
  return r;
}
inline M cmp_ge(M k, F a, F b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = k.m[l] & (a.v[l] >= b.v[l] ? -1 : 0);
  return r;
}
inline M cmp_gt(M k, F a, F b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = k.m[l] & (a.v[l] > b.v[l] ? -1 : 0);
  return r;
}
inline M cmp_lt(M k, F a, F b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = k.m[l] & (a.v[l] < b.v[l] ? -1 : 0);
  return r;
}
inline M mask_and(M a, M b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = a.m[l] & b.m[l];
  return r;
}
inline M mask_andnot(M a, M b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = a.m[l] & ~b.m[l];
  return r;
}
inline bool none(M k) {
  std::int32_t acc = 0;
  for (int l = 0; l < 16; ++l) acc |= k.m[l];
  return acc == 0;
}
inline int popcount(M k) {
  int n = 0;
  for (int l = 0; l < 16; ++l) n += k.m[l] & 1;
  return n;
}

inline F select(M k, F if_true, F if_false) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = k.m[l] ? if_true.v[l] : if_false.v[l];
  return r;
}
inline F zero_unless(M k, F a) {
  return select(k, a, zero());
}

/// 2^x in the lanes of k (x ≥ −126 there), 0 elsewhere.
inline F exp2_masked(M k, F x) {
  F r;
  for (int l = 0; l < 16; ++l) {
    const float xl = x.v[l] < -126.0f ? -126.0f : (x.v[l] > 127.0f ? 127.0f : x.v[l]);
    // Round to nearest by the 1.5·2^23 trick (exact for |x| < 2^22; no library call).
    const float n = (xl + 12582912.0f) - 12582912.0f;
    const float rr = xl - n;
    float p = kExp2C5 * rr + kExp2C4;
    p = p * rr + kExp2C3;
    p = p * rr + kExp2C2;
    p = p * rr + kExp2C1;
    p = p * rr + 1.0f;
    const std::int32_t bits = (static_cast<std::int32_t>(n) + 127) << 23;
    float scale;
    std::memcpy(&scale, &bits, sizeof(scale));
    r.v[l] = k.m[l] ? p * scale : 0.0f;
  }
  return r;
}

inline float reduce_add(F a) {
  // Pairwise, fixed order.
  float t[8];
  for (int l = 0; l < 8; ++l) t[l] = a.v[l] + a.v[l + 8];
  for (int l = 0; l < 4; ++l) t[l] = t[l] + t[l + 4];
  for (int l = 0; l < 2; ++l) t[l] = t[l] + t[l + 2];
  return t[0] + t[1];
}
inline float reduce_max(F a) {
  float m = a.v[0];
  for (int l = 1; l < 16; ++l) m = a.v[l] > m ? a.v[l] : m;
  return m;
}
inline void transpose_sum(const F (&v)[16], float* out) {
  for (int k = 0; k < 16; ++k) out[k] = reduce_add(v[k]);
}

// --- Additions for the per-Gaussian batch code (16 Gaussians per vector). ---
inline F operator-(F a) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = -a.v[l];
  return r;
}
inline F sqrt(F a) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = std::sqrt(a.v[l]);
  return r;
}
inline F ceil(F a) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = std::ceil(a.v[l]);
  return r;
}
inline F floor(F a) {
  F r;
  for (int l = 0; l < 16; ++l) r.v[l] = std::floor(a.v[l]);
  return r;
}
inline M cmp_gt(F a, F b) {
  return cmp_gt(all_lanes(), a, b);
}
inline M cmp_lt(F a, F b) {
  return cmp_lt(all_lanes(), a, b);
}
inline M cmp_le(M k, F a, F b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = k.m[l] & (a.v[l] <= b.v[l] ? -1 : 0);
  return r;
}
inline M cmp_le(F a, F b) {
  return cmp_le(all_lanes(), a, b);
}
inline M finite(F a) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = std::isfinite(a.v[l]) ? -1 : 0;
  return r;
}
inline M mask_or(M a, M b) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = a.m[l] | b.m[l];
  return r;
}
inline M mask_not(M a) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = ~a.m[l];
  return r;
}
inline bool lane_set(M k, int l) {
  return k.m[l] != 0;
}
inline std::uint32_t mask_bits(M k) {
  std::uint32_t b = 0;
  for (int l = 0; l < 16; ++l) b |= static_cast<std::uint32_t>(k.m[l] & 1) << l;
  return b;
}
inline M mask_from_bits(std::uint32_t bits) {
  M r;
  for (int l = 0; l < 16; ++l) r.m[l] = (bits >> l) & 1u ? -1 : 0;
  return r;
}
inline F load_first(const float* p, int n) {
  F r = zero();
  for (int l = 0; l < n && l < 16; ++l) r.v[l] = p[l];
  return r;
}
inline void store_first(float* p, F a, int n) {
  for (int l = 0; l < n && l < 16; ++l) p[l] = a.v[l];
}
inline float lane(F a, int l) {
  return a.v[l];
}
#if defined(__SSE__)
/// Non-temporal store of a full, 64-byte aligned line (no read for ownership).
inline void stream(float* p, F a) {
  for (int k = 0; k < 16; k += 4) _mm_stream_ps(p + k, _mm_loadu_ps(a.v + k));
}
inline void stream_fence() {
  _mm_sfence();
}
#else
inline void stream(float* p, F a) {
  store(p, a);
}
inline void stream_fence() {}
#endif

/// e^x (2^(x·log2 e) by exp2_masked).
inline F exp(F x) {
  const F y = min(max(x * set1(1.4426950408889634f), set1(-126.0f)), set1(126.0f));
  return exp2_masked(all_lanes(), y);
}

inline void transpose16(F (&m)[16]) {
  for (int j = 0; j < 16; ++j)
    for (int l = j + 1; l < 16; ++l) std::swap(m[j].v[l], m[l].v[j]);
}

inline void load_stride3(const float* p, int count, F& x, F& y, F& z) {
  x = y = z = zero();
  for (int l = 0; l < count; ++l) {
    x.v[l] = p[3 * l];
    y.v[l] = p[3 * l + 1];
    z.v[l] = p[3 * l + 2];
  }
}

inline void load_stride4(const float* p, int count, F& w, F& x, F& y, F& z) {
  w = x = y = z = zero();
  for (int l = 0; l < count; ++l) {
    w.v[l] = p[4 * l];
    x.v[l] = p[4 * l + 1];
    y.v[l] = p[4 * l + 2];
    z.v[l] = p[4 * l + 3];
  }
}

/// log2(x) for positive normal x (relative error ~1e-7); same method as the AVX-512 form.
inline F log2(F x) {
  F r;
  for (int l = 0; l < 16; ++l) {
    std::uint32_t bits;
    std::memcpy(&bits, &x.v[l], sizeof(bits));
    float e = static_cast<float>(static_cast<std::int32_t>((bits >> 23) & 255u) - 127);
    const std::uint32_t mb = (bits & 0x7FFFFFu) | 0x3F800000u;
    float m;
    std::memcpy(&m, &mb, sizeof(m));
    if (m > 1.41421356f) {
      m *= 0.5f;
      e += 1.0f;
    }
    const float f = (m - 1.0f) / (m + 1.0f), f2 = f * f;
    float p = f2 * (1.0f / 9.0f) + (1.0f / 7.0f);
    p = p * f2 + (1.0f / 5.0f);
    p = p * f2 + (1.0f / 3.0f);
    p = p * f2 + 1.0f;
    r.v[l] = (f * p * 2.0f) * 1.4426950408889634f + e;
  }
  return r;
}

inline int compress_indices(const std::uint16_t* masks, int n, int shift, unsigned bits,
                            std::uint32_t* out) {
  int count = 0;
  const unsigned b = (bits << shift) & 0xFFFFu;
  for (int i = 0; i < n; ++i)
    if (masks[i] & b) out[count++] = static_cast<std::uint32_t>(i);
  return count;
}

}  // namespace portable

#endif

}  // namespace mvgsr::splat::simd
