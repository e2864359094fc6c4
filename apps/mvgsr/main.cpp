// mvgsr: the whole MVGSR pipeline in one command (`mvgsr run`), over the stage tools' libraries.
#include <cstdio>

#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/pipeline.h"
#include "mvgsr/tools/report.h"
#include "mvgsr/tools/train_cli.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"MVGSR: robust surface reconstruction from photos with distractors", "mvgsr"};
  CommonFlags flags;
  add_common_flags(app, flags);
  app.require_subcommand(1);
  app.fallthrough();  // -q, --progress, ... after the subcommand too
  auto o = PipelineOptions::mvgsr_defaults();
  auto* run = app.add_subcommand(
      "run",
      "import -> coarse 7k -> distractor masks -> train 30k (masks, L_mv, MV-Prune) -> mesh -> "
      "eval -> report; resumable (finished stages with unchanged options are skipped)");
  run->add_option("input", o.input,
                  "Dataset folder (COLMAP, NeuS/DTU, transforms.json) or a run dir")
      ->required();
  run->add_option("-o,--run-dir", o.run_dir, "Run directory (default: the input when it is one)");
  run->add_option("--downscale", o.import.downscale, "Import: integer image downscale")
      ->default_val(o.import.downscale);
  run->add_option("-n,--iterations", o.train.train.iterations,
                  "Final training iterations (other than 30000: the final training's schedule "
                  "points, trims and weight prune included, scale with it unless given)")
      ->default_val(o.train.train.iterations);
  run->add_option("--coarse-iterations", o.coarse.train.iterations, "Coarse training iterations")
      ->default_val(o.coarse.train.iterations);
  std::string masks = "mvgsr";
  run->add_option("--masks", masks,
                  "Final training masks: mvgsr (mvgsr-mask) | gt (injected distractor GT) | none")
      ->check(CLI::IsMember({"mvgsr", "gt", "none"}))
      ->default_val(masks);
  run->add_option("--features", o.masks.features.backend, "Mask features: builtin | dinov2")
      ->check(CLI::IsMember({"builtin", "dinov2"}))
      ->default_val(o.masks.features.backend);
  run->add_option("--weights", o.masks.features.weights, "DINOv2 model.safetensors");
  add_on_off_flag(*run, "veto", o.masks.veto.enabled,
                  "Masks: the render veto (mvgsr-mask --veto; docs/run_dir.md)");
  add_on_off_flag(*run, "residual", o.masks.residual.enabled,
                  "Masks: Mask_res (mvgsr-mask --residual; docs/run_dir.md)");
  add_on_off_flag(*run, "refine-residual", o.masks.refine_residual,
                  "Masks: cut Mask_res and Mask_empty too (mvgsr-mask --refine.residual; "
                  "docs/run_dir.md)");
  run->add_option("--eval-every", o.train.eval_every,
                  "Final training: score the test views every N iterations (mvgsr-train "
                  "--eval-every; 0: off)")
      ->default_val(o.train.eval_every);
  run->add_option("--voxel", o.mesh.voxel, "Mesh TSDF voxel (normalised units)")
      ->default_val(o.mesh.voxel);
  run->add_flag("--object-masks", o.mesh.object_masks, "Mesh: fuse only object-mask pixels");
  std::uint64_t seed = 0;
  run->add_option("--seed", seed, "Random seed (training)")->default_val(seed);
  run->add_flag("!--no-report", o.report, "Skip the HTML report");
  run->add_option("--web-dir", o.web_dirs, "Folder(s) with the built web bundle");
  add_threads_option(*run, o.threads);
  auto* final_training = run->add_option_group(
      "Final training",
      "mvgsr-train's training options, for the final training (the coarse one "
      "keeps its own schedule)");
  const TrainingFlags training(*final_training, o.train);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    if (o.run_dir.empty()) o.run_dir = o.input;
    o.final_masks = masks == "gt"     ? PipelineMasks::kGroundTruth
                    : masks == "none" ? PipelineMasks::kNone
                                      : PipelineMasks::kMvgsr;
    training.apply(o.train.train);
    for (auto* t : {&o.coarse, &o.train}) {
      t->train.seed = seed;
      t->train.threads = o.threads;
      t->init.seed = seed;
      t->init.threads = o.threads;
    }
    o.coarse.train.densify_until =
        std::min(o.coarse.train.densify_until, o.coarse.train.iterations);
    training.scale_schedule_keeping_given(o.train.train, o.train.train.iterations);
    if (o.web_dirs.empty()) o.web_dirs = default_web_dirs();
    const auto s = MVGSR_TRY(run_pipeline(o, ctx));
    std::fputs(format_timings(s).c_str(), stdout);
    if (s.test_psnr)
      std::printf("test PSNR %.2f dB, SSIM %.4f\n", *s.test_psnr, *s.test_ssim);
    else
      std::printf("no test views: no test PSNR\n");
    if (s.train_clean_psnr)
      std::printf("training views against their clean photos: PSNR %.2f dB, SSIM %.4f\n",
                  *s.train_clean_psnr, *s.train_clean_ssim);
    if (!s.report.empty()) std::printf("report: %s\n", s.report.string().c_str());
    return ok();
  });
}
