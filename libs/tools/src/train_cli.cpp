#include "mvgsr/tools/train_cli.h"

#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/pipeline.h"

namespace mvgsr::tools {

namespace {

/// An option whose help shows the bound variable's current value as the default. The variable
/// itself stays untouched when the option is not given (default_val would round-trip it through
/// a 6-digit string: 0.2133333 became 0.213333).
template <typename T>
CLI::Option* defaulted(CLI::App& app, const std::string& name, T& variable,
                       const std::string& help) {
  return app.add_option(name, variable, help)->capture_default_str();
}

const char* policy_name(train::MvPrune p) {
  return p == train::MvPrune::kReset ? "reset" : p == train::MvPrune::kRetain ? "retain" : "off";
}

}  // namespace

TrainingFlags::TrainingFlags(CLI::App& app, TrainToolOptions& o)
    : mv_prune_(policy_name(o.train.mv_prune)) {
  auto& t = o.train;
  const auto schedule = [&](const std::string& name, int train::TrainOptions::*member,
                            const std::string& help) {
    schedule_.emplace_back(defaulted(app, name, t.*member, help), member);
  };
  // Masks (which masks: each command's own --masks).
  add_on_off_flag(
      app, "masks.ssim-fill", t.ssim_fill_masked,
      "SSIM target: the render's own values at masked pixels, so the windows next to a mask "
      "read no masked content");
  add_on_off_flag(app, "densify.masked-centres", t.densify_masked_centres,
                  "Densification statistics: skip a view where the Gaussian's centre is masked");
  defaulted(app, "--masks.dilate", o.mask_dilate_px,
            "Grow every mask by this many pixels before training (0: as given)");
  // Learning rates and SH.
  defaulted(app, "--lr.position-init", t.lr_position_init, "Position LR at the start (× extent)");
  defaulted(app, "--lr.position-final", t.lr_position_final, "Position LR at the end (× extent)");
  defaulted(app, "--sh-degree", t.max_sh_degree,
            "Highest SH degree the training reaches (0: view-independent colour)")
      ->check(CLI::Range(0, 3));
  defaulted(app, "--sh-every", t.sh_increase_every, "Raise the active SH degree every N iterations")
      ->check(CLI::PositiveNumber);
  defaulted(app, "--lr.sh-dc", t.lr_sh_dc, "SH DC LR");
  defaulted(app, "--lr.sh-rest", t.lr_sh_rest, "SH rest LR");
  defaulted(app, "--lr.opacity", t.lr_opacity, "Opacity LR");
  defaulted(app, "--lr.scaling", t.lr_scaling, "Log-scale LR");
  defaulted(app, "--lr.rotation", t.lr_rotation, "Quaternion LR");
  // Losses.
  defaulted(app, "--loss.lambda-dssim", t.lambda_dssim, "SSIM weight in the RGB loss");
  defaulted(app, "--loss.flatten", t.flatten_weight, "Smallest-scale loss weight");
  defaulted(app, "--loss.normal", t.normal_weight, "Normal consistency weight");
  schedule("--loss.normal-from", &train::TrainOptions::normal_from_iteration,
           "Normal consistency in the iterations after this one (PGSR: it > 7000)");
  defaulted(app, "--loss.mv", t.mv_weight, "Multi-view photometric (NCC) loss weight (0: off)");
  defaulted(app, "--loss.mv-geometric", t.mv_geometric_weight,
            "PGSR multi-view geometric loss weight (0: off; PGSR 0.03)");
  schedule("--loss.mv-from", &train::TrainOptions::mv_from_iteration,
           "Multi-view terms in the iterations after this one (PGSR: it > 7000)");
  // L_mv.
  defaulted(app, "--mv.patch", t.mv.patch_size, "NCC patch size (odd)");
  defaulted(app, "--mv.patch-step", t.mv.patch_step,
            "NCC patch point spacing: 2 every other pixel over the patch's footprint (11x11: 36 "
            "points, as ACMM's window), 1 dense (the paper)");
  defaulted(app, "--mv.samples", t.mv.max_samples, "Reference pixels sampled per iteration");
  defaulted(app, "--mv.sample-share", t.mv.sample_share,
            "...and at most this share of the image's pixels (default: PGSR's density at "
            "800x600, 25,600 at 400x300; 1: --mv.samples alone)");
  add_on_off_flag(
      app, "mv.cached-depth", t.mv_cached_neighbour_depth,
      "L_mv: the neighbour's depth from its own latest training render, not a new render "
      "each iteration (only without --loss.mv-geometric; --no-mv.cached-depth: render it, "
      "as PGSR)");
  defaulted(app, "--mv.max-reprojection-error", t.mv.max_reprojection_error_px,
            "Occlusion threshold of the forward-backward check (pixels)");
  // Densification.
  defaulted(app, "--densify.from", t.densify_from,
            "Densify in the iterations after this one (3DGS: it > 500)");
  schedule("--densify.until", &train::TrainOptions::densify_until,
           "Densify in the iterations before this one (3DGS: it < until; PGSR: 15000; 3500 held "
           "out +1.5 dB clean, +1.9 dB "
           "masked on DTU scan24 at 30k, README)");
  defaulted(app, "--densify.every", t.densify_every, "Densification interval");
  schedule("--densify.opacity-reset-every", &train::TrainOptions::opacity_reset_every,
           "Opacity reset interval");
  defaulted(app, "--densify.grad-threshold", t.densify.grad_threshold,
            "Clone/split gradient threshold");
  defaulted(app, "--densify.abs-grad-threshold", t.densify.abs_grad_threshold,
            "Absolute-gradient split threshold");
  defaulted(app, "--densify.percent-dense", t.densify.percent_dense,
            "Clone/split size limit (× extent)");
  defaulted(app, "--densify.min-opacity", t.densify.min_opacity, "Prune below this opacity");
  defaulted(app, "--densify.max-gaussians", t.densify.max_gaussians, "Gaussian cap");
  // Initialisation.
  defaulted(app, "--init.random-points", o.init.random_points,
            "Random init points when the scene has none");
  defaulted(app, "--init.random-radius", o.init.random_radius, "Radius of the random-init ball");
  defaulted(app, "--init.background-points", o.init.background_points,
            "Random init: extra points along camera rays beyond the ball (0: none)");
  defaulted(app, "--init.background-far", o.init.background_far,
            "Random init: farthest background point (distance from the camera)");
  // MV-Prune, the observation trim, the weight prune.
  defaulted(app, "--mv-prune", mv_prune_,
            "MV-Prune policy: off | reset | retain (measured: reset best, retain collapses)")
      ->check(CLI::IsMember({"off", "reset", "retain"}));
  defaulted(app, "--mv-prune.views", t.mv_prune_views, "δ_prune: views a Gaussian must dominate");
  defaulted(app, "--mv-prune.opacity", t.mv_prune_opacity, "δ_opacity: blend weight T·α");
  schedule("--mv-prune.from", &train::TrainOptions::mv_prune_from, "First MV-Prune iteration");
  schedule("--mv-prune.every", &train::TrainOptions::mv_prune_every, "MV-Prune interval");
  defaulted(app, "--trim.views", t.observe_prune_views,
            "PGSR's observation trim while densifying: remove Gaussians seen in fewer training "
            "views than this (0: off)");
  schedule("--trim.every", &train::TrainOptions::observe_prune_every, "Observation trim interval");
  schedule("--trim.until", &train::TrainOptions::observe_prune_until,
           "Observation trim: runs at iterations below this (0: while densifying, PGSR's); later "
           "than --densify.until it also trims after densifying has stopped");
  defaulted(app, "--trim.transmittance", t.observe_transmittance,
            "Observation trim: a view sees a Gaussian where the transmittance in front of it "
            "exceeds this");
  schedule("--prune.weight-at", &train::TrainOptions::weight_prune_at,
           "One-time prune by contribution at this iteration (0: off; skipped in the final "
           "stretch): remove the Gaussians whose largest blend weight in every training view is "
           "below --prune.min-weight");
  defaulted(app, "--prune.min-weight", t.weight_prune_min,
            "Weight prune: the largest blend weight T*alpha a Gaussian must reach in some "
            "training view to stay");
  add_on_off_flag(app, "prune.skip-masked", t.counts_skip_masked,
                  "The per-view counts of MV-Prune, the trim and the weight prune skip each "
                  "view's masked pixels (a Gaussian seen only behind a mask counts as unseen "
                  "there); --no-prune.skip-masked counts every pixel");
  // Optimiser, order, exposure.
  app.add_flag("--sparse-adam,!--dense-adam", t.sparse_adam,
               "Adam updates only the Gaussians visible in the step's view (3DGS sparse Adam; "
               "0.5 dB lower on the sample) or all of them every step (--dense-adam, the "
               "default, PGSR)")
      ->default_str(t.sparse_adam ? "true" : "false");
  add_on_off_flag(
      app, "spatial-sort", t.spatial_sort,
      "Keep the Gaussians in Morton order of their means (default; the rasterizer then skips "
      "whole batches outside the view) or in creation order");
  app.add_flag("--exposure", t.exposure,
               "Optimise a per-image exposure exp(a)·I + b (PGSR); test views render without it");
  defaulted(app, "--lr.exposure", t.lr_exposure, "Exposure learning rate");
}

void TrainingFlags::apply(train::TrainOptions& t) const {
  t.mv_prune = mv_prune_ == "reset"    ? train::MvPrune::kReset
               : mv_prune_ == "retain" ? train::MvPrune::kRetain
                                       : train::MvPrune::kOff;
}

void TrainingFlags::scale_schedule_keeping_given(train::TrainOptions& t, int iterations) const {
  const train::TrainOptions given = t;
  std::optional<int> densify_until;  // the points after densifying follow a given end of it
  for (const auto& [option, member] : schedule_)
    if (option->count() > 0 && member == &train::TrainOptions::densify_until)
      densify_until = given.densify_until;
  scale_schedule(t, iterations, densify_until);
  for (const auto& [option, member] : schedule_)
    if (option->count() > 0) t.*member = given.*member;
}

}  // namespace mvgsr::tools
