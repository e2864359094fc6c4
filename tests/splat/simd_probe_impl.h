#pragma once
// The probe body; included by exactly one TU per implementation, after simd16.h (see
// simd_probe.h). Internal linkage: each TU gets its own copy over its own inline namespace.

#include <cmath>
#include <cstring>

#include "simd_probe.h"

namespace mvgsr::splat::test {
namespace {

SimdProbe run_simd_probe(std::span<const float> in) {
  using namespace simd;
  SimdProbe p;
  p.isa = kIsa;
  const auto put = [](std::vector<float>& out, F v) {
    float t[16];
    store(t, v);
    out.insert(out.end(), t, t + 16);
  };
  const auto put_mask = [&](M k) { p.bits.push_back(mask_bits(k)); };
  const float* const x = in.data();
  const F a = load(x), b = load(x + 16), c = load(x + 32);
  const F e =
      load(x + 48);  // exponents in [−130, 20] (clamped below −126 by the callers' contract)
  const F pos = load(x + 64);  // positive normal numbers over many octaves
  const F big = load(x + 80);  // values with fractional parts for ceil/floor
  put(p.exact, a + b);
  put(p.exact, a - b);
  put(p.exact, a * b);
  put(p.exact, a / c);
  put(p.exact, min(a, b));
  put(p.exact, max(a, b));
  put(p.exact, abs(a));
  put(p.exact, -a);
  put(p.exact, sqrt(pos));
  put(p.exact, ceil(big));
  put(p.exact, floor(big));
  put(p.exact, iota());
  put(p.exact, set1(x[5]));
  put(p.exact, zero());
  put(p.approx, fmadd(a, b, c));
  put(p.approx, fnmadd(a, b, c));
  const M k1 = cmp_ge(a, b), k2 = cmp_gt(b, c), k3 = cmp_lt(a, c);
  for (const M k : {k1, k2, k3, cmp_le(a, b), cmp_ge(k2, a, c), cmp_gt(k1, b, c), cmp_lt(k2, a, b),
                    cmp_le(k3, c, a), mask_and(k1, k2), mask_andnot(k1, k2), mask_or(k1, k3),
                    mask_not(k2), all_lanes()})
    put_mask(k);
  for (int n = 0; n <= 16; ++n) {
    put_mask(first_lanes(n));
    p.bits.push_back(static_cast<std::uint32_t>(popcount(first_lanes(n))));
    p.bits.push_back(none(first_lanes(n)) ? 1u : 0u);
    put(p.exact, load_first(x + 96, n));
    float t[16];
    store(t, set1(-1.0f));
    store_first(t, b, n);
    p.exact.insert(p.exact.end(), t, t + 16);
  }
  for (const std::uint32_t m : {0u, 1u, 0x8000u, 0xA5C3u, 0xFFFFu, 0x0F0Fu}) {
    const M k = mask_from_bits(m);
    put_mask(k);
    for (int l = 0; l < 16; ++l) p.bits.push_back(lane_set(k, l) ? 1u : 0u);
  }
  put(p.exact, select(k1, a, b));
  put(p.exact, zero_unless(k3, c));
  for (int l = 0; l < 16; ++l) p.exact.push_back(lane(c, l));
  {
    float special[16];
    store(special, a);
    special[1] = INFINITY;
    special[4] = -INFINITY;
    special[9] = NAN;
    special[12] = 3.4028235e38f;
    put_mask(finite(load(special)));
  }
  // exp2 in the lanes of k1 (x clamped to ≥ −126 as the kernels guarantee), e^x, log2.
  put(p.approx, exp2_masked(k1, max(e, set1(-126.0f))));
  put(p.approx, exp2_masked(all_lanes(), max(e, set1(-126.0f))));
  put(p.approx, exp(a * set1(8.0f)));
  put(p.approx, log2(pos));
  p.sums.push_back(reduce_add(a));
  p.exact.push_back(reduce_max(a));
  {
    F v[16];
    for (int j = 0; j < 16; ++j) v[j] = load(x + 112 + 16 * j);
    float sums[16];
    transpose_sum(v, sums);
    p.sums.insert(p.sums.end(), sums, sums + 16);
    transpose16(v);
    for (const F& r : v) put(p.exact, r);
  }
  for (int count = 0; count <= 16; ++count) {
    F sx, sy, sz, sw;
    load_stride3(x + 112, count, sx, sy, sz);
    put(p.exact, sx);
    put(p.exact, sy);
    put(p.exact, sz);
    load_stride4(x + 112, count, sw, sx, sy, sz);
    put(p.exact, sw);
    put(p.exact, sx);
    put(p.exact, sy);
    put(p.exact, sz);
  }
  {
    alignas(64) float line[16];
    stream(line, b);
    stream_fence();
    p.exact.insert(p.exact.end(), line, line + 16);
  }
  {
    std::uint16_t masks[37];
    for (int i = 0; i < 37; ++i) masks[i] = static_cast<std::uint16_t>((i * 2654435761u) >> 7);
    for (const int shift : {0, 3, 15}) {
      std::uint32_t out[37 + 16];
      const int m = compress_indices(masks, 37, shift, 1u, out);
      p.bits.push_back(static_cast<std::uint32_t>(m));
      p.bits.insert(p.bits.end(), out, out + m);
    }
  }
  return p;
}

}  // namespace
}  // namespace mvgsr::splat::test
