#include "mvgsr/core/progress.h"

#include <doctest/doctest.h>

#include <sstream>
#include <stdexcept>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/core/run_dir.h"
#include "test_util.h"

using namespace mvgsr;

TEST_CASE("core/progress: progress.jsonl gets whole JSON lines and a final finished line") {
  test::ScratchDir dir("progress");
  const auto jsonl = dir / "progress.jsonl";
  {
    Progress p(
        "stage", 50,
        {.jsonl_path = jsonl, .min_interval_s = 0.0, .style = ProgressOptions::Style::kSilent});
    for (std::size_t i = 1; i <= 50; ++i)
      CHECK(p.update(i, "item", Json{{"loss", 1.0 / static_cast<double>(i)}}));
  }  // destructor finishes
  std::istringstream in(read_file_text(jsonl).value());
  std::size_t lines = 0;
  Json last;
  for (std::string line; std::getline(in, line); ++lines) {
    const auto j = parse_json(line, "progress.jsonl");
    REQUIRE(j);
    CHECK(j->at("stage") == "stage");
    CHECK(j->at("total") == 50);
    last = *j;
  }
  CHECK(lines == 51);
  CHECK(last.at("finished") == true);
  CHECK(last.at("done") == 50);
}

TEST_CASE("core/progress: update says whether the throttle let it through") {
  test::ScratchDir dir("progress_throttle");
  Progress p("stage", 10,
             {.jsonl_path = dir / "progress.jsonl",
              .min_interval_s = 3600.0,
              .style = ProgressOptions::Style::kSilent});
  CHECK(p.update(1));        // the first update is written
  CHECK_FALSE(p.update(2));  // within the interval: dropped
  CHECK(p.update(10));       // the last one always
}

TEST_CASE("core/run_dir: manifests round-trip and name the stage folder") {
  test::ScratchDir dir("manifest");
  const RunDir run(dir.path());
  Manifest m{.stage = "scene",
             .tool = "mvgsr-test",
             .argv = {"a", "b"},
             .inputs = {"in"},
             .outputs = {"out"}};
  m.summary = {{"views", 3}};
  REQUIRE(write_manifest(run.stage_dir("scene"), m));
  const auto back = read_manifest(run, "scene");
  REQUIRE(back);
  CHECK(back->tool == "mvgsr-test");
  CHECK(back->argv == m.argv);
  CHECK(back->summary["views"] == 3);
  const auto j = read_json(run.manifest("scene")).value();
  CHECK(j["layout_version"] == kRunDirLayoutVersion);
  CHECK(j["version"] == std::string(mvgsr_version()));
  CHECK(run.scene().image("0001") == dir.path() / "scene" / "images" / "0001.png");
  CHECK(run.scene().mask(MaskKind::kDistractorGt, "x") ==
        dir.path() / "scene" / "masks" / "distractor_gt" / "x.png");
}

TEST_CASE("core/fs: a staging folder replaces the old output only on commit") {
  test::ScratchDir dir("staging");
  const auto target = dir / "stage";
  REQUIRE(write_file_atomic(target / "old.txt", std::string_view("old")));
  {
    auto s = StagingDir::create(target).value();
    REQUIRE(write_file_atomic(s.path() / "new.txt", std::string_view("new")));
  }  // not committed
  CHECK(fs::exists(target / "old.txt"));
  auto s = StagingDir::create(target).value();
  REQUIRE(write_file_atomic(s.path() / "new.txt", std::string_view("new")));
  REQUIRE(s.commit());
  CHECK(fs::exists(target / "new.txt"));
  CHECK_FALSE(fs::exists(target / "old.txt"));
  std::size_t entries = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) entries += e.path() != target;
  CHECK(entries == 0);  // no staging or .old leftovers
}

TEST_CASE(
    "core/parallel: parallel_try_for reports the first failing index whatever the thread count") {
  for (int threads : {1, 2}) {
    std::size_t calls = 0;
    const auto r = parallel_try_for(
        100, threads,
        [](std::int64_t i) -> Result<void> {
          if (i == 37 || i == 80) return fail(ErrorCode::kParse, "item " + std::to_string(i));
          return ok();
        },
        [&](std::size_t, std::int64_t) { ++calls; });
    REQUIRE_FALSE(r);
    CHECK(r.error().message() == "item 37");
    CHECK(calls == 100);
  }
}

TEST_CASE("core/parallel: an exception inside parallel_try_for becomes its index's error") {
  for (int threads : {1, 2}) {
    std::size_t calls = 0;
    const auto r = parallel_try_for(
        50, threads,
        [](std::int64_t i) -> Result<void> {
          if (i == 12) throw std::length_error("vector too long");
          if (i == 30) return fail(ErrorCode::kParse, "item 30");
          return ok();
        },
        [&](std::size_t, std::int64_t) { ++calls; });
    REQUIRE_FALSE(r);
    CHECK(r.error().code() == ErrorCode::kInternal);
    CHECK(r.error().message() == "unexpected exception: vector too long");
    CHECK(calls == 50);
  }
}
