#include "mvgsr/core/fs.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>

namespace mvgsr {

namespace {
std::string errno_text() {
  return std::strerror(errno);
}

fs::path make_temp_name(const fs::path& target) {
  static std::atomic<unsigned> counter{0};  // only makes temp names unique within a process
  const unsigned n = counter.fetch_add(1);
  fs::path p = target;
  p += ".tmp-" + std::to_string(::getpid()) + "-" + std::to_string(n);
  return p;
}
}  // namespace

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

Result<std::vector<std::uint8_t>> read_file_bytes(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec))
    return fail(ErrorCode::kNotFound, path.string() + ": file does not exist");
  if (fs::is_directory(path, ec))
    return fail(ErrorCode::kIo, path.string() + ": is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(ErrorCode::kIo, path.string() + ": cannot open: " + errno_text());
  in.seekg(0, std::ios::end);
  const auto end = in.tellg();
  if (end < 0) return fail(ErrorCode::kIo, path.string() + ": cannot seek (not a regular file?)");
  const auto size = static_cast<std::size_t>(end);
  in.seekg(0);
  std::vector<std::uint8_t> data(size);
  if (size > 0 &&
      !in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(size)))
    return fail(ErrorCode::kIo, path.string() + ": read failed");
  return data;
}

Result<std::string> read_file_text(const fs::path& path) {
  auto bytes = MVGSR_TRY(read_file_bytes(path));
  return std::string(bytes.begin(), bytes.end());
}

Result<void> ensure_dir(const fs::path& dir) {
  if (dir.empty()) return ok();
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return fail(ErrorCode::kIo, dir.string() + ": cannot create folder: " + ec.message());
  return ok();
}

Result<AtomicFile> AtomicFile::create(const fs::path& target) {
  MVGSR_TRY_VOID(ensure_dir(target.parent_path()));
  fs::path temp = make_temp_name(target);
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return fail(ErrorCode::kIo, target.string() + ": cannot create: " + errno_text());
  return AtomicFile(target, std::move(temp), fd);
}

AtomicFile::AtomicFile(AtomicFile&& other) noexcept
    : target_(std::move(other.target_)), temp_(std::move(other.temp_)), fd_(other.fd_) {
  other.fd_ = -1;
  other.temp_.clear();
}

AtomicFile::~AtomicFile() {
  if (fd_ >= 0) ::close(fd_);
  if (!temp_.empty()) {
    std::error_code ec;
    fs::remove(temp_, ec);
  }
}

Result<void> AtomicFile::write(std::span<const std::uint8_t> bytes) {
  MVGSR_CHECK(fd_ >= 0, "write after commit");
  const std::uint8_t* p = bytes.data();
  std::size_t left = bytes.size();
  while (left > 0) {
    const ssize_t n = ::write(fd_, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      return fail(ErrorCode::kIo, target_.string() + ": write failed: " + errno_text());
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  return ok();
}

Result<void> AtomicFile::write(std::string_view text) {
  return write(std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
}

Result<void> AtomicFile::commit() {
  MVGSR_CHECK(fd_ >= 0, "double commit");
  if (::fsync(fd_) != 0)
    return fail(ErrorCode::kIo, target_.string() + ": fsync failed: " + errno_text());
  ::close(fd_);
  fd_ = -1;
  if (::rename(temp_.c_str(), target_.c_str()) != 0)
    return fail(ErrorCode::kIo, target_.string() + ": rename failed: " + errno_text());
  temp_.clear();
  return ok();
}

Result<void> write_file_atomic(const fs::path& path, std::span<const std::uint8_t> bytes) {
  auto file = MVGSR_TRY(AtomicFile::create(path));
  MVGSR_TRY_VOID(file.write(bytes));
  return file.commit();
}

Result<void> write_file_atomic(const fs::path& path, std::string_view text) {
  return write_file_atomic(
      path, std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
}

fs::path temp_sibling(const fs::path& target) {
  fs::path p = make_temp_name(target);
  p += target.extension();
  return p;
}

Result<void> commit_temp(const fs::path& from, const fs::path& to) {
  const int fd = ::open(from.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return fail(ErrorCode::kIo, to.string() + ": temp file missing: " + errno_text());
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return fail(ErrorCode::kIo, to.string() + ": fsync failed: " + errno_text());
  if (::rename(from.c_str(), to.c_str()) != 0) {
    std::error_code ec;
    fs::remove(from, ec);
    return fail(ErrorCode::kIo, to.string() + ": rename failed: " + errno_text());
  }
  return ok();
}

void remove_stale_temps(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.path().filename().string().find(".tmp-") != std::string::npos)
      fs::remove(entry.path(), ec);
  }
}

}  // namespace mvgsr

namespace mvgsr {

Result<StagingDir> StagingDir::create(const fs::path& target) {
  MVGSR_TRY_VOID(ensure_dir(target.parent_path()));
  fs::path staging = make_temp_name(target);
  std::error_code ec;
  fs::remove_all(staging, ec);
  fs::create_directories(staging, ec);
  if (ec)
    return fail(ErrorCode::kIo,
                staging.string() + ": cannot create staging folder: " + ec.message());
  return StagingDir(target, std::move(staging));
}

StagingDir::StagingDir(StagingDir&& other) noexcept
    : target_(std::move(other.target_)), staging_(std::move(other.staging_)) {
  other.staging_.clear();
}

StagingDir::~StagingDir() {
  if (!staging_.empty()) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

Result<void> StagingDir::commit() {
  MVGSR_CHECK(!staging_.empty(), "double commit");
  std::error_code ec;
  fs::path old;
  if (fs::exists(target_, ec)) {
    old = make_temp_name(target_);
    old += ".old";
    fs::rename(target_, old, ec);
    if (ec)
      return fail(ErrorCode::kIo,
                  target_.string() + ": cannot move the previous output aside: " + ec.message());
  }
  fs::rename(staging_, target_, ec);
  if (ec) {
    std::error_code ec2;
    if (!old.empty()) fs::rename(old, target_, ec2);
    return fail(ErrorCode::kIo,
                target_.string() + ": cannot move the new output in place: " + ec.message());
  }
  staging_.clear();
  if (!old.empty()) fs::remove_all(old, ec);
  return ok();
}

}  // namespace mvgsr
