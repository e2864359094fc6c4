// The build's SIMD implementation (AVX-512, AVX2 or portable) against the portable one and
// against scalar math, lane by lane.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "simd16.h"
#include "simd_probe_impl.h"

namespace mvgsr::splat::test {
SimdProbe simd_probe_native(std::span<const float> in) {
  return run_simd_probe(in);
}
}  // namespace mvgsr::splat::test

namespace {

using mvgsr::splat::test::kSimdProbeInputs;

std::vector<float> probe_inputs(unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-4.0f, 4.0f), ex(-130.0f, 20.0f), oct(-40.0f, 40.0f);
  std::vector<float> in(kSimdProbeInputs);
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = u(rng);
  for (int l = 0; l < 16; ++l) {
    in[32 + l] = (l % 2 ? 1.0f : -1.0f) * (0.25f + std::abs(in[32 + l]));  // divisors away from 0
    in[48 + l] = ex(rng);
    in[64 + l] = std::exp2(oct(rng));
    in[80 + l] = 1000.0f * in[80 + l];
  }
  in[3] = in[19];  // ties for the compares
  in[16 + 7] = in[7];
  return in;
}

bool same_bits(float a, float b) {
  return std::memcmp(&a, &b, sizeof(float)) == 0;
}

}  // namespace

TEST_CASE("splat/simd: the build's 16-lane vectors agree with the portable ones, lane by lane") {
  for (const unsigned seed : {1u, 2u, 3u}) {
    const std::vector<float> in = probe_inputs(seed);
    const auto native = mvgsr::splat::test::simd_probe_native(in);
    const auto portable = mvgsr::splat::test::simd_probe_portable(in);
    INFO("native isa ", native.isa, ", seed ", seed);
    CHECK(portable.isa == "portable");
    REQUIRE(native.exact.size() == portable.exact.size());
    REQUIRE(native.approx.size() == portable.approx.size());
    REQUIRE(native.bits.size() == portable.bits.size());
    int exact_bad = 0, approx_bad = 0, bits_bad = 0;
    for (std::size_t i = 0; i < native.exact.size(); ++i)
      if (!same_bits(native.exact[i], portable.exact[i])) {
        if (++exact_bad <= 5)
          MESSAGE("exact #", i, ": ", native.exact[i], " vs ", portable.exact[i]);
      }
    for (std::size_t i = 0; i < native.approx.size(); ++i) {
      const float n = native.approx[i], q = portable.approx[i];
      if (!(std::abs(n - q) <= 2e-6f * std::max(std::abs(n), std::abs(q)) + 1e-30f)) {
        if (++approx_bad <= 5) MESSAGE("approx #", i, ": ", n, " vs ", q);
      }
    }
    // Sums of 16 terms in ±4 of mixed sign cancel: bounded by the terms' size, not the result's.
    REQUIRE(native.sums.size() == portable.sums.size());
    for (std::size_t i = 0; i < native.sums.size(); ++i)
      if (!(std::abs(native.sums[i] - portable.sums[i]) <= 1e-5f)) {
        if (++approx_bad <= 5) MESSAGE("sum #", i, ": ", native.sums[i], " vs ", portable.sums[i]);
      }
    for (std::size_t i = 0; i < native.bits.size(); ++i)
      if (native.bits[i] != portable.bits[i]) {
        if (++bits_bad <= 5) MESSAGE("bits #", i, ": ", native.bits[i], " vs ", portable.bits[i]);
      }
    CHECK(exact_bad == 0);
    CHECK(approx_bad == 0);
    CHECK(bits_bad == 0);
  }
}

TEST_CASE("splat/simd: exp2, e^x and log2 against the C library") {
  using namespace mvgsr::splat::simd;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> ex(-126.0f, 20.0f), oct(-100.0f, 100.0f);
  float worst_exp2 = 0, worst_exp = 0, worst_log2 = 0;
  for (int it = 0; it < 2000; ++it) {
    alignas(64) float xe[16], xp[16], xn[16], r1[16], r2[16], r3[16];
    for (int l = 0; l < 16; ++l) {
      xe[l] = ex(rng);
      xn[l] = xe[l] / 1.5f;  // e^x for x in about [−84, 13]
      xp[l] = std::exp2(oct(rng));
    }
    store(r1, exp2_masked(all_lanes(), load(xe)));
    store(r2, exp(load(xn)));
    store(r3, log2(load(xp)));
    for (int l = 0; l < 16; ++l) {
      worst_exp2 = std::max(worst_exp2, std::abs(r1[l] / std::exp2(xe[l]) - 1.0f));
      worst_exp = std::max(worst_exp, std::abs(r2[l] / std::exp(xn[l]) - 1.0f));
      worst_log2 = std::max(worst_log2, std::abs(r3[l] - std::log2(xp[l])));
    }
  }
  INFO("isa ", kIsa);
  CHECK(worst_exp2 < 1e-6f);
  CHECK(worst_exp < 1e-5f);  // the rounding of x·log2 e is amplified by |x|
  CHECK(worst_log2 < 1e-5f);
}
