#pragma once
/// File helpers. Every write in mvgsr goes through `AtomicFile` or `write_file_atomic`: data is
/// written to `<path>.tmp-<pid>-<n>`, flushed, fsync'ed and renamed over the target, so a reader
/// (the viewer, a resumed run) never sees half a file and a killed writer leaves no partial output.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mvgsr/core/check.h"
#include "mvgsr/core/result.h"

namespace mvgsr {

namespace fs = std::filesystem;

/// The path's extension in lower case (".GLB" → ".glb"), "" when it has none.
[[nodiscard]] std::string lower_extension(const fs::path& path);

/// Reads a whole file. Errors: kNotFound, kIo.
[[nodiscard]] Result<std::vector<std::uint8_t>> read_file_bytes(const fs::path& path);
[[nodiscard]] Result<std::string> read_file_text(const fs::path& path);

/// Writes `bytes` to `path` atomically (temp + fsync + rename), creating parent folders.
[[nodiscard]] Result<void> write_file_atomic(const fs::path& path,
                                             std::span<const std::uint8_t> bytes);
[[nodiscard]] Result<void> write_file_atomic(const fs::path& path, std::string_view text);

/// Creates `dir` and parents. Errors: kIo naming the folder.
[[nodiscard]] Result<void> ensure_dir(const fs::path& dir);

/// A file being written: RAII temp file that is renamed over the target by `commit()`.
/// Destroyed without commit (error path, exception) it deletes the temp file.
class AtomicFile {
 public:
  static Result<AtomicFile> create(const fs::path& target);
  AtomicFile(AtomicFile&& other) noexcept;
  AtomicFile& operator=(AtomicFile&&) = delete;
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile();

  [[nodiscard]] Result<void> write(std::span<const std::uint8_t> bytes);
  [[nodiscard]] Result<void> write(std::string_view text);
  /// Flushes, fsyncs and renames onto the target.
  [[nodiscard]] Result<void> commit();
  [[nodiscard]] const fs::path& temp_path() const { return temp_; }

 private:
  AtomicFile(fs::path target, fs::path temp, int fd)
      : target_(std::move(target)), temp_(std::move(temp)), fd_(fd) {}
  fs::path target_;
  fs::path temp_;
  int fd_ = -1;
};

/// A temporary path next to `target` for tools that write through a library taking a filename
/// (OpenCV imwrite, tinygltf). Keeps the extension so the library picks the right encoder.
[[nodiscard]] fs::path temp_sibling(const fs::path& target);

/// Renames `from` over `to` (same filesystem) with fsync of the data; used after temp_sibling.
[[nodiscard]] Result<void> commit_temp(const fs::path& from, const fs::path& to);

/// Removes all `*.tmp-*` leftovers of killed writers below `dir` (non-recursive).
void remove_stale_temps(const fs::path& dir);

}  // namespace mvgsr

namespace mvgsr {

/// A stage's output folder built in a staging folder beside it (`<target>.tmp-<pid>-<n>`) and
/// swapped in by `commit()`: a failing or killed stage leaves the previous output (or nothing),
/// never a half-written folder. Destroyed without commit, the staging folder is removed.
class StagingDir {
 public:
  static Result<StagingDir> create(const fs::path& target);
  StagingDir(StagingDir&& other) noexcept;
  StagingDir& operator=(StagingDir&&) = delete;
  StagingDir(const StagingDir&) = delete;
  StagingDir& operator=(const StagingDir&) = delete;
  ~StagingDir();

  /// Where to write the outputs now.
  [[nodiscard]] const fs::path& path() const { return staging_; }
  /// Replaces `target` by the staging folder (the old target is removed after the swap).
  [[nodiscard]] Result<void> commit();

 private:
  StagingDir(fs::path target, fs::path staging)
      : target_(std::move(target)), staging_(std::move(staging)) {}
  fs::path target_;
  fs::path staging_;
};

}  // namespace mvgsr
