#pragma once
// Helpers shared by the test suites: scratch folders, fixture paths, running the real binaries.

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>

namespace mvgsr::test {

namespace fs = std::filesystem;

inline fs::path source_dir() {
  return MVGSR_SOURCE_DIR;
}
inline fs::path bin_dir() {
  return fs::path(MVGSR_BINARY_DIR) / "bin";
}
inline fs::path shared_data() {
  return MVGSR_SHARED_DATA_DIR;
}
inline fs::path dtu_scan24() {
  return shared_data() / "dtu_scan24";
}

/// A fresh empty folder under the build tree, removed when the test ends.
class ScratchDir {
 public:
  explicit ScratchDir(const std::string& name) {
    static thread_local std::mt19937_64 rng{std::random_device{}()};
    path_ = fs::path(MVGSR_BINARY_DIR) / "test_scratch" /
            (name + "-" + std::to_string(rng() % 1000000000));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~ScratchDir() {
    if (std::getenv("MVGSR_KEEP_SCRATCH") == nullptr) {
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  [[nodiscard]] const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& s) const { return path_ / s; }

 private:
  fs::path path_;
};

/// Runs a shell command, returns its exit code (not the raw wait status).
inline int run_command(const std::string& cmd) {
  const int rc = std::system(cmd.c_str());
  if (rc == -1) return -1;
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : 128 + WTERMSIG(rc);
}

/// True when a command is on PATH.
inline bool have_command(const std::string& name) {
  return run_command("command -v " + name + " >/dev/null 2>&1") == 0;
}

}  // namespace mvgsr::test
