#pragma once
// Runs every operation of libs/splat/src/simd16.h on the same inputs, once built for the build's
// ISA (simd_test.cpp) and once for the portable path (simd_portable_test.cpp), so the test can
// compare the two implementations lane by lane.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace mvgsr::splat::test {

struct SimdProbe {
  std::string isa;
  std::vector<float> exact;         // results every implementation must reproduce bit for bit
  std::vector<float> approx;        // FMA and polynomial results (last bits may differ)
  std::vector<float> sums;          // horizontal sums (the summation order may differ)
  std::vector<std::uint32_t> bits;  // masks and index lists
};

/// `in` holds at least kSimdProbeInputs floats.
inline constexpr std::size_t kSimdProbeInputs = 16 * 24;

SimdProbe simd_probe_native(std::span<const float> in);
SimdProbe simd_probe_portable(std::span<const float> in);

}  // namespace mvgsr::splat::test
