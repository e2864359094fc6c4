// mvgsr-mask: MVGSR distractor masks (Mask_mv by multi-view feature voting, Mask_sam by prompted
// segmentation) for every training view, from a coarse model.
#include <cstdio>

#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/mask_tool.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{
      "Distractor masks from a coarse model: features of each photo vs the renders of its "
      "neighbours (Mask_mv), refined by prompted segmentation (Mask_sam)",
      "mvgsr-mask"};
  CommonFlags flags;
  add_common_flags(app, flags);
  MaskToolOptions o;
  auto& mv = o.mv;
  auto& rf = o.refine;
  std::string visibility = "reprojection";
  bool signed_cosine = false;
  app.add_option("run_dir", o.run_dir, "Run directory with scene/ and a coarse model")->required();
  app.add_option("--model", o.model, "Model .ply (default <run>/<model-stage>/point_cloud.ply)");
  app.add_option("--model-stage", o.model_stage, "Stage folder holding the coarse model")
      ->default_val(o.model_stage);
  app.add_option("--stage", o.out_stage, "Output folder inside the run dir")
      ->default_val(o.out_stage);
  app.add_option("--features", o.features.backend, "Feature backend: builtin | dinov2")
      ->check(CLI::IsMember({"builtin", "dinov2"}))
      ->default_val(o.features.backend);
  app.add_option("--weights", o.features.weights, "dinov2: model.safetensors of facebook/dinov2-*");
  app.add_option("--features.long-side", o.features.long_side,
                 "dinov2: resize so the long side is near this (multiples of 14; 0: keep)")
      ->default_val(o.features.long_side);
  app.add_option("--mv.near", mv.near_threshold,
                 "delta_near: feature similarity below this flags a pixel in a neighbour")
      ->default_val(mv.near_threshold);
  app.add_flag("--mv.signed-cosine", signed_cosine,
               "Compare the signed cosine instead of the paper's |cos|");
  app.add_option("--mv.min-votes", mv.min_votes, "Visible neighbours that must flag a pixel")
      ->default_val(mv.min_votes);
  app.add_option("--mv.min-alpha", mv.min_alpha, "Skip reference pixels with alpha below this")
      ->default_val(mv.min_alpha);
  app.add_option("--mv.visibility", visibility, "reprojection | depth")
      ->check(CLI::IsMember({"reprojection", "depth"}))
      ->default_val(visibility);
  app.add_option("--mv.max-reprojection-error", mv.max_reprojection_error_px,
                 "Visible where the forward-backward error is at most this (pixels)")
      ->default_val(mv.max_reprojection_error_px);
  app.add_option("--mv.max-depth-error", mv.max_relative_depth_error,
                 "depth visibility: largest relative depth difference")
      ->default_val(mv.max_relative_depth_error);
  app.add_option("--mv.stride", mv.stride,
                 "Evaluate every stride-th pixel and upsample (1: full resolution)")
      ->default_val(mv.stride);
  app.add_option("--segmenter", o.segmenter, "Prompted segmentation backend: grabcut")
      ->check(CLI::IsMember({"grabcut", "sam"}))
      ->default_val(o.segmenter);
  app.add_flag("--no-refine", o.no_refine, "Skip the refinement (Mask_sam = Mask_mv)");
  add_on_off_flag(app, "refine.residual", o.refine_residual,
                  "Cut Mask_res and Mask_empty too (their own seed) and add the cut to Mask_sam "
                  "(off: only Mask_mv is cut; docs/run_dir.md)");
  app.add_option("--refine.positive", rf.positive_points, "Positive points per component")
      ->default_val(rf.positive_points);
  app.add_option("--refine.negative", rf.negative_points, "Negative points per component")
      ->default_val(rf.negative_points);
  app.add_option("--refine.top-k", rf.top_k, "Best-scored prompt results that vote")
      ->default_val(rf.top_k);
  app.add_option("--refine.min-votes", rf.min_votes, "Votes a refined pixel needs")
      ->default_val(rf.min_votes);
  app.add_option("--refine.min-component", rf.min_component_px,
                 "Mask_mv components smaller than this (pixels) are dropped from Mask_sam")
      ->default_val(rf.min_component_px);
  app.add_option("--refine.max-growth", rf.max_growth,
                 "Reject a refinement larger than this x its Mask_mv component")
      ->default_val(rf.max_growth);
  app.add_option("--refine.max-roi-expansions", rf.max_roi_expansions,
                 "Redo a refinement that reaches its region's border with the margin doubled, "
                 "at most this many times")
      ->default_val(rf.max_roi_expansions);
  bool no_empty = false;
  app.add_flag("--no-empty", no_empty,
               "Skip Mask_empty (photo content where the coarse model renders empty space)");
  app.add_option("--empty.max-alpha", o.empty.max_alpha,
                 "Mask_empty: render alpha below this is empty space")
      ->default_val(o.empty.max_alpha);
  app.add_option("--empty.min-residual", o.empty.min_residual,
                 "Mask_empty: largest per-channel |photo - render| above this flags")
      ->default_val(o.empty.min_residual);
  app.add_option("--empty.min-component", o.empty.min_component_px,
                 "Mask_empty: flagged regions smaller than this (pixels) are dropped")
      ->default_val(o.empty.min_component_px);
  bool veto = o.veto.enabled;
  add_on_off_flag(
      app, "veto", veto,
      "Render veto: keep a refinement's growth only where a render of the coarse model's "
      "multi-view supported Gaussians does not explain the photo (on by default; "
      "docs/run_dir.md)");
  app.add_option("--veto.max-explained", o.veto.max_explained,
                 "Render veto: largest per-channel |photo - render| at or below this counts as "
                 "explained (the refinement may not grow there)")
      ->default_val(o.veto.max_explained);
  app.add_option("--veto.close", o.veto.close_px,
                 "Render veto: diameter of the closing of the unexplained pixels (odd)")
      ->default_val(o.veto.close_px);
  app.add_option("--veto.min-views", o.veto.min_views,
                 "Render veto: compare with a render of the Gaussians whose blend weight exceeds "
                 "--veto.support-weight in at least this many training views (1: the whole model)")
      ->default_val(o.veto.min_views);
  app.add_option("--veto.support-weight", o.veto.support_weight,
                 "Render veto: blend weight T*alpha a Gaussian must exceed in a view to count it")
      ->default_val(o.veto.support_weight);
  bool residual = o.residual.enabled;
  add_on_off_flag(
      app, "residual", residual,
      "Mask_res: add the large regions where the photo differs strongly from the render "
      "of the multi-view supported Gaussians (--veto.min-views, --veto.support-weight; "
      "on by default; docs/run_dir.md)");
  app.add_option("--residual.min-residual", o.residual.min_residual,
                 "Mask_res: largest per-channel |photo - render| above this flags")
      ->default_val(o.residual.min_residual);
  app.add_option("--residual.open", o.residual.open_px,
                 "Mask_res: diameter of the opening of the flagged pixels (odd)")
      ->default_val(o.residual.open_px);
  app.add_option("--residual.min-area", o.residual.min_area,
                 "Mask_res: smallest region kept, as a fraction of the image area")
      ->default_val(o.residual.min_area);
  app.add_option("--residual.sh-degree", o.residual.sh_degree,
                 "Mask_res: SH degree of the supported render it compares with (0: without the "
                 "view-dependent colour that paints distractors onto the scene)")
      ->check(CLI::Range(0, 3))
      ->default_val(o.residual.sh_degree);
  add_on_off_flag(app, "residual.view-dependent-exempt", o.residual.view_dependent_exempt,
                  "Mask_res: with a lowered SH degree, do not flag pixels that the full-SH render "
                  "explains and that differ from the lowered render only as view-dependent colour "
                  "does (darker in every channel, or a grey highlight)");
  add_on_off_flag(
      app, "residual.view-dependent-darker", o.residual.view_dependent_darker,
      "Mask_res: the view-dependent exemption also spares pixels darker in every channel "
      "(off: only grey highlights; the photo agreement then decides the dark ones)");
  app.add_option("--residual.agreement-views", o.residual.agreement_views,
                 "Mask_res: do not flag pixels whose colour this many neighbours' photos show at "
                 "the point the supported model's depth puts them (static scene the coarse model "
                 "got wrong; 0: off)")
      ->check(CLI::NonNegativeNumber)
      ->default_val(o.residual.agreement_views);
  app.add_option("--residual.agreement-max-difference", o.residual.agreement_max_difference,
                 "Mask_res: largest per-channel |difference| of two photos that agree")
      ->default_val(o.residual.agreement_max_difference);
  app.add_option("--max-hole", o.max_hole,
                 "Fill the holes of Mask_sam up to this fraction of the image (0: none)")
      ->default_val(o.max_hole);
  app.add_option("--seed", rf.seed, "Seed of the prompt point sampling")->default_val(rf.seed);
  app.add_option("--grabcut.iterations", o.grabcut.iterations, "GrabCut iterations")
      ->default_val(o.grabcut.iterations);
  app.add_option("--grabcut.box-margin", o.grabcut.box_margin,
                 "GrabCut box: the component's box grown by this x its larger side (outside: "
                 "background)")
      ->default_val(o.grabcut.box_margin);
  app.add_option("--grabcut.max-pixels", o.grabcut.max_pixels,
                 "Cut a region larger than this many pixels at a reduced size (0: always at full "
                 "resolution)")
      ->check(CLI::NonNegativeNumber)
      ->default_val(o.grabcut.max_pixels);
  app.add_option("--grabcut.point-radius", o.grabcut.point_radius,
                 "Radius of the sure-foreground/background disks at prompt points (pixels)")
      ->default_val(o.grabcut.point_radius);
  add_threads_option(app, o.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    mv.visibility = visibility == "depth" ? Visibility::kDepth : Visibility::kReprojection;
    mv.absolute_cosine = !signed_cosine;
    o.empty.enabled = !no_empty;
    o.veto.enabled = veto;
    o.residual.enabled = residual;
    const auto s = MVGSR_TRY(run_mask(o, ctx));
    if (!flags.quiet) {
      std::fputs(format_mask_table(s).c_str(), stdout);
      std::fflush(stdout);  // before the log line on stderr, also when stdout is a pipe
    }
    log::info(
        "{} views in {:.1f} s (render {:.1f} s, features {:.1f} s, Mask_mv {:.1f} s, Mask_sam "
        "{:.1f} s, write {:.1f} s) -> {}",
        s.views.size(), s.seconds, s.render_s, s.features_s, s.mv_s, s.sam_s, s.write_s,
        (o.run_dir / o.out_stage).string());
    return ok();
  });
}
