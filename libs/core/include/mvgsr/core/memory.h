#pragma once
/// Process memory figures for stage summaries.

#include <cstddef>

namespace mvgsr {

/// Peak resident set size of this process in bytes (getrusage; 0 when unavailable).
[[nodiscard]] std::size_t peak_rss_bytes();

/// Starts a new peak for peak_rss_since_reset_bytes(), so that one process running several
/// stages (mvgsr run) can report each stage's own peak: Linux resets the VmHWM figure to the
/// current resident size when "5" is written to /proc/self/clear_refs (the kernel's peak behind
/// getrusage too, so peak_rss_bytes() restarts as well: a caller that needs the process peak
/// keeps the maximum of the stage peaks). False where that is unavailable (then the peaks stay
/// the process's).
bool reset_peak_rss();

/// Peak resident set size in bytes since the last reset_peak_rss() (VmHWM of /proc/self/status);
/// peak_rss_bytes() where /proc is unavailable.
[[nodiscard]] std::size_t peak_rss_since_reset_bytes();

}  // namespace mvgsr
