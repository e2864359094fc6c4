#pragma once
/// A Gaussian model being optimised: parameters, Adam state per group, and the statistics
/// densification needs (3DGS / PGSR adaptive density control), kept in step by every structural
/// change (prune, clone, split) so optimiser moments always belong to the right Gaussian.

#include <cstdint>
#include <span>
#include <vector>

#include "mvgsr/core/random.h"
#include "mvgsr/geometry/mesh.h"
#include "mvgsr/train/adam.h"

namespace mvgsr::train {

struct TrainState {
  GaussianSet params;
  AdamState means, log_scales, quats, opacity, sh;
  /// Per Gaussian since the last densification: Σ‖∂L/∂μ2d‖ over views where it was visible, in
  /// 3DGS's NDC units (pixel gradient × (W/2, H/2)), the same for the absolute (AbsGS/PGSR)
  /// gradient, the number of those views, the largest screen radius (px).
  std::vector<float> grad_accum, abs_grad_accum, max_radius;
  std::vector<std::uint32_t> denom;

  [[nodiscard]] std::size_t size() const { return params.size(); }
  /// Sizes every optimiser/statistic array to the parameters (new entries zero).
  void sync_sizes();
  void reset_stats();
  bool operator==(const TrainState&) const = default;
};

[[nodiscard]] TrainState make_train_state(GaussianSet params);

/// Keeps Gaussians with keep[i] != 0 (parameters, moments, statistics).
void keep_only(TrainState& s, std::span<const std::uint8_t> keep);
/// Appends exact copies of the listed Gaussians with fresh optimiser state (3DGS clone).
void clone_gaussians(TrainState& s, std::span<const std::uint32_t> idx);
/// Replaces each listed Gaussian by `n` Gaussians whose means are sampled from it and whose
/// scales are divided by 1.6 (3DGS split). New entries get fresh optimiser state.
void split_gaussians(TrainState& s, std::span<const std::uint32_t> idx, int n, Rng& rng);

/// Reorders the Gaussians (parameters, moments, statistics): Gaussian k becomes old Gaussian
/// order[k]. One gather per array on `threads` threads, into memory advised for huge pages.
void reorder(TrainState& s, std::span<const std::uint32_t> order, int threads = 1);
/// Reorders the Gaussians along the Morton curve of their means (geometry's morton_order).
void sort_spatially(TrainState& s, int threads = 1);

struct DensifyOptions {
  float grad_threshold = 0.0002f;  ///< mean ‖∂L/∂μ2d‖ (NDC units as 3DGS) to clone/split
  float abs_grad_threshold = 0.0008f;  ///< PGSR's absolute-gradient split threshold
  float percent_dense = 0.001f;        ///< clone if max scale ≤ this × scene extent, else split
  float min_opacity = 0.005f;          ///< prune below
  float max_screen_radius = 20.f;      ///< px; prune above (after the first opacity reset), 0 = off
  float max_world_scale = 0.1f;        ///< × scene extent; prune above (with max_screen_radius)
  std::size_t max_gaussians = 3'000'000;  ///< no densification beyond this count
};

struct DensifyReport {
  std::size_t cloned = 0, split = 0, pruned = 0;
};

/// The Gaussians densification clones (small, mean gradient over the threshold) and splits
/// (large, mean or absolute gradient over its threshold), in index order, within the cap.
struct DensifyCandidates {
  std::vector<std::uint32_t> clone, split;
};
[[nodiscard]] DensifyCandidates densify_candidates(const TrainState& s, const DensifyOptions& o,
                                                   double scene_extent);

/// One densification + pruning step from the accumulated statistics (thresholds in NDC units as
/// 3DGS/PGSR state them). `prune_large` adds the screen-size / world-size pruning 3DGS enables
/// after the first opacity reset. Resets the statistics. With `spatial_sort` the result is
/// sorted as sort_spatially() sorts it. The same result as clone_gaussians, split_gaussians,
/// keep_only, reset_stats (and sort_spatially) in turn, bit for bit, in one gather of every
/// array on `threads` threads (the result does not depend on the thread count).
DensifyReport densify_and_prune(TrainState& s, const DensifyOptions& o, double scene_extent,
                                bool prune_large, Rng& rng, bool spatial_sort = false,
                                int threads = 1);
/// densify_and_prune as the sequence it stands for (one pass over the model per change): the
/// reference of its test and the baseline of `mvgsr-bench densify`.
DensifyReport densify_and_prune_stepwise(TrainState& s, const DensifyOptions& o,
                                         double scene_extent, bool prune_large, Rng& rng,
                                         bool spatial_sort = false);

/// A random model of `n` Gaussians of SH degree `sh_degree` in [-1, 1]³ with random moments,
/// step counts and densification statistics in which every densification case occurs (with
/// percent_dense 0.01 and extent 1: clones, splits, pruning by opacity, screen and world size):
/// the input of the densification's test and benchmark.
[[nodiscard]] TrainState random_train_state(std::size_t n, int sh_degree, std::uint64_t seed);

/// Sets every opacity to min(current, reset_to) (3DGS opacity reset) and zeroes its moments;
/// with `select` (one flag per Gaussian) only the selected ones.
void reset_opacity(TrainState& s, float reset_to = 0.01f,
                   std::span<const std::uint8_t> select = {});

}  // namespace mvgsr::train
