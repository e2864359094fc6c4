#pragma once
/// `mvgsr-mask`: MVGSR's distractor masks (REFERENCE.md steps 2–6) for every training view of a
/// run dir, from a coarse model trained without masks (`mvgsr-train <run> --stage coarse --masks
/// none --iterations 7000`). Per training view r: render r and its neighbours (scene/neighbors.json
/// restricted to training views) with the CPU rasterizer, extract dense features (libs/features)
/// of r's real photo and of every neighbour's *render*, vote Mask_mv (distractor_masks.h:
/// multiview_mask) and refine it by prompted segmentation to Mask_sam (refine_mask, GrabCut by
/// default). Writes `<run>/<out_stage>/` through a staging folder:
///   mv/<name>.png        Mask_mv, 8-bit, 255 = distractor (the scene masks' convention)
///   sam/<name>.png       Mask_sam (what `mvgsr-train --masks mvgsr` trains with)
///   overlay/<name>.png   the photo with Mask_mv (yellow) and Mask_sam (magenta) outlined
///   metrics.json         per-view and mean/pooled precision, recall, IoU of both masks against
///                        scene/masks/distractor_gt when the scene has them, and pixel counts
///   manifest.json        written last
/// and appends to `<run>/progress.jsonl` (stage "masks"). A failure leaves the previous folder or
/// none. Every training view gets a mask (empty where nothing was found, or when it has no
/// training-view neighbour).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/features/features.h"
#include "mvgsr/tools/distractor_masks.h"
#include "mvgsr/tools/prompt_segmenter.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

struct MaskToolOptions {
  std::filesystem::path run_dir;
  /// Coarse model .ply; empty = `<run>/<model_stage>/point_cloud.ply`.
  std::filesystem::path model;
  std::string model_stage = "coarse";
  /// Output folder inside the run dir.
  std::string out_stage = "masks";
  features::FeatureOptions features;  ///< backend "builtin" | "dinov2" (+ weights)
  MaskMvOptions mv;
  RefineOptions refine;
  /// Mask_empty (empty_space_mask), merged into Mask_sam.
  EmptySpaceOptions empty;
  /// The render veto (render_veto_mask): Mask_sam keeps the cut's growth only where a render of
  /// the coarse model's multi-view supported Gaussians does not explain the photo. On by
  /// default: on DTU scan24 at r = 1.0 it raises Mask_sam IoU from 0.820 to 0.888 at the same
  /// recall, and the 7k training with those masks gains 0.39 dB test PSNR (22.54 → 22.93). Against
  /// the whole model's render (min_views = 1) the IoU was 0.877 but the training lost 0.68 dB:
  /// that render explains the distractors the coarse model baked in.
  RenderVetoOptions veto;
  /// Mask_res (residual_mask) against the same supported render (veto.min_views and
  /// veto.support_weight choose its Gaussians; min_views = 1: the whole model), merged into
  /// Mask_sam. On by default.
  ResidualMaskOptions residual;
  /// Holes of the final Mask_sam up to this fraction of the image are filled (fill_holes);
  /// in [0, 1], 0: none (default). DTU scan24 r = 1.0 at 0.005: pooled IoU 0.946 → 0.948, and
  /// the 7k training (masks dilated by 2 px) 23.30 → 23.04 dB, within the run-to-run spread.
  double max_hole = 0;
  std::string segmenter = "grabcut";  ///< "grabcut" (SAM not built in yet)
  GrabCutOptions grabcut;
  /// Skip the refinement: Mask_sam = Mask_mv.
  bool no_refine = false;
  /// The refinement also cuts Mask_res ∪ Mask_empty, as a seed of its own, and adds that cut to
  /// Mask_sam (the veto protects it as it protects Mask_mv). Off: Mask_res and Mask_empty are
  /// added as they are. A region that only one training view sees is fitted by the coarse model
  /// there, so neither the features nor the residual flag it: Mask_res covers only the part of
  /// such a distractor that other views contradict, and Mask_mv's components there are specks
  /// whose cuts do not reach the rest. The residual region's cut follows the distractor's colour
  /// into it. On by default since the forty-second session: on DTU scan24 r = 0.8 (400×300)
  /// pooled Mask_sam IoU 0.959 → 0.967 (missed pixels 19,700 → 8,569); the 30k final training
  /// held out −0.23 / +0.69 / +0.84 / −0.02 dB at r = 1.0 / 0.8 / 0.5 / 0.3 (README).
  bool refine_residual = true;
  /// Threads for rendering and Mask_mv (0 = OMP_NUM_THREADS or all cores); overrides mv.threads and
  /// features.threads when they are 0.
  int threads = 0;

