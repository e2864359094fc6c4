// `mvgsr run` end to end on the sample at 64x48 with distractors: every stage runs through the real
// binary, a second run skips every finished stage, a changed option reruns that stage and what
// depends on it, and a bad input fails without leaving a run dir.
#include "mvgsr/tools/pipeline.h"

#include <doctest/doctest.h>
#include <unistd.h>

#include <cmath>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/robustify.h"
#include "mvgsr/tools/tool.h"
#include "test_util.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {

const tools::ToolContext kQuiet{.tool = "test", .progress_style = ProgressOptions::Style::kSilent};

Json stage_record(const fs::path& run, const std::string& stage) {
  const Json j = Json::parse(read_file_text(run / "pipeline.json").value());
  return j.at(stage);
}

}  // namespace

TEST_CASE("tools/pipeline: mvgsr run chains every stage, resumes and reruns what changed") {
  test::ScratchDir dir("pipeline-" + std::to_string(::getpid()));
  tools::ImportOptions io;
  io.input = test::source_dir() / "data" / "sample";
  io.run_dir = dir / "clean";
  io.downscale = 4;
  REQUIRE(tools::run_import(io, kQuiet));
  tools::RobustifyOptions ro;
  ro.input_run = dir / "clean";
  ro.output_run = dir / "run";
  ro.rate = 1.0;
  ro.seed = 1;
  REQUIRE(tools::run_robustify(ro, kQuiet));
  const std::string run = (dir / "run").string();
  // Checkpoints some other invocation left in train/ (a killed standalone mvgsr-train): with no
  // record of this pipeline's for the stage, they are removed, not resumed.
  REQUIRE(ensure_dir(dir / "run" / "train" / "checkpoints"));
  REQUIRE(write_file_atomic(dir / "run" / "train" / "checkpoints" / "ckpt_000040.bin",
                            std::string_view("foreign")));
  const std::string cmd = (test::bin_dir() / "mvgsr").string() + " run " + run +
                          " -q --progress none --coarse-iterations 60 -n 80 --voxel 0.02 "
                          "--no-report -j 2";
  REQUIRE(test::run_command(cmd) == 0);
  for (const char* f : {"coarse/point_cloud.ply", "masks/manifest.json", "train/point_cloud.ply",
                        "mesh/mesh.ply", "eval/images.json", "pipeline.json"})
    CHECK_MESSAGE(fs::exists(dir / "run" / f), f);
  CHECK_FALSE(fs::exists(dir / "run" / "train" / "checkpoints" / "ckpt_000040.bin"));
  // The scene was robustified from dir/clean, which still exists: the training views are also
  // scored against those clean photos.
  {
    const Json train =
        Json::parse(read_file_text(dir / "run" / "eval" / "images_train.json").value());
    CHECK(train["views_set"] == "train");
    CHECK(fs::equivalent(fs::path(train["reference"].get<std::string>()), dir / "clean"));
    CHECK(std::isfinite(train["mean_psnr"].get<double>()));
  }
  // L_mv's patch options join only the key of the training that runs L_mv: the coarse key of a
  // run dir made before the sparse patch became the default still matches.
  CHECK(stage_record(dir / "run", "coarse").at("key").get<std::string>().find("patch_step") ==
        std::string::npos);
  CHECK(stage_record(dir / "run", "train").at("key").get<std::string>().find("patch_step") !=
        std::string::npos);
  const double coarse_s = stage_record(dir / "run", "coarse").at("seconds").get<double>();
  const auto masks_mtime = fs::last_write_time(dir / "run" / "masks" / "manifest.json");

  // Unchanged: nothing is recomputed.
  REQUIRE(test::run_command(cmd) == 0);
  CHECK(stage_record(dir / "run", "coarse").at("seconds").get<double>() == coarse_s);
  CHECK(fs::last_write_time(dir / "run" / "masks" / "manifest.json") == masks_mtime);

  // A final-training option changed: coarse and masks are kept, train and mesh rerun.
  const auto train_mtime = fs::last_write_time(dir / "run" / "train" / "manifest.json");
  REQUIRE(test::run_command(cmd + " --loss.mv 0.1") == 0);
  CHECK(fs::last_write_time(dir / "run" / "masks" / "manifest.json") == masks_mtime);
  CHECK(fs::last_write_time(dir / "run" / "train" / "manifest.json") != train_mtime);

  // A stage that started but did not finish (killed, failed) is rerun although its old manifest
  // is still there.
  {
    Json rec = Json::parse(read_file_text(dir / "run" / "pipeline.json").value());
    rec["train"]["finished"] = false;
    REQUIRE(write_file_atomic(dir / "run" / "pipeline.json", rec.dump(2)));
    const auto before = fs::last_write_time(dir / "run" / "train" / "manifest.json");
    REQUIRE(test::run_command(cmd + " --loss.mv 0.1") == 0);
    CHECK(fs::last_write_time(dir / "run" / "train" / "manifest.json") != before);
    CHECK(stage_record(dir / "run", "train").at("finished").get<bool>());
  }

  // Bad input: the message names it, and no run dir is created.
  const fs::path missing = dir / "no_such_dataset";
  CHECK(test::run_command((test::bin_dir() / "mvgsr").string() + " run " + missing.string() +
                          " -o " + (dir / "bad_run").string() + " -q 2> " +
                          (dir / "err.txt").string()) != 0);
  CHECK(read_file_text(dir / "err.txt").value().find("no_such_dataset") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "bad_run"));
}

