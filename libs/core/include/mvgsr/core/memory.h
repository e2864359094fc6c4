#pragma once
/// Process memory figures for stage summaries.

#include <cstddef>

namespace mvgsr {

/// Peak resident set size of this process in bytes (getrusage; 0 when unavailable).
[[nodiscard]] std::size_t peak_rss_bytes();

}  // namespace mvgsr
