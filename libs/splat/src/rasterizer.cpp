#include "mvgsr/splat/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "mvgsr/splat/cpu_rasterizer.h"

namespace mvgsr::splat {

Result<void> RenderOptions::validate() const {
  if (sh_degree < -1 || sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument,
                "sh_degree must be -1 (model's) or 0..3, got " + std::to_string(sh_degree));
  if (!(near_plane > 0.0f) || !std::isfinite(near_plane))
    return fail(ErrorCode::kInvalidArgument,
                "near_plane must be positive and finite, got " + std::to_string(near_plane));
  if (!background.allFinite())
    return fail(ErrorCode::kInvalidArgument, "background colour must be finite");
  if (threads < 0)
    return fail(
        ErrorCode::kInvalidArgument,
        "threads must be >= 0 (0 = OMP_NUM_THREADS or all cores), got " + std::to_string(threads));
  return ok();
}

float GaussianGradients::mean2d_norm(std::size_t i) const {
  return std::hypot(mean2d[2 * i], mean2d[2 * i + 1]);
}

float GaussianGradients::mean2d_abs_norm(std::size_t i) const {
  return std::hypot(mean2d_abs[2 * i], mean2d_abs[2 * i + 1]);
}

Rasterizer::~Rasterizer() = default;

Result<ForwardOutput> Rasterizer::forward(const GaussianSet& model, const Camera& camera,
                                          const RenderOptions& options) {
  ForwardOutput out;
  MVGSR_TRY_VOID(forward(model, camera, options, out));
  return out;
}

namespace {

// Views in which the per-Gaussian statistic (T·α, or the transmittance in front) exceeds
// `threshold`.
Result<std::vector<std::uint32_t>> count_views_above(Rasterizer& rasterizer,
                                                     const GaussianSet& model,
                                                     std::span<const Camera> cameras,
                                                     RenderOptions options, bool transmittance,
                                                     float threshold, ForwardOutput& scratch) {
  std::vector<std::uint32_t> counts(model.size(), 0);
  options.geometry = false;  // only the per-Gaussian statistic is needed
  options.max_transmittance = transmittance;
  for (const Camera& c : cameras) {
    MVGSR_TRY_VOID(rasterizer.forward(model, c, options, scratch));
    for (std::size_t i = 0; i < counts.size(); ++i) counts[i] += scratch.max_weight[i] > threshold;
  }
  return counts;
}

}  // namespace

Result<std::vector<float>> largest_blend_weights(Rasterizer& rasterizer, const GaussianSet& model,
                                                 std::span<const Camera> cameras,
                                                 RenderOptions options, ForwardOutput& scratch) {
  std::vector<float> largest(model.size(), 0.0f);
  options.geometry = false;
  options.max_transmittance = false;
  for (const Camera& c : cameras) {
    MVGSR_TRY_VOID(rasterizer.forward(model, c, options, scratch));
    for (std::size_t i = 0; i < largest.size(); ++i)
      largest[i] = std::max(largest[i], scratch.max_weight[i]);
  }
  return largest;
}

Result<std::vector<std::uint32_t>> count_contributing_views(Rasterizer& rasterizer,
                                                            const GaussianSet& model,
                                                            std::span<const Camera> cameras,
                                                            RenderOptions options, float threshold,
                                                            ForwardOutput& scratch) {
  return count_views_above(rasterizer, model, cameras, options, false, threshold, scratch);
}

Result<std::vector<std::uint32_t>> count_observing_views(
    Rasterizer& rasterizer, const GaussianSet& model, std::span<const Camera> cameras,
    RenderOptions options, float min_transmittance, ForwardOutput& scratch) {
  return count_views_above(rasterizer, model, cameras, options, true, min_transmittance, scratch);
}

Result<std::unique_ptr<Rasterizer>> make_rasterizer(Backend backend) {
  switch (backend) {
    case Backend::kCpu:
      return std::unique_ptr<Rasterizer>(std::make_unique<CpuRasterizer>());
  }
  return fail(ErrorCode::kUnsupported, "rasterizer backend not built in");
}

}  // namespace mvgsr::splat
