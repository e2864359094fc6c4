#pragma once
/// `mvgsr-bench train`: milliseconds per training iteration (forward + loss + backward + Adam) at
/// OpenSplat's benchmark sizes, on a synthetic scene with a fixed Gaussian count (densification
/// off, so every iteration does the same work), side by side with OpenSplat `--cpu` (libtorch)
/// figures measured on this machine: 167 ms at 256×192 and 543 ms at 512×384 with ~28k Gaussians.

#include <filesystem>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"

namespace mvgsr::tools {

struct TrainBenchOptions {
  std::vector<int> widths = {256, 512};  ///< 4:3 images
  std::size_t gaussians = 28000;
  std::vector<int> threads = {1, 2};
  int iterations = 60;  ///< timed
  int warmup = 10;
  /// A real scene instead of the synthetic one (both or neither): an imported run dir, whose
  /// training views are used at their imported size, and a model trained on it (`.ply`), whose
  /// Gaussians are the fixed set; `widths` and `gaussians` are then unused. The SH degree rises
  /// to the model's within the first 3 warm-up iterations (the synthetic rows stay at degree 0,
  /// as OpenSplat's first iterations do).
  std::filesystem::path run_dir, model;
  /// Gaussian orders timed in each row: "sorted" (Morton order of the means, the trainer's
  /// default) and "stored" (the order the Gaussians were created or stored in).
  std::vector<std::string> orders = {"sorted"};
  /// Rasterizer binning timed in each row: "tight" (RenderOptions::tight_bounds, the default) and
  /// "3sigma" (every Gaussian over its whole 3σ box); the same bits, the time differs.
  std::vector<std::string> bounds = {"tight"};
  /// Loss terms timed in each row: "base" (photometric + flattening, what a training does up to
  /// iteration 7,000), "normal" (+ the geometry maps and PGSR's normal consistency, a default
  /// training after 7,000) and "mv" (+ the multi-view NCC loss L_mv through a random neighbour's
  /// render, `mvgsr run`'s final training after 7,000). "mv" needs a run dir (its neighbours).
  std::vector<std::string> terms = {"base"};
  /// Per-point arithmetic of L_mv's NCC timed in each "mv" row: "float" (the trainer's) and
  /// "double" (MultiViewOptions::double_precision, the reference path).
  std::vector<std::string> ncc = {"float"};
  /// L_mv patch point spacings timed in each "mv" row (MultiViewOptions::patch_step; 1 dense).
  std::vector<int> patch_steps = {1};
  /// Training phases timed in each row: "densify" (an iteration before TrainOptions::
  /// densify_until: the densification statistics are gathered and L_mv renders its neighbour)
  /// and "refine" (one after it: no statistics, L_mv reads the neighbour's cached planar depth
  /// once that view has been rendered; raise --warmup so that most have been). Neither phase
  /// densifies: the Gaussian count stays fixed.
  std::vector<std::string> phases = {"densify"};
};

struct TrainBenchRow {
  int width = 0, height = 0, threads = 0;
  std::string order, terms, bounds, ncc, phase;
  std::size_t gaussians = 0;
  double ms_per_iteration = 0;  ///< median
  double forward_ms = 0, backward_ms = 0;
  double update_ms = 0;  ///< regularisers, densification statistics, Adam
  double mv_ms = 0;      ///< of loss + backward: L_mv with its neighbour's render (median)
  /// Of mv_ms (medians): the neighbour's render, the NCC term, the geometric term.
  double mv_render_ms = 0, mv_photometric_ms = 0, mv_geometric_ms = 0;
  double opensplat_ms = 0;  ///< reference figure for this size (0 when none)
  double target_ms = 0;
};

[[nodiscard]] Result<std::vector<TrainBenchRow>> run_train_bench(const TrainBenchOptions& options);
[[nodiscard]] std::string format_train_bench(const std::vector<TrainBenchRow>& rows);

/// `mvgsr-bench densify`: one densification step (clone, split, prune, reset of the statistics
/// and the Morton re-sort of every parameter, moment and statistic) on a random model
/// (train::random_train_state) in the one-gather form the trainer uses, side by side with the
/// stepwise form it replaced (one pass over the model per change; same result, bit for bit).
struct DensifyBenchOptions {
  std::vector<std::size_t> gaussians = {280000, 445000};
  int sh_degree = 3;
  std::vector<int> threads = {1, 2};
  int repeats = 5;  ///< timed runs per row (median), each on a fresh copy of the model
};

struct DensifyBenchRow {
  std::size_t gaussians = 0, after = 0;
  int threads = 0;
  double stepwise_ms = 0, gather_ms = 0;  ///< medians
};

[[nodiscard]] Result<std::vector<DensifyBenchRow>> run_densify_bench(
    const DensifyBenchOptions& options);
[[nodiscard]] std::string format_densify_bench(const std::vector<DensifyBenchRow>& rows);

/// `mvgsr-bench adam`: one dense Adam step of each parameter group's width over a model of
/// `gaussians` items, with every item at one step count (a model just loaded, as `mvgsr-bench
/// train` has it) and with step counts of `creation_steps` densification steps 100 iterations
/// apart spread over the items (a trained, spatially sorted model: neighbours were created at
/// different times, so their bias corrections differ).
struct AdamBenchOptions {
  std::size_t gaussians = 493290;
  std::vector<int> strides = {48, 4, 3, 1};  ///< SH (degree 3), rotation, position/scale, opacity
  /// Densification every 100 iterations from 500 to 3,500 (the default `--densify.until`; PGSR's
  /// 15,000 gives 146).
  int creation_steps = 31;
  int threads = 2;
  int repeats = 15;  ///< timed steps per row (median)
};

struct AdamBenchRow {
  int stride = 0;
  double equal_ms = 0, mixed_ms = 0;  ///< medians
};

[[nodiscard]] Result<std::vector<AdamBenchRow>> run_adam_bench(const AdamBenchOptions& options);
[[nodiscard]] std::string format_adam_bench(const std::vector<AdamBenchRow>& rows,
                                            const AdamBenchOptions& options);

}  // namespace mvgsr::tools
