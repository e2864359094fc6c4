// The portable implementation of simd16.h, built into the splat test binary next to the native
// one (see simd_probe.h); simd_test.cpp compares them.
#define MVGSR_SIMD_PORTABLE 1
#include "simd16.h"
#include "simd_probe_impl.h"

namespace mvgsr::splat::test {
SimdProbe simd_probe_portable(std::span<const float> in) {
  return run_simd_probe(in);
}
}  // namespace mvgsr::splat::test
