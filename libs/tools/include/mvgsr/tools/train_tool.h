#pragma once
/// `mvgsr-train`: trains planar Gaussians on an imported run dir and writes `<run>/<stage>/`:
///   point_cloud.ply           final model (standard 3DGS .ply)
///   latest.ply                snapshot every `snapshot_every` iterations (atomic: viewers poll it)
///   checkpoints/ckpt_NNNNNN.bin  full optimisation state every `checkpoint_every` (last 2 kept)
///   manifest.json             written last
/// and appends to `<run>/progress.jsonl`. `resume` continues from the newest checkpoint.

#include <filesystem>
#include <string>

#include "mvgsr/core/result.h"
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
  int log_every = 10;  ///< progress.jsonl line every N iterations
  bool resume = false;
  [[nodiscard]] Result<void> validate() const;
};

struct TrainSummary {
  int iterations = 0;
  std::size_t gaussians = 0;
  double seconds = 0;
  double mean_psnr_last = 0;  ///< mean training-view PSNR over the last 100 iterations
  int resumed_from = 0;
};

[[nodiscard]] Result<TrainSummary> run_train(const TrainToolOptions& options,
                                             const ToolContext& ctx);

}  // namespace mvgsr::tools
