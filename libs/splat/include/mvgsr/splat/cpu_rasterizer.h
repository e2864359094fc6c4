#pragma once
/// The CPU backend of Rasterizer.
///
/// Pipeline. Forward: (1) preprocess, 16 Gaussians per SIMD vector: projection, SH colour,
/// normal, 3σ box, tile rectangle, one 64-byte record per Gaussian; (2) a stable radix sort by
/// camera z and a counting scatter into per-tile lists (front to back); (3) per 16×16 tile: the
/// tile's records are gathered into a contiguous per-thread buffer, each entry gets the mask of
/// tile rows its 3σ y-extent meets, and the blend kernel walks each row's candidates with one
/// SIMD lane per pixel of the row, keeping T and the accumulated maps in registers; (4) the
/// per-Gaussian maximum of T·α. Backward: per tile, entries back to front (T recovered by division
/// from the saved final T, the saved last-contributor index bounding the walk), one vector of 16
/// per-(tile, Gaussian) sums per entry; then per 16 Gaussians the sums of their tiles and the chain
/// rule (recomputing the forward projection with the same code, so every clamp/axis/flip decision
/// is identical).
///
/// SIMD: hand-written 16-lane vectors (src/simd16.h) with three implementations — AVX-512
/// intrinsics when the build targets AVX-512F, AVX2 + FMA intrinsics (two 8-lane halves) when it
/// targets x86-64-v3, otherwise plain 16-element loops that the compiler vectorises for the target
/// ISA (SSE2, NEON). All pass the same tests; they may differ in the last bits (fused vs separate
/// multiply-add).
///
/// Determinism: every tile writes only its own pixels and its own (tile, Gaussian) slots;
/// per-Gaussian sums then add a Gaussian's slots in a fixed order (its tiles in row-major order),
/// and the sort is stable, so renders and gradients are bit-identical for any thread count and
/// schedule. There are no atomics.
///
/// Memory: the workspace grows to the largest scene seen (about 64 bytes per Gaussian for the
/// records, 72 bytes per (tile, Gaussian) pair, 16 bytes per pixel) and is reused; forward and
/// backward allocate nothing once warm. One instance must not be used from two threads at once.

#include <memory>

#include "mvgsr/splat/rasterizer.h"

namespace mvgsr::splat {

class CpuRasterizer final : public Rasterizer {
 public:
  CpuRasterizer();
  ~CpuRasterizer() override;
  CpuRasterizer(const CpuRasterizer&) = delete;
  CpuRasterizer& operator=(const CpuRasterizer&) = delete;

  [[nodiscard]] Backend backend() const override { return Backend::kCpu; }
  using Rasterizer::forward;
  [[nodiscard]] Result<void> forward(const GaussianSet& model, const Camera& camera,
                                     const RenderOptions& options, ForwardOutput& out) override;
  [[nodiscard]] Result<void> backward(const MapGradients& map_grads,
                                      GaussianGradients& out) override;

  /// Name of the blend kernel compiled in: "avx512" or "portable".
  [[nodiscard]] static const char* kernel_isa();

 private:
  struct Workspace;
  std::unique_ptr<Workspace> ws_;
};

}  // namespace mvgsr::splat
