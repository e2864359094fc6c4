#pragma once
/// The rasterizer benchmark behind `mvgsr-bench raster`: forward and backward wall time and blend
/// throughput for surface-distributed Gaussians (sample_surface_gaussians on a mesh), over image
/// sizes, Gaussian counts and thread counts.
///
/// Throughput is in G evaluations/s, an evaluation being a (pixel, Gaussian) pair whose exponent
/// the blend kernel computes (ForwardCounters::evaluations); the forward+backward rate divides the
/// forward's evaluations by the forward+backward time. Ratios are to reference figures of a
/// hand-tuned AVX-512 blend micro-kernel (tile data in cache, no projection or sort) on 2 threads.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::splat {

struct RasterBenchOptions {
  std::vector<std::size_t> gaussian_counts = {100000, 300000};  ///< each ≥ 1
  std::vector<int> widths = {400, 800};  ///< image widths; heights keep the camera's aspect
  std::vector<int> threads = {1, 2};     ///< each ≥ 1
  int repeats = 5;                       ///< timed forward+backward runs per row (median), ≥ 1
  int warmup = 1;                        ///< untimed runs first, ≥ 0
  int sh_degree = 3;                     ///< 0..3
  /// Map sets to run: true = all maps (RGB, alpha and the PGSR geometry maps, all differentiated),
  /// false = RGB and alpha only. Each entry gives its own rows.
  std::vector<bool> geometry = {true};
  std::uint64_t seed = 1;
  /// Reference figures, G evaluations/s (AVX-512 micro-kernel, 2 threads, this project's bench
  /// machine): forward and forward+backward.
  double reference_forward = 8.0;
  double reference_forward_backward = 1.7;

  /// Errors: kInvalidArgument naming the field.
  [[nodiscard]] Result<void> validate() const;
};

struct RasterBenchRow {
  bool geometry = true;  ///< all maps (true) or RGB + alpha only
  std::size_t gaussians = 0;
  int width = 0, height = 0, threads = 0;
  std::uint32_t visible = 0;
  std::uint64_t tile_pairs = 0, evaluations = 0, traversed = 0;
  double forward_ms = 0, backward_ms = 0;  ///< medians
  // Median stage times of the forward and backward.
  double preprocess_ms = 0, binning_ms = 0, blend_ms = 0, finish_ms = 0;
  double backward_blend_ms = 0, backward_reduce_ms = 0;
  [[nodiscard]] double forward_rate() const;           ///< G evaluations/s
  [[nodiscard]] double forward_backward_rate() const;  ///< G evaluations/s
};

/// Runs every (count, width, map set, threads) combination with `camera` resized to each width.
/// Errors: kInvalidArgument (options, camera), those of sample_surface_gaussians.
[[nodiscard]] Result<std::vector<RasterBenchRow>> run_raster_bench(
    const TriangleMesh& mesh, const Camera& camera, const RasterBenchOptions& options);

/// Markdown tables (throughput with ratios, stage breakdown).
[[nodiscard]] std::string format_raster_bench(const std::vector<RasterBenchRow>& rows,
                                              const RasterBenchOptions& options);

}  // namespace mvgsr::splat
