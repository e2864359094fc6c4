#include "mvgsr/core/progress.h"

#include <fcntl.h>
#include <unistd.h>

#include <cstdio>

#include "mvgsr/core/log.h"

namespace mvgsr {

void append_json_line(const std::filesystem::path& path, const Json& line) {
  if (path.empty()) return;
  const std::string text = line.dump() + "\n";
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) {
    log::warn("cannot append to {}", path.string());
    return;
  }
  const ssize_t n = ::write(fd, text.data(), text.size());
  if (n != static_cast<ssize_t>(text.size())) log::warn("short write to {}", path.string());
  ::close(fd);
}

Progress::Progress(std::string stage, std::size_t total, ProgressOptions options)
    : stage_(std::move(stage)), total_(total), options_(std::move(options)) {
  using Style = ProgressOptions::Style;
  bar_ =
      options_.style == Style::kBar || (options_.style == Style::kAuto && ::isatty(STDERR_FILENO));
  start_ = std::chrono::steady_clock::now();
  last_emit_ = start_ - std::chrono::hours(1);
}

Progress::~Progress() {
  if (!finished_) finish();
}

double Progress::elapsed_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

bool Progress::update(std::size_t done, std::string_view note, const Json& fields) {
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ &&
      std::chrono::duration<double>(now - last_emit_).count() < options_.min_interval_s)
    return false;
  last_emit_ = now;
  emit(done, note, fields, false);
  return true;
}

void Progress::finish(std::string_view note) {
  if (finished_) return;
  finished_ = true;
  emit(total_, note, Json::object(), true);
}

void Progress::emit(std::size_t done, std::string_view note, const Json& fields, bool final_line) {
  const double t = elapsed_s();
  Json line = {
      {"stage", stage_},
      {"done", done},
      {"total", total_},
      {"elapsed_s", t},
      {"unix_time",
       std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count()}};
  if (fields.is_object())
    for (const auto& [k, v] : fields.items()) line[k] = v;
  if (final_line) line["finished"] = true;
  append_json_line(options_.jsonl_path, line);

  if (options_.style == ProgressOptions::Style::kSilent || log::level() > log::Level::kInfo) return;
  if (bar_) {
    constexpr int kWidth = 30;
    const double frac = total_ ? static_cast<double>(done) / static_cast<double>(total_) : 1.0;
    const int fill = static_cast<int>(frac * kWidth);
    std::string bar(static_cast<std::size_t>(fill), '#');
    bar.resize(kWidth, '.');
    std::fprintf(stderr, "\r\033[K%s [%s] %zu/%zu %.1fs %.*s", stage_.c_str(), bar.c_str(), done,
                 total_, t, static_cast<int>(note.size()), note.data());
    if (final_line) std::fputc('\n', stderr);
    std::fflush(stderr);
  } else {
    // Counted lines: at most ~20 per stage plus the final one, so logs stay readable.
    const std::size_t step = total_ >= 20 ? total_ / 20 : 1;
    if (!final_line && done != 0 && done < last_line_done_ + step) return;
    last_line_done_ = done;
    std::fprintf(stderr, "%s [%zu/%zu] %.1fs %.*s\n", stage_.c_str(), done, total_, t,
                 static_cast<int>(note.size()), note.data());
  }
}

}  // namespace mvgsr
