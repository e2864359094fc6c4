// mvgsr-train: planar-Gaussian training on an imported run dir.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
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
  app.add_flag("--masks.ssim-fill,!--no-masks.ssim-fill", t.ssim_fill_masked,
               "SSIM target: the render's own values at masked pixels, so the windows next to a "
               "mask read no masked content")
      ->default_str(t.ssim_fill_masked ? "true" : "false");
  app.add_flag("--densify.masked-centres,!--no-densify.masked-centres", t.densify_masked_centres,
               "Densification statistics: skip a view where the Gaussian's centre is masked")
      ->default_str(t.densify_masked_centres ? "true" : "false");
  app.add_option("--masks.dilate", o.mask_dilate_px,
                 "Grow every mask by this many pixels before training (0: as given)")
      ->default_val(o.mask_dilate_px);
  app.add_option("--lr.position-init", t.lr_position_init, "Position LR at the start (× extent)")
      ->default_val(t.lr_position_init);
  app.add_option("--lr.position-final", t.lr_position_final, "Position LR at the end (× extent)")
      ->default_val(t.lr_position_final);
  app.add_option("--sh-degree", t.max_sh_degree,
                 "Highest SH degree the training reaches (0: view-independent colour)")
      ->check(CLI::Range(0, 3))
      ->default_val(t.max_sh_degree);
  app.add_option("--sh-every", t.sh_increase_every, "Raise the active SH degree every N iterations")
      ->check(CLI::PositiveNumber)
      ->default_val(t.sh_increase_every);
  app.add_option("--lr.sh-dc", t.lr_sh_dc, "SH DC LR")->default_val(t.lr_sh_dc);
  app.add_option("--lr.sh-rest", t.lr_sh_rest, "SH rest LR")->default_val(t.lr_sh_rest);
  app.add_option("--lr.opacity", t.lr_opacity, "Opacity LR")->default_val(t.lr_opacity);
  app.add_option("--lr.scaling", t.lr_scaling, "Log-scale LR")->default_val(t.lr_scaling);
  app.add_option("--lr.rotation", t.lr_rotation, "Quaternion LR")->default_val(t.lr_rotation);
  app.add_option("--loss.lambda-dssim", t.lambda_dssim, "SSIM weight in the RGB loss")
      ->default_val(t.lambda_dssim);
  app.add_option("--loss.flatten", t.flatten_weight, "Smallest-scale loss weight")
      ->default_val(t.flatten_weight);
  app.add_option("--loss.normal", t.normal_weight, "Normal consistency weight")
      ->default_val(t.normal_weight);
  app.add_option("--loss.normal-from", t.normal_from_iteration, "Normal consistency from iteration")
      ->default_val(t.normal_from_iteration);
  app.add_option("--loss.mv", t.mv_weight, "Multi-view photometric (NCC) loss weight (0: off)")
      ->default_val(t.mv_weight);
  app.add_option("--loss.mv-geometric", t.mv_geometric_weight,
                 "PGSR multi-view geometric loss weight (0: off; PGSR 0.03)")
      ->default_val(t.mv_geometric_weight);
  app.add_option("--loss.mv-from", t.mv_from_iteration, "Multi-view terms from iteration")
      ->default_val(t.mv_from_iteration);
  app.add_option("--mv.patch", t.mv.patch_size, "NCC patch size (odd)")
      ->default_val(t.mv.patch_size);
  app.add_option("--mv.patch-step", t.mv.patch_step,
                 "NCC patch point spacing: 1 dense (the paper), 2 every other pixel over the same "
                 "footprint (11x11: 36 points, as ACMM's window)")
      ->default_val(t.mv.patch_step);
  app.add_option("--mv.samples", t.mv.max_samples, "Reference pixels sampled per iteration")
      ->default_val(t.mv.max_samples);
  app.add_option("--mv.sample-share", t.mv.sample_share,
                 "...and at most this share of the image's pixels (default: PGSR's density at "
                 "800x600, 25,600 at 400x300; 1: --mv.samples alone)")
      ->default_val(t.mv.sample_share);
  app.add_flag("--mv.cached-depth,!--no-mv.cached-depth", t.mv_cached_neighbour_depth,
               "L_mv: the neighbour's depth from its own latest training render, not a new "
               "render each iteration (default; only without --loss.mv-geometric; "
               "--no-mv.cached-depth: render it, as PGSR)");
  app.add_option("--mv.max-reprojection-error", t.mv.max_reprojection_error_px,
                 "Occlusion threshold of the forward-backward check (pixels)")
      ->default_val(t.mv.max_reprojection_error_px);
  app.add_option("--densify.from", t.densify_from, "First densification iteration")
      ->default_val(t.densify_from);
  app.add_option("--densify.until", t.densify_until,
                 "Last densification iteration (PGSR: 15000; 3500 held out +1.5 dB clean, +1.9 dB "
                 "masked on DTU scan24 at 30k, README)")
      ->default_val(t.densify_until);
  app.add_option("--densify.every", t.densify_every, "Densification interval")
      ->default_val(t.densify_every);
  app.add_option("--densify.opacity-reset-every", t.opacity_reset_every, "Opacity reset interval")
      ->default_val(t.opacity_reset_every);
  app.add_option("--densify.grad-threshold", t.densify.grad_threshold,
                 "Clone/split gradient threshold")
      ->default_val(t.densify.grad_threshold);
  app.add_option("--densify.abs-grad-threshold", t.densify.abs_grad_threshold,
                 "Absolute-gradient split threshold")
      ->default_val(t.densify.abs_grad_threshold);
  app.add_option("--densify.percent-dense", t.densify.percent_dense,
                 "Clone/split size limit (× extent)")
      ->default_val(t.densify.percent_dense);
  app.add_option("--densify.min-opacity", t.densify.min_opacity, "Prune below this opacity")
      ->default_val(t.densify.min_opacity);
  app.add_option("--densify.max-gaussians", t.densify.max_gaussians, "Gaussian cap")
      ->default_val(t.densify.max_gaussians);
  app.add_option("--init.random-points", o.init.random_points,
                 "Random init points when the scene has none")
      ->default_val(o.init.random_points);
  app.add_option("--init.random-radius", o.init.random_radius, "Radius of the random-init ball")
      ->default_val(o.init.random_radius);
  app.add_option("--init.background-points", o.init.background_points,
                 "Random init: extra points along camera rays beyond the ball (0: none)")
      ->default_val(o.init.background_points);
  app.add_option("--init.background-far", o.init.background_far,
                 "Random init: farthest background point (distance from the camera)")
      ->default_val(o.init.background_far);
  std::string mv_prune = "reset";
  app.add_option("--mv-prune", mv_prune, "MV-Prune policy: off | reset | retain")
      ->check(CLI::IsMember({"off", "reset", "retain"}))
      ->default_val(mv_prune);
  app.add_option("--mv-prune.views", t.mv_prune_views, "δ_prune: views a Gaussian must dominate")
      ->default_val(t.mv_prune_views);
  app.add_option("--mv-prune.opacity", t.mv_prune_opacity, "δ_opacity: blend weight T·α")
      ->default_val(t.mv_prune_opacity);
  app.add_option("--mv-prune.from", t.mv_prune_from, "First MV-Prune iteration")
      ->default_val(t.mv_prune_from);
  app.add_option("--mv-prune.every", t.mv_prune_every, "MV-Prune interval")
      ->default_val(t.mv_prune_every);
  app.add_option("--trim.views", t.observe_prune_views,
                 "PGSR's observation trim while densifying: remove Gaussians seen in fewer "
                 "training views than this (0: off)")
      ->default_val(t.observe_prune_views);
  app.add_option("--trim.every", t.observe_prune_every, "Observation trim interval")
      ->default_val(t.observe_prune_every);
  app.add_option("--trim.transmittance", t.observe_transmittance,
                 "Observation trim: a view sees a Gaussian where the transmittance in front of "
                 "it exceeds this")
      ->default_val(t.observe_transmittance);
  app.add_option("--prune.weight-at", t.weight_prune_at,
                 "One-time prune by contribution at this iteration (0: off): remove the Gaussians "
                 "whose largest blend weight in every training view is below --prune.min-weight")
      ->default_val(t.weight_prune_at);
  app.add_option("--prune.min-weight", t.weight_prune_min,
                 "Weight prune: the largest blend weight T*alpha a Gaussian must reach in some "
                 "training view to stay")
      ->default_val(t.weight_prune_min);
  app.add_flag("--sparse-adam,!--dense-adam", t.sparse_adam,
               "Adam updates only the Gaussians visible in the step's view (3DGS sparse Adam; "
               "0.5 dB lower on the sample) or all of them every step (--dense-adam, the default, "
               "PGSR)");
  app.add_flag("--spatial-sort,!--no-spatial-sort", t.spatial_sort,
               "Keep the Gaussians in Morton order of their means (default; the rasterizer then "
               "skips whole batches outside the view) or in creation order")
      ->default_val(t.spatial_sort);
  app.add_flag("--exposure", t.exposure,
               "Optimise a per-image exposure exp(a)·I + b (PGSR); test views render without it");
  app.add_option("--lr.exposure", t.lr_exposure, "Exposure learning rate")
      ->default_val(t.lr_exposure);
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
    t.mv_prune = mv_prune == "reset"    ? train::MvPrune::kReset
                 : mv_prune == "retain" ? train::MvPrune::kRetain
                                        : train::MvPrune::kOff;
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
