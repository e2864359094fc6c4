#pragma once
/// Invariant checks for bugs (not user errors): print file:line and abort.

#include <cstdio>
#include <cstdlib>

namespace mvgsr::detail {
[[noreturn]] inline void check_failed(const char* expr, const char* file, int line,
                                      const char* msg) {
  std::fprintf(stderr, "mvgsr: internal check failed: %s (%s) at %s:%d\n", expr, msg, file, line);
  std::abort();
}
}  // namespace mvgsr::detail

#define MVGSR_CHECK(cond, msg) \
  ((cond) ? static_cast<void>(0) : ::mvgsr::detail::check_failed(#cond, __FILE__, __LINE__, msg))