  /// Errors: kInvalidArgument naming the option.
  [[nodiscard]] Result<void> validate() const;
};

/// One view's outcome.
struct MaskViewResult {
  std::string view;
  std::size_t neighbours = 0;  ///< training-view neighbours used
  /// Mask_sam = (the refinement of Mask_mv, less what the render veto removes) ∪ Mask_empty ∪
  /// Mask_res, with its holes filled when max_hole > 0.
  std::size_t mv_pixels = 0, sam_pixels = 0, empty_pixels = 0, res_pixels = 0;
  /// Pixels of the refinement that the render veto removed; hole pixels filled in Mask_sam.
  std::size_t vetoed_pixels = 0, filled_pixels = 0;
  std::size_t components = 0, refined = 0;  ///< of Mask_mv; replaced by their refinement
  /// multiview_mask's counts: surface pixels, (pixel, neighbour) pairs mapped inside the
  /// neighbour, visible there and flagged, and the mean similarity of the visible pairs.
  std::size_t surface = 0, inside_pairs = 0, visible_pairs = 0, flagged_pairs = 0;
  double mean_similarity = 0;
  /// GT distractor pixels on rendered surface (where Mask_mv can fire): the ceiling of its recall.
  std::size_t gt_on_surface = 0;
  std::optional<MaskScore> mv, sam, empty, res;  ///< against the GT mask, when the view has one
};

struct MaskSummary {
  std::vector<MaskViewResult> views;
  bool has_gt = false;  ///< at least one view had a GT distractor mask
  /// Mean over views of each metric where it is defined (macro), and over all pixels (pooled).
  struct Means {
    std::optional<double> precision, recall, iou;
  };
  Means mean_mv, mean_sam;
  MaskScore pooled_mv, pooled_sam, pooled_empty, pooled_res;
  /// GT distractor pixels on rendered surface, over all views.
  std::size_t gt_on_surface = 0;
  /// Gaussians of the multi-view supported model of the render veto and Mask_res (0 when neither
  /// runs, or with min_views = 1).
  std::size_t veto_gaussians = 0;
  /// Wall times: rendering (both passes, and the veto's support count and renders), feature
  /// extraction, Mask_mv, and the refinement pass (Mask_sam, GT scores and file writes, parallel
  /// over views when the segmenter allows); write_s is the file-writing time summed over views.
  double render_s = 0, features_s = 0, mv_s = 0, sam_s = 0, write_s = 0, seconds = 0;
  std::string feature_backend, segmenter;
};

/// Runs the stage with the extractor and segmenter that the options name (make_extractor,
/// make_segmenter). Errors: kInvalidArgument (options), kNotFound / kParse naming the file
/// (scene, model, photos, GT masks, feature weights), kIo.
[[nodiscard]] Result<MaskSummary> run_mask(const MaskToolOptions& options, const ToolContext& ctx);

/// Same with a given extractor and segmenter (tests, other backends); options.features and
/// options.segmenter are recorded in the manifest only.
[[nodiscard]] Result<MaskSummary> run_mask(const MaskToolOptions& options, const ToolContext& ctx,
                                           features::FeatureExtractor& extractor,
                                           PromptSegmenter& segmenter);

/// The per-view metrics as a fixed-width text table (one line per view, then mean and pooled),
/// "-" where a value is undefined.
[[nodiscard]] std::string format_mask_table(const MaskSummary& summary);

}  // namespace mvgsr::tools
