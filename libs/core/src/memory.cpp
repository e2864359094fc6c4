#include "mvgsr/core/memory.h"

#include <sys/resource.h>

#include <fstream>
#include <string>

namespace mvgsr {

std::size_t peak_rss_bytes() {
  rusage usage{};
  if (getrusage(RUSAGE_SELF, &usage) != 0) return 0;
  return static_cast<std::size_t>(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

bool reset_peak_rss() {
  std::ofstream f("/proc/self/clear_refs");
  if (!f) return false;
  f << "5";
  f.flush();
  return static_cast<bool>(f);
}

std::size_t peak_rss_since_reset_bytes() {
  std::ifstream f("/proc/self/status");
  std::string key;
  while (f >> key) {
    if (key == "VmHWM:") {
      std::size_t kib = 0;
      if (f >> kib) return kib * 1024;
      break;
    }
    f.ignore(1 << 12, '\n');
  }
  return peak_rss_bytes();
}

}  // namespace mvgsr
