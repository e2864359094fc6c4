#pragma once
/// Progress reporting for long work: a bar on a TTY (stderr), counted lines otherwise
/// ("import [12/49] reading 000012.png"), and always a JSON line per update in `progress.jsonl`
/// (throttled), which the viewer and the web report read instead of scraping logs.

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>

#include "mvgsr/core/json.h"

namespace mvgsr {

struct ProgressOptions {
  /// Where JSON lines are appended; empty = none.
  std::filesystem::path jsonl_path;
  /// Minimum seconds between two printed/JSON updates (the last update is always written).
  double min_interval_s = 0.25;
  /// Bar (auto: stderr is a TTY), counted lines, or nothing.
  enum class Style { kAuto, kBar, kLines, kSilent } style = Style::kAuto;
};

class Progress {
 public:
  Progress(std::string stage, std::size_t total, ProgressOptions options = {});
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;
  ~Progress();

  /// Reports `done` of `total` items; `note` is shown after the counter; `fields` are extra JSON
  /// keys (losses, counts). Throttled; cheap to call every iteration. True when it wrote the
  /// update (false: dropped by the throttle).
  bool update(std::size_t done, std::string_view note = {}, const Json& fields = Json::object());
  /// Writes the final line (done = total) and the elapsed time.
  void finish(std::string_view note = {});
  [[nodiscard]] double elapsed_s() const;

 private:
  void emit(std::size_t done, std::string_view note, const Json& fields, bool final_line);

  std::string stage_;
  std::size_t total_;
  ProgressOptions options_;
  bool bar_ = false;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_emit_;
  std::size_t last_line_done_ = 0;
};

/// Appends one JSON object as a line to `path` (O_APPEND, one write call, so concurrent readers see
/// whole lines). Failures are logged, not fatal: progress must never stop the work.
void append_json_line(const std::filesystem::path& path, const Json& line);

}  // namespace mvgsr
