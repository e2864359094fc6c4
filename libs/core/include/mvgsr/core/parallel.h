#pragma once
/// Threading: OpenMP (GCC's libgomp), chosen over a hand-written pool or TBB because the hot loops
/// are flat index ranges (tiles, pixels, views) where `#pragma omp parallel for` costs nothing to
/// write, its static/dynamic schedules have no per-task allocation, and the thread count is a
/// per-call argument (`num_threads`) rather than global state. Work is always written to
/// per-index output slots, so results never depend on the thread count or the schedule.

#include <cstddef>
#include <cstdint>

namespace mvgsr {

/// Number of hardware threads (>= 1).
int hardware_threads();

/// Resolves a user thread option: 0 = all hardware threads.
inline int resolve_threads(int requested) { return requested > 0 ? requested : hardware_threads(); }

/// Calls fn(i) for i in [0, n) on `threads` threads with dynamic scheduling in chunks of `chunk`.
/// fn must only write state owned by index i.
template <typename Fn>
void parallel_for(std::int64_t n, int threads, Fn&& fn, std::int64_t chunk = 1) {
#pragma omp parallel for schedule(dynamic, chunk) num_threads(resolve_threads(threads))
  for (std::int64_t i = 0; i < n; ++i) fn(i);
}

}  // namespace mvgsr
