// Peak resident memory figures, and restarting the peak per stage.
#include "mvgsr/core/memory.h"

#include <doctest/doctest.h>

#include <cstring>
#include <memory>

using namespace mvgsr;

namespace {

/// Allocates and touches `bytes` (so they become resident), returns their sum so the compiler
/// keeps the writes.
unsigned touch(std::size_t bytes) {
  const auto p = std::make_unique<unsigned char[]>(bytes);
  std::memset(p.get(), 1, bytes);
  unsigned s = 0;
  for (std::size_t i = 0; i < bytes; i += 4096) s += p[i];
  return s;
}

}  // namespace

TEST_CASE("core/memory: the peak restarts at reset_peak_rss()") {
  constexpr std::size_t kBig = 256u << 20;
  const std::size_t before = peak_rss_since_reset_bytes();
  CHECK(touch(kBig) == kBig / 4096);
  const std::size_t after_big = peak_rss_since_reset_bytes();
  MESSAGE("peak before " << before / 1e6 << " MB, after touching 256 MiB " << after_big / 1e6
                         << " MB");
  CHECK(after_big >= kBig);
  CHECK(peak_rss_bytes() >= kBig);
  if (!reset_peak_rss()) {
    MESSAGE("/proc/self/clear_refs is not writable here: per-stage peaks are process peaks");
    return;
  }
  // The 256 MiB were freed: the new peak is the current size plus what this stage touches.
  CHECK(touch(16u << 20) == (16u << 20) / 4096);
  const std::size_t stage = peak_rss_since_reset_bytes();
  MESSAGE("peak after the reset and touching 16 MiB: " << stage / 1e6 << " MB");
  CHECK(stage < after_big - (128u << 20));
  CHECK(stage >= (16u << 20));
}
