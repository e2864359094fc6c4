#pragma once
/// `mvgsr run`: the whole MVGSR chain over the stage tools' library entry points —
///   import → coarse (7k, no masks) → masks (Mask_mv → Mask_sam) → train (30k with the masks,
///   L_mv and MV-Prune) → mesh (TSDF) → render + eval (test views; geometry when a GT mesh
///   exists) → report
/// in one run directory. Resumable: `<run>/pipeline.json` records, per finished stage, a key made
/// of the stage's options and its upstream stage's key; a stage whose manifest exists and whose
/// key matches is skipped, any other is (re)run — and a training stage killed midway continues
/// from its last checkpoint when its key still matches. One progress file for all stages
/// (`<run>/progress.jsonl`), and a timing table at the end next to the paper's (RTX 4090) times.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/mask_tool.h"
#include "mvgsr/tools/mesh_tool.h"
#include "mvgsr/tools/tool.h"
#include "mvgsr/tools/train_tool.h"

namespace mvgsr::tools {

/// Which masks the final training uses (the comparison (a)–(d) runs these).
enum class PipelineMasks { kMvgsr, kGroundTruth, kNone };

struct PipelineOptions {
  /// A dataset folder to import, or an existing run dir (with scene/scene.json: no import).
  std::filesystem::path input;
  std::filesystem::path run_dir;
  ImportOptions import;  ///< input/run_dir are filled in from the above
  TrainToolOptions coarse;
  MaskToolOptions masks;
  TrainToolOptions train;
  MeshToolOptions mesh;
  PipelineMasks final_masks = PipelineMasks::kMvgsr;
  bool report = true;  ///< a missing web bundle only warns
  std::vector<std::filesystem::path> web_dirs;
  int threads = 0;

  /// MVGSR's defaults: coarse 7,000 iterations without masks or L_mv; final 30,000 with the
  /// masks from mvgsr-mask, L_mv from 7,000 and MV-Prune.
  static PipelineOptions mvgsr_defaults();
  [[nodiscard]] Result<void> validate() const;
};

/// Moves the schedule points of a 30,000-iteration run (normal and multi-view terms from 7,000,
/// MV-Prune from/every, opacity resets every 3,000) to the same fractions of `iterations` (short
/// runs: demos, tests); densification ends at half the run or at the default 3,500, whichever
/// comes first (PGSR's half of the run for every run up to 7,000 iterations). The observation
/// trim's period keeps its count per densifying stretch (every 1,000 of 3,500) and the weight
/// prune follows densification by the default's gap (3,500 iterations at 30k) scaled with the
/// run. 30,000 leaves every default as it is. A given `densify_until` replaces the scaled one
/// (the trim and the weight prune then follow it).
void scale_schedule(train::TrainOptions& t, int iterations,
                    std::optional<int> densify_until = std::nullopt);

struct StageTiming {
  std::string stage;
  double seconds = 0;
  bool skipped = false;  ///< finished earlier with the same key
  std::string note;      ///< a short summary (Gaussians, PSNR, mask IoU, ...)
  /// Peak resident memory while the stage ran (reset_peak_rss() before it; skipped stages: as
  /// recorded when they ran).
  std::size_t peak_rss_bytes = 0;
};

struct PipelineSummary {
  std::vector<StageTiming> stages;
  double seconds = 0;
  std::size_t peak_rss_bytes = 0;  ///< the largest stage peak of this invocation
  /// Mean over the test views; none when the split holds no test view.
  std::optional<double> test_psnr, test_ssim;
  /// A robustified scene whose clean source run still exists: its training views scored against
  /// the clean photos (what the distractors hid), eval/images_train.*.
  std::optional<double> train_clean_psnr, train_clean_ssim;
  std::filesystem::path report;  ///< empty when no report was written
};

[[nodiscard]] Result<PipelineSummary> run_pipeline(const PipelineOptions& options,
                                                   const ToolContext& ctx);

/// The timing table (with the paper's times where it reports them), one line per stage; the
/// total row is the run's: the sum of the stages' seconds (skipped stages as recorded when they
/// ran, a resumed training over all its invocations) and their largest peak, followed by this
/// invocation's wall time when that differs.
[[nodiscard]] std::string format_timings(const PipelineSummary& summary);

}  // namespace mvgsr::tools
