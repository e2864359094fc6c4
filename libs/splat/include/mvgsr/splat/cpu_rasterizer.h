#pragma once
/// The CPU backend of Rasterizer: OpenMP threads over 16×16 tiles, a 16-lane SIMD blend kernel
/// over the pixels of a tile row (AVX-512 when the build targets it, a portable 16-wide loop form
/// the compiler vectorises for any other ISA).
///
/// Determinism: every tile writes only its own pixels and its own (tile, Gaussian) gradient slots;
/// per-Gaussian sums then add those slots in a fixed order (tiles in row-major order), so renders
/// and gradients are bit-identical for any thread count and schedule. There are no atomics.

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