TEST_CASE("tools/pipeline: a failed call removes the run dir it created, unless told to keep it") {
  test::ScratchDir dir("pipeline-keep-" + std::to_string(::getpid()));
  const auto failing = [](const fs::path& root) {
    return [root]() -> Result<int> {
      REQUIRE(ensure_dir(root / "coarse"));
      REQUIRE(write_file_atomic(root / "coarse" / "point_cloud.ply", std::string_view("x")));
      return fail(ErrorCode::kIo, "late stage failed");
    };
  };
  CHECK_FALSE(tools::remove_new_dir_on_failure(dir / "a", failing(dir / "a")));
  CHECK_FALSE(fs::exists(dir / "a"));
  CHECK_FALSE(tools::remove_new_dir_on_failure(dir / "b", failing(dir / "b"), [] { return true; }));
  CHECK(fs::exists(dir / "b" / "coarse" / "point_cloud.ply"));
  // A directory that existed before is never removed.
  REQUIRE(ensure_dir(dir / "c"));
  CHECK_FALSE(tools::remove_new_dir_on_failure(dir / "c", failing(dir / "c")));
  CHECK(fs::exists(dir / "c" / "coarse"));
}

TEST_CASE(
    "tools/pipeline: a late failure keeps the finished stages; a split without test views "
    "skips the image metrics") {
  // Six views: the default split (every 8th from the 8th) holds none out.
  test::ScratchDir dir("pipeline-late-" + std::to_string(::getpid()));
  REQUIRE(test::run_command((test::bin_dir() / "mvgsr-synth").string() + " -o " +
                            (dir / "data").string() +
                            " -q --seed 3 --views 6 --width 64 --height 48 -j 2") == 0);
  const fs::path run = dir / "run";
  const std::string cmd = (test::bin_dir() / "mvgsr").string() + " run " + (dir / "data").string() +
                          " -o " + run.string() +
                          " -q --progress none --coarse-iterations 60 -n 80 --no-report -j 2";
  // A 3-unit voxel extracts no surface: the mesh stage fails after three finished stages, which
  // stay (the run dir was this call's, and before, any failure removed it).
  CHECK(test::run_command(cmd + " --voxel 3 2> " + (dir / "err.txt").string()) != 0);
  CHECK(read_file_text(dir / "err.txt").value().find("no surface extracted") != std::string::npos);
  REQUIRE(fs::exists(run / "train" / "point_cloud.ply"));
  const double coarse_s = stage_record(run, "coarse").at("seconds").get<double>();
  // The same command with a workable voxel resumes after them.
  REQUIRE(test::run_command(cmd + " --voxel 0.02 > " + (dir / "out.txt").string()) == 0);
  CHECK(stage_record(run, "coarse").at("seconds").get<double>() == coarse_s);
  CHECK(fs::exists(run / "mesh" / "mesh.ply"));
  CHECK_FALSE(fs::exists(run / "eval" / "images.json"));
  CHECK(read_file_text(dir / "out.txt").value().find("no test views") != std::string::npos);
  // PGSR's geometric term alone reads the reprojection threshold too: it joins the final
  // training's key (it once did only with the photometric L_mv on, and the stage was reused).
  REQUIRE(test::run_command(cmd + " --voxel 0.02 --loss.mv 0 --loss.mv-geometric 0.03 "
                                  "--mv.max-reprojection-error 2.5 > /dev/null") == 0);
  CHECK(stage_record(run, "train").at("key").get<std::string>().find("max_reprojection_error_px") !=
        std::string::npos);
}

