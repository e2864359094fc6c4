#pragma once
/// Process memory figures for stage summaries, and a page-size hint for large arrays.

#include <cstddef>
#include <vector>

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

/// Asks the kernel to back the 2 MiB-aligned part of [data, data + bytes) with transparent huge
/// pages (madvise MADV_HUGEPAGE; Debian's default THP mode honours only such requests). Call it
/// on memory not touched yet: filling a fresh 100 MB array then takes ~50 page faults instead of
/// ~25,000 (in a VM each costs microseconds), and streaming it later misses the TLB less. A hint:
/// nothing happens where THP is off or the range holds no whole huge page.
void advise_huge_pages(void* data, std::size_t bytes);

/// A vector of n value-initialised elements whose storage was advised for huge pages before it
/// was first touched (advise_huge_pages), for arrays of megabytes that are rebuilt often.
template <typename T>
[[nodiscard]] std::vector<T> huge_page_vector(std::size_t n) {
  std::vector<T> v;
  v.reserve(n);
  advise_huge_pages(v.data(), n * sizeof(T));
  v.resize(n);
  return v;
}

}  // namespace mvgsr
