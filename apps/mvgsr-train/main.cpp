// mvgsr-train: planar-Gaussian training on an imported run dir.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/train_cli.h"
#include "mvgsr/tools/train_tool.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"Train planar Gaussians (3DGS + PGSR terms) on a run directory", "mvgsr-train"};
  CommonFlags flags;
  add_common_flags(app, flags);
  TrainToolOptions o;
  auto& t = o.train;
  std::string masks = "auto";
  app.add_option("run_dir", o.run_dir, "Run directory with an imported scene/")->required();
  app.add_option("--stage", o.stage, "Output folder name inside the run dir")->default_val(o.stage);
  app.add_option("-n,--iterations", t.iterations, "Iterations")->default_val(t.iterations);
  app.add_option("--seed", t.seed, "Random seed")->default_val(t.seed);
  app.add_option("--masks", masks,
                 "auto | none | ignore | distractor-gt | mvgsr (masks/sam) | mvgsr-mv (masks/mv)")
      ->check(CLI::IsMember({"auto", "none", "ignore", "distractor-gt", "mvgsr", "mvgsr-mv"}));
  const TrainingFlags training(app, o);
  app.add_option("--snapshot-every", o.snapshot_every, "latest.ply every N iterations (0: off)")
      ->default_val(o.snapshot_every);
  app.add_option("--checkpoint-every", o.checkpoint_every, "Checkpoint every N iterations (0: off)")
      ->default_val(o.checkpoint_every);
  app.add_option("--checkpoint-minutes", o.checkpoint_minutes,
                 "Also checkpoint once M minutes have passed since the last checkpoint (0: off)")
      ->default_val(o.checkpoint_minutes)
      ->check(CLI::NonNegativeNumber);
  app.add_option("--log-every", o.log_every, "progress.jsonl line every N iterations")
      ->default_val(o.log_every);
  app.add_option("--eval-every", o.eval_every,
                 "Score the test views every N iterations (held-out PSNR/SSIM to the log, "
                 "progress.jsonl and <stage>/heldout.jsonl; 0: off)")
      ->default_val(o.eval_every);
  app.add_flag("--resume", o.resume, "Continue from the newest checkpoint");
  add_threads_option(app, t.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    o.masks = masks == "none"            ? TrainMasks::kNone
              : masks == "ignore"        ? TrainMasks::kIgnore
              : masks == "distractor-gt" ? TrainMasks::kDistractorGt
              : masks == "mvgsr"         ? TrainMasks::kMvgsrSam
              : masks == "mvgsr-mv"      ? TrainMasks::kMvgsrMv
                                         : TrainMasks::kAuto;
    training.apply(t);
    o.init.threads = t.threads;
    o.init.seed = t.seed;
    const auto s = MVGSR_TRY(run_train(o, ctx));
    log::info(
        "trained {} iterations in {:.1f} s: {} Gaussians, train PSNR (last 100) {:.2f} dB -> {}",
        s.iterations, s.seconds, s.gaussians, s.mean_psnr_last,
        (o.run_dir / o.stage / "point_cloud.ply").string());
    return ok();
  });
}
