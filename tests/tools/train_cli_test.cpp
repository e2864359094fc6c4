// The training options that mvgsr-train and `mvgsr run` share (TrainingFlags): parsed values
// reach the options, the defaults stay the options' own, and a schedule point given on the
// command line survives mvgsr run's schedule scaling.
#include "mvgsr/tools/train_cli.h"

#include <doctest/doctest.h>

#include <string>
#include <vector>

#include "mvgsr/tools/pipeline.h"

using namespace mvgsr;

namespace {

void parse(CLI::App& app, std::vector<std::string> args) {
  args.insert(args.begin(), "test");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  app.parse(static_cast<int>(argv.size()), argv.data());
}

bool same_schedule(const train::TrainOptions& a, const train::TrainOptions& b) {
  return a.normal_from_iteration == b.normal_from_iteration &&
         a.mv_from_iteration == b.mv_from_iteration && a.densify_until == b.densify_until &&
         a.opacity_reset_every == b.opacity_reset_every && a.mv_prune_from == b.mv_prune_from &&
         a.mv_prune_every == b.mv_prune_every && a.observe_prune_every == b.observe_prune_every &&
         a.weight_prune_at == b.weight_prune_at;
}

}  // namespace

TEST_CASE("tools/train_cli: without arguments every option keeps its default") {
  tools::TrainToolOptions o = tools::PipelineOptions::mvgsr_defaults().train;
  const tools::TrainToolOptions before = o;
  CLI::App app{"test"};
  const tools::TrainingFlags flags(app, o);
  parse(app, {});
  flags.apply(o.train);
  CHECK(o.train.mv_prune == before.train.mv_prune);  // mvgsr run's reset, not a string default
  CHECK(o.train.observe_prune_views == before.train.observe_prune_views);
  CHECK(o.train.mv.patch_step == before.train.mv.patch_step);
  CHECK(o.train.mv.sample_share == before.train.mv.sample_share);
  CHECK(o.train.weight_prune_min == before.train.weight_prune_min);
  CHECK(o.train.spatial_sort == before.train.spatial_sort);
  CHECK(o.train.sparse_adam == before.train.sparse_adam);
  CHECK(o.init.random_points == before.init.random_points);
  CHECK(same_schedule(o.train, before.train));
  CHECK(app.get_option("--mv.patch-step")->get_default_str() ==
        std::to_string(before.train.mv.patch_step));
}

TEST_CASE("tools/train_cli: parsed values reach the options, also through an option group") {
  tools::TrainToolOptions o;
  CLI::App app{"test"};
  auto* group = app.add_option_group("Final training");
  const tools::TrainingFlags flags(*group, o);
  parse(app, {"--mv.patch-step", "1", "--mv-prune", "retain", "--prune.min-weight", "0.1",
              "--densify.until", "900", "--no-spatial-sort", "--sparse-adam", "--masks.dilate", "3",
              "--init.random-points", "5000", "--lr.opacity", "0.02"});
  flags.apply(o.train);
  CHECK(o.train.mv.patch_step == 1);
  CHECK(o.train.mv_prune == train::MvPrune::kRetain);
  CHECK(o.train.weight_prune_min == doctest::Approx(0.1));
  CHECK(o.train.densify_until == 900);
  CHECK_FALSE(o.train.spatial_sort);
  CHECK(o.train.sparse_adam);
  CHECK(o.mask_dilate_px == 3);
  CHECK(o.init.random_points == 5000);
  CHECK(o.train.lr_opacity == doctest::Approx(0.02));
}

TEST_CASE("tools/train_cli: a bad value is a parse error naming the option") {
  tools::TrainToolOptions o;
  CLI::App app{"test"};
  const tools::TrainingFlags flags(app, o);
  bool threw = false;
  try {
    parse(app, {"--mv-prune", "sometimes"});
  } catch (const CLI::ParseError& e) {
    threw = true;
    CHECK(std::string(e.what()).find("--mv-prune") != std::string::npos);
  }
  CHECK(threw);
  CHECK_THROWS_AS(parse(app, {"--sh-degree", "4"}), CLI::ParseError);
}

TEST_CASE("tools/train_cli: schedule points given on the command line survive the scaling") {
  const auto scaled = [](std::vector<std::string> args, int iterations) {
    tools::TrainToolOptions o;
    CLI::App app{"test"};
    const tools::TrainingFlags flags(app, o);
    parse(app, std::move(args));
    flags.scale_schedule_keeping_given(o.train, iterations);
    return o.train;
  };
  train::TrainOptions expected;
  tools::scale_schedule(expected, 3000);
  const auto plain = scaled({}, 3000);
  CHECK(same_schedule(plain, expected));  // nothing given: scale_schedule's result
  CHECK(plain.densify_until == 1500);
  const auto given = scaled(
      {"--densify.until", "2500", "--loss.mv-from", "100", "--prune.weight-at", "2200"}, 3000);
  CHECK(given.densify_until == 2500);
  CHECK(given.mv_from_iteration == 100);
  CHECK(given.weight_prune_at == 2200);
  CHECK(given.observe_prune_every == 714);  // scaled from the given densifying stretch
  const auto shorter = scaled({"--densify.until", "1000"}, 3000);
  CHECK(shorter.weight_prune_at == 1000 + 350);  // follows the given end of densifying
  CHECK(shorter.observe_prune_every == 285);
  CHECK(given.normal_from_iteration == expected.normal_from_iteration);  // the rest scaled
  CHECK(given.opacity_reset_every == expected.opacity_reset_every);
  CHECK(given.mv_prune_from == expected.mv_prune_from);
}
