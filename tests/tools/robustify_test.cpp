#include "mvgsr/tools/robustify.h"

#include <doctest/doctest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "fixtures.h"
#include "mvgsr/core/fs.h"
#include "mvgsr/tools/import.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {
tools::ToolContext quiet_ctx() {
  return {.tool = "test", .progress_style = ProgressOptions::Style::kSilent};
}

fs::path imported(const test::ScratchDir& dir, int views = 16) {
  test::make_colmap_dataset(dir / "data", views, false, 64, 48);
  tools::ImportOptions o;
  o.input = dir / "data";
  o.run_dir = dir / "clean";
  REQUIRE(tools::run_import(o, quiet_ctx()));
  return dir / "clean";
}
}  // namespace

TEST_CASE(
    "tools/robustify: shapes on exactly round(r * train) views, test views untouched, masks cover "
    "the changes") {
  test::ScratchDir dir("rob");
  const auto clean = imported(dir);
  for (const double rate : {0.3, 1.0}) {
    tools::RobustifyOptions o{.input_run = clean,
                              .output_run = dir / ("r" + std::to_string(rate)),
                              .rate = rate,
                              .seed = 5};
    const auto s = tools::run_robustify(o, quiet_ctx());
    REQUIRE_MESSAGE(s, s.error().what());
    CHECK(s->train_views == 14);  // 16 views, test views 7 and 15
    CHECK(s->affected_views == static_cast<std::size_t>(std::lround(rate * 14)));
    const auto scene = tools::load_scene(RunDir(o.output_run)).value();
    std::size_t changed_views = 0;
    for (const auto& v : scene.views) {
      const auto a = read_image(RunDir(clean).scene().image(v.name)).value().rgb;
      const auto b = read_image(RunDir(o.output_run).scene().image(v.name)).value().rgb;
      if (v.split == Split::kTest) {
        CHECK(a == b);
        CHECK_FALSE(v.has_distractor_gt);
        continue;
      }
      REQUIRE(v.has_distractor_gt);
      const auto m =
          read_mask(RunDir(o.output_run).scene().mask(MaskKind::kDistractorGt, v.name)).value();
      std::size_t outside = 0, masked = 0;
      for (int y = 0; y < a.height(); ++y)
        for (int x = 0; x < a.width(); ++x) {
          const bool diff = a.at(x, y, 0) != b.at(x, y, 0) || a.at(x, y, 1) != b.at(x, y, 1) ||
                            a.at(x, y, 2) != b.at(x, y, 2);
          outside += diff && !m.at(x, y);
          masked += m.at(x, y) != 0;
        }
      CHECK(outside == 0);  // every changed pixel is in the GT mask
      changed_views += masked > 0;
    }
    CHECK(changed_views == s->affected_views);
    CHECK(s->image_coverage > 0.0);
  }
}

TEST_CASE("tools/robustify: deterministic for a seed and thread count independent") {
  test::ScratchDir dir("rob_det");
  const auto clean = imported(dir, 10);
  tools::RobustifyOptions o{
      .input_run = clean, .output_run = dir / "a", .rate = 0.8, .seed = 9, .threads = 1};
  REQUIRE(tools::run_robustify(o, quiet_ctx()));
  o.output_run = dir / "b";
  o.threads = 2;
  REQUIRE(tools::run_robustify(o, quiet_ctx()));
  o.output_run = dir / "c";
  o.seed = 10;
  REQUIRE(tools::run_robustify(o, quiet_ctx()));
  const auto scene = tools::load_scene(RunDir(clean)).value();
  bool any_diff_seed = false;
  for (const auto& v : scene.views) {
    const auto a = read_file_bytes(RunDir(dir / "a").scene().image(v.name)).value();
    const auto b = read_file_bytes(RunDir(dir / "b").scene().image(v.name)).value();
    const auto c = read_file_bytes(RunDir(dir / "c").scene().image(v.name)).value();
    CHECK(a == b);
    any_diff_seed = any_diff_seed || a != c;
  }
  CHECK(any_diff_seed);
}

TEST_CASE("tools/robustify: sprites with alpha are pasted and masked") {
  test::ScratchDir dir("rob_sprite");
  const auto clean = imported(dir, 8);
  cv::Mat rgba(20, 12, CV_8UC4, cv::Scalar(0, 0, 0, 0));
  cv::circle(rgba, cv::Point(6, 10), 5, cv::Scalar(0, 255, 0, 255), cv::FILLED);
  fs::create_directories(dir / "sprites");
  REQUIRE(cv::imwrite((dir / "sprites" / "ball.png").string(), rgba));
  tools::RobustifyOptions o{.input_run = clean,
                            .output_run = dir / "out",
                            .rate = 1.0,
                            .seed = 2,
                            .mode = tools::DistractorMode::kSprites,
                            .sprites = dir / "sprites"};
  const auto s = tools::run_robustify(o, quiet_ctx());
  REQUIRE_MESSAGE(s, s.error().what());
  CHECK(s->affected_views == 7);
  CHECK(s->image_coverage > 0.01);
  // Inside the mask the colour is the sprite's green.
  const auto scene = tools::load_scene(RunDir(o.output_run)).value();
  const auto& v = scene.views[0];
  const auto m =
      read_mask(RunDir(o.output_run).scene().mask(MaskKind::kDistractorGt, v.name)).value();
  const auto img = read_image(RunDir(o.output_run).scene().image(v.name)).value().rgb;
  std::size_t green = 0, masked = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      if (m.at(x, y)) {
        ++masked;
        green += img.at(x, y, 1) > 0.6f && img.at(x, y, 0) < 0.4f;
      }
  REQUIRE(masked > 0);
  CHECK(static_cast<double>(green) / static_cast<double>(masked) > 0.9);
  // Bad options fail cleanly and leave nothing.
  tools::RobustifyOptions bad = o;
  bad.output_run = dir / "bad";
  bad.sprites = dir / "nope";
  CHECK_FALSE(tools::run_robustify(bad, quiet_ctx()));
  CHECK_FALSE(fs::exists(dir / "bad"));
}