TEST_CASE("tools/pipeline: the timing table's total is the run's, not the invocation's") {
  tools::PipelineSummary s;
  s.stages = {{"coarse", 100.0, true, "", 2'000'000'000},
              {"train", 250.0, false, "", 1'000'000'000}};
  s.seconds = 60.0;  // this invocation resumed the training and skipped the coarse stage
  s.peak_rss_bytes = 1'000'000'000;
  const std::string table = tools::format_timings(s);
  CHECK(table.find("total          350.0     2.00") != std::string::npos);
  CHECK(table.find("(this invocation: 60.0 s; the rest ran earlier)") != std::string::npos);
  s.stages[0].skipped = false;
  s.seconds = 350.2;  // everything ran now
  CHECK(tools::format_timings(s).find("this invocation") == std::string::npos);
}

TEST_CASE(
    "tools/pipeline: scale_schedule keeps short runs' fractions and ends densifying at 3,500") {
  const auto scaled = [](int iterations) {
    train::TrainOptions t;
    tools::scale_schedule(t, iterations);
    return t;
  };
  const train::TrainOptions d;
  CHECK(d.densify_until == 3500);
  const auto full = scaled(30000);
  CHECK(full.densify_until == 3500);
  CHECK(full.normal_from_iteration == d.normal_from_iteration);
  CHECK(full.opacity_reset_every == d.opacity_reset_every);
  const auto seven = scaled(7000);  // PGSR's 7k schedule: half the run
  CHECK(seven.densify_until == 3500);
  CHECK(seven.normal_from_iteration == 1633);
  CHECK(seven.opacity_reset_every == 700);
  CHECK(full.observe_prune_every == d.observe_prune_every);
  CHECK(full.weight_prune_at == d.weight_prune_at);
  CHECK(seven.observe_prune_every == 1000);  // densifies to 3,500 as well
  CHECK(seven.weight_prune_at == 3500 + 816);
  CHECK(seven.weight_prune_applies());
  const auto demo = scaled(3000);
  CHECK(demo.densify_until == 1500);
  CHECK(demo.mv_from_iteration == 700);
  // Three trims while densifying, as at 30k, and the weight prune after it, inside the run.
  CHECK(demo.observe_prune_every == 428);
  CHECK(demo.weight_prune_at == 1500 + 350);
  CHECK(demo.weight_prune_applies());
  train::TrainOptions off;
  off.weight_prune_at = 0;
  tools::scale_schedule(off, 3000);
  CHECK(off.weight_prune_at == 0);  // off stays off
  CHECK(scaled(1).densify_until == 1);
  CHECK(scaled(60000).densify_until == 3500);
}

TEST_CASE("tools/pipeline: every stage's options are checked before the first stage runs") {
  auto o = tools::PipelineOptions::mvgsr_defaults();
  o.input = "in";
  o.run_dir = "out";
  CHECK(o.validate());
  auto dino = o;
  dino.masks.features.backend = "dinov2";  // no weights file
  const auto r = dino.validate();
  REQUIRE_FALSE(r);
  CHECK(r.error().what().find("mask options") != std::string::npos);
  CHECK(r.error().what().find("weights") != std::string::npos);
  auto mesh = o;
  mesh.mesh.voxel = 0;
  REQUIRE_FALSE(mesh.validate());
  CHECK(mesh.validate().error().what().find("--voxel") != std::string::npos);
  auto train = o;
  train.train.mask_dilate_px = -1;
  REQUIRE_FALSE(train.validate());
  CHECK(train.validate().error().what().find("final training options") != std::string::npos);
  auto no_masks = dino;  // the mask stage does not run: its options do not matter
  no_masks.final_masks = tools::PipelineMasks::kNone;
  CHECK(no_masks.validate());
  // An opacity-reset interval of 0 was checked nowhere and divided by zero on iteration 1; a
  // final position rate of 0 froze the positions (the decay is log-linear).
  auto reset0 = o;
  reset0.train.train.opacity_reset_every = 0;
  REQUIRE_FALSE(reset0.validate());
  CHECK(reset0.validate().error().what().find("intervals must be >= 1") != std::string::npos);
  auto lr0 = o;
  lr0.train.train.lr_position_final = 0;
  REQUIRE_FALSE(lr0.validate());
  CHECK(lr0.validate().error().what().find("final position learning rate") != std::string::npos);
}
