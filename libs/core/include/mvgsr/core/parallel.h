#pragma once
/// Threading: OpenMP (GCC's libgomp), chosen over a hand-written pool or TBB because the hot loops
/// are flat index ranges (tiles, pixels, views) where `#pragma omp parallel for` costs nothing to
/// write, its static/dynamic schedules have no per-task allocation, and the thread count is a
/// per-call argument (`num_threads`) rather than global state. Work is always written to
/// per-index output slots, so results never depend on the thread count or the schedule.

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"

namespace mvgsr {

/// Number of hardware threads (>= 1).
int hardware_threads();

/// The thread count of a `0` (default) thread option: OpenMP's default team size, which is
/// OMP_NUM_THREADS when the environment sets it and all hardware threads otherwise.
int default_threads();

/// Resolves a user thread option: 0 = default_threads().
inline int resolve_threads(int requested) {
  return requested > 0 ? requested : default_threads();
}

/// Calls fn(i) for i in [0, n) on `threads` threads with dynamic scheduling in chunks of `chunk`.
/// fn must only write state owned by index i.
template <typename Fn>
void parallel_for(std::int64_t n, int threads, Fn&& fn, std::int64_t chunk = 1) {
#pragma omp parallel for schedule(dynamic, chunk) num_threads(resolve_threads(threads))
  for (std::int64_t i = 0; i < n; ++i) fn(i);
}

/// Runs fn(i) -> Result<void> for i in [0, n) in parallel. Returns the error of the smallest
/// failing index, so the message does not depend on thread timing. `on_done(count, i)` is called
/// after each item inside a critical section (progress reporting); it may be a no-op lambda.
/// An exception escaping fn(i) (std::bad_alloc, a library's own) becomes that index's error:
/// one may not leave an OpenMP region, where it would terminate the process without a message
/// and without unwinding (staging directories left behind).
template <typename Fn, typename OnDone>
Result<void> parallel_try_for(std::int64_t n, int threads, Fn&& fn, OnDone&& on_done) {
  std::vector<std::optional<Error>> errors(static_cast<std::size_t>(n));
  std::atomic<std::size_t> done{0};
  parallel_for(n, threads, [&](std::int64_t i) {
    auto& error = errors[static_cast<std::size_t>(i)];
    try {
      if (auto r = fn(i); !r) error = std::move(r).error();
    } catch (const std::exception& e) {
      error = Error(ErrorCode::kInternal, std::string("unexpected exception: ") + e.what());
    } catch (...) {
      error = Error(ErrorCode::kInternal, "unexpected exception");
    }
    const std::size_t d = ++done;
#pragma omp critical(mvgsr_parallel_try_for)
    on_done(d, i);
  });
  for (auto& e : errors)
    if (e) return tl::unexpected<Error>(std::move(*e));
  return {};
}

}  // namespace mvgsr
