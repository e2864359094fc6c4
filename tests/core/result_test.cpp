#include "mvgsr/core/result.h"

#include <doctest/doctest.h>

#include "mvgsr/core/fs.h"
#include "test_util.h"

using namespace mvgsr;

namespace {
Result<int> parse_positive(int v) {
  if (v <= 0) return fail(ErrorCode::kInvalidArgument, "value must be positive");
  return v;
}
Result<int> doubled(int v) {
  const int x = MVGSR_TRY_CTX(parse_positive(v), "reading value");
  return 2 * x;
}
}  // namespace

TEST_CASE("core/result: errors carry a context chain") {
  CHECK(doubled(3).value() == 6);
  const auto r = doubled(-1);
  REQUIRE_FALSE(r);
  CHECK(r.error().code() == ErrorCode::kInvalidArgument);
  CHECK(r.error().what() == "reading value: value must be positive");
}

TEST_CASE("core/fs: atomic writes leave no temp file and replace the target whole") {
  test::ScratchDir dir("atomic");
  const auto target = dir / "out.txt";
  REQUIRE(write_file_atomic(target, std::string_view("first")));
  REQUIRE(write_file_atomic(target, std::string_view("second")));
  CHECK(read_file_text(target).value() == "second");
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    (void)e;
    ++files;
  }
  CHECK(files == 1);
  {
    auto f = AtomicFile::create(dir / "never.txt").value();
    REQUIRE(f.write(std::string_view("partial")));
    // destroyed without commit: neither target nor temp may remain
  }
  CHECK_FALSE(fs::exists(dir / "never.txt"));
  files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    (void)e;
    ++files;
  }
  CHECK(files == 1);
}

TEST_CASE("core/fs: reading a missing file names it") {
  const auto r = read_file_bytes("/nonexistent/dir/file.bin");
  REQUIRE_FALSE(r);
  CHECK(r.error().code() == ErrorCode::kNotFound);
  CHECK(r.error().what().find("/nonexistent/dir/file.bin") != std::string::npos);
}
