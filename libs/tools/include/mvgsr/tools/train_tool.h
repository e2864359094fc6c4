#pragma once
/// `mvgsr-train`: trains planar Gaussians on an imported run dir and writes `<run>/<stage>/`:
///   point_cloud.ply           final model (standard 3DGS .ply)
///   latest.ply                snapshot every `snapshot_every` iterations (atomic: viewers poll it)
///   checkpoints/ckpt_NNNNNN.bin  full optimisation state every `checkpoint_every` iterations
///                                and every `checkpoint_minutes` (last 2 kept)
///   heldout.jsonl             with `eval_every`: one line per evaluation of the test views
///   manifest.json             written last
/// and appends to `<run>/progress.jsonl`. `resume` continues from the newest checkpoint.

#include <filesystem>
#include <string>

#include "mvgsr/core/json.h"
#include "mvgsr/core/result.h"
#include "mvgsr/core/run_dir.h"
#include "mvgsr/scene/scene.h"
#include "mvgsr/tools/tool.h"
#include "mvgsr/train/trainer.h"

namespace mvgsr::tools {

enum class TrainMasks {
  kAuto,          ///< user ignore masks when the scene has them, else none
  kNone,          ///< train on every pixel
  kIgnore,        ///< scene/masks/ignore
  kDistractorGt,  ///< scene/masks/distractor_gt (robustified scenes: the GT masks)
  kMvgsrSam,      ///< masks/sam (mvgsr-mask: refined Mask_sam)
  kMvgsrMv,       ///< masks/mv (mvgsr-mask: multi-view Mask_mv before refinement)
};

struct TrainToolOptions {
  std::filesystem::path run_dir;
  std::string stage = "train";
  train::TrainOptions train;
  train::InitOptions init;
  TrainMasks masks = TrainMasks::kAuto;
  /// Every mask is grown by this many pixels (an elliptic dilation) before training: a
  /// distractor's soft or missed edge pixels then stay out of the losses too. ≥ 0.
  int mask_dilate_px = 0;
  int snapshot_every = 500;
  int checkpoint_every = 2000;
  /// Also a checkpoint once this many minutes have passed since the last one (or the start), so
  /// that a kill loses at most that much work on a slow machine or a large scene (0: only
  /// every `checkpoint_every`). Checkpoints do not change the training.
  double checkpoint_minutes = 0;
  int log_every = 10;  ///< progress.jsonl line every N iterations
  /// Every N iterations (0: never) the current model renders the scene's test views, and their
  /// mean PSNR and SSIM against the photos (as `mvgsr-eval images` scores them: full SH degree,
  /// black background, PSNR inside the object masks where the views have them) go to the log,
  /// to progress.jsonl (`"event": "heldout"`) and to <stage>/heldout.jsonl: the held-out curve
  /// of a long run, without copying snapshots. Does not change the training.
  int eval_every = 0;
  bool resume = false;
  [[nodiscard]] Result<void> validate() const;
};

struct TrainSummary {
  int iterations = 0;
  std::size_t gaussians = 0;
  double seconds = 0;  ///< this invocation's wall time
  /// The training's wall time over all its invocations: the time recorded with the checkpoint it
  /// resumed from (the work up to that checkpoint, not what a killed run did after it) plus
  /// this invocation's. Equals `seconds` for a run that did not resume.
  double total_seconds = 0;
  /// Peak resident memory over the same invocations (the checkpoint's record and this one's).
  std::size_t peak_rss_bytes = 0;
  double mean_psnr_last = 0;  ///< mean training-view PSNR over the last 100 iterations
  /// The last held-out evaluation of this invocation (`eval_every`): iteration, psnr, ssim,
  /// views, psnr_object (when the views have object masks); null when none ran.
  Json last_heldout;
  int resumed_from = 0;
};

/// The training views of a run dir's scene as the trainer takes them: photos, masks chosen by
/// `masks` (grown by `dilate_px`), neighbour lists for the multi-view terms.
[[nodiscard]] Result<std::vector<train::TrainView>> load_train_views(const RunDir& run,
                                                                     const Scene& scene,
                                                                     TrainMasks masks,
                                                                     int dilate_px);

[[nodiscard]] Result<TrainSummary> run_train(const TrainToolOptions& options,
                                             const ToolContext& ctx);

}  // namespace mvgsr::tools
