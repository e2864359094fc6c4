#pragma once
/// `mvgsr-bench train`: milliseconds per training iteration (forward + loss + backward + Adam) at
/// OpenSplat's benchmark sizes, on a synthetic scene with a fixed Gaussian count (densification
/// off, so every iteration does the same work), side by side with OpenSplat `--cpu` (libtorch)
/// figures measured on this machine: 167 ms at 256×192 and 543 ms at 512×384 with ~28k Gaussians.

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
};

struct TrainBenchRow {
  int width = 0, height = 0, threads = 0;
  std::size_t gaussians = 0;
  double ms_per_iteration = 0;  ///< median
  double forward_ms = 0, backward_ms = 0;
  double update_ms = 0;     ///< regularisers, densification statistics, Adam
  double opensplat_ms = 0;  ///< reference figure for this size (0 when none)
  double target_ms = 0;
};

[[nodiscard]] Result<std::vector<TrainBenchRow>> run_train_bench(const TrainBenchOptions& options);
[[nodiscard]] std::string format_train_bench(const std::vector<TrainBenchRow>& rows);

}  // namespace mvgsr::tools
