#include "mvgsr/core/log.h"

#include <atomic>
#include <cstdio>
#include <mutex>

namespace mvgsr::log {

namespace {
// The process-wide sink: see the header for why this is the one global.
std::atomic<Level> g_level{Level::kInfo};
std::mutex g_mutex;
}  // namespace

void set_level(Level l) {
  g_level.store(l);
}
Level level() {
  return g_level.load();
}

void write(Level l, std::string_view message) {
  static constexpr const char* kTags[] = {"debug", "info", "warn", "error", ""};
  std::lock_guard lock(g_mutex);
  if (l == Level::kInfo)
    std::fprintf(stderr, "%.*s\n", static_cast<int>(message.size()), message.data());
  else
    std::fprintf(stderr, "[%s] %.*s\n", kTags[static_cast<int>(l)],
                 static_cast<int>(message.size()), message.data());
}

}  // namespace mvgsr::log
