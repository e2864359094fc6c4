#pragma once
/// The rasterizer benchmark behind `mvgsr-bench raster`: forward and backward wall time and blend
/// throughput for surface-distributed Gaussians (sample_surface_gaussians on a mesh), over image
/// sizes, Gaussian counts and thread counts.
///
/// Throughput is in G pairs/s, a pair being a (pixel, Gaussian) pair a plain 3DGS tile loop walks
/// (every pixel of a tile visits the tile's list front to back until it stops:
/// ForwardCounters::traversed). That is how a blend micro-kernel (tile data in cache, no
/// projection or sort, every pair evaluated) counts its work, so the rate says how close the whole
/// rasterizer comes to the kernel's ceiling on the same frame. The forward+backward rate divides
/// the same count by the forward+backward time. Ratios are to the reference figures (a
/// hand-tuned AVX-512 micro-kernel on 2 threads of this machine) and to the micro-kernel measured
/// here (run_kernel_reference). Our kernel skips the tile rows outside each Gaussian's 3σ
/// y-extent, so it computes fewer exponents than it walks (ForwardCounters::evaluations, also
/// printed).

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
  /// Active SH degree of the renders, −1..sh_degree (−1: the model's). The trainer renders the
  /// L_mv neighbour view at 0.
  int render_sh_degree = -1;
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
  [[nodiscard]] double forward_rate() const;             ///< G traversed pairs/s
  [[nodiscard]] double forward_backward_rate() const;    ///< G traversed pairs/s
  [[nodiscard]] double forward_evaluation_rate() const;  ///< G computed exponents/s
};

/// The blend micro-kernel reference: a plain 3DGS tile loop over `entries` random Gaussians per
/// 16×16 tile, forward (RGB, alpha) and a Gaussian-major backward, on `tiles` tiles per thread
/// that stay in cache, `repeats` passes, median of 5 trials.
struct KernelReferenceOptions {
  int threads = 2;
  int entries = 256;  ///< Gaussians per tile (the 300k 800×600 scene has ~260)
  int tiles = 8;
  int repeats = 40;
  std::uint64_t seed = 1;
};

struct KernelReference {
  std::uint64_t walked = 0;  ///< (pixel, Gaussian) pairs per trial
  double forward_ms = 0, backward_ms = 0;
  double forward_rate = 0, forward_backward_rate = 0;  ///< G pairs/s
  double checksum = 0;                                 ///< keeps the backward's results alive
};

/// Errors: kInvalidArgument.
[[nodiscard]] Result<KernelReference> run_kernel_reference(const KernelReferenceOptions& options);

/// Runs every (count, width, map set, threads) combination with `camera` resized to each width.
/// Errors: kInvalidArgument (options, camera), those of sample_surface_gaussians.
[[nodiscard]] Result<std::vector<RasterBenchRow>> run_raster_bench(
    const TriangleMesh& mesh, const Camera& camera, const RasterBenchOptions& options);

/// Markdown tables (throughput with ratios, stage breakdown). `measured` (may be null) adds the
/// ratios to the micro-kernel measured on this machine.
[[nodiscard]] std::string format_raster_bench(const std::vector<RasterBenchRow>& rows,
                                              const RasterBenchOptions& options,
                                              const KernelReference* measured);

}  // namespace mvgsr::splat
