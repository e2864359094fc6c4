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

Result<void> RenderOptions::validate(int width, int height) const {
  MVGSR_TRY_VOID(validate());
  if (const ImageU8* ig = statistic_ignore;
      ig != nullptr && (ig->width() != width || ig->height() != height || ig->channels() != 1))
    return fail(ErrorCode::kInvalidArgument,
                "statistic ignore mask is " + std::to_string(ig->width()) + "x" +
                    std::to_string(ig->height()) + "x" + std::to_string(ig->channels()) +
                    ", the image " + std::to_string(width) + "x" + std::to_string(height) + "x1");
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

Result<void> check_ignore(std::span<const Camera> cameras, std::span<const ImageU8* const> ignore) {
  if (!ignore.empty() && ignore.size() != cameras.size())
    return fail(ErrorCode::kInvalidArgument,
                "per-view statistic: " + std::to_string(ignore.size()) + " ignore masks for " +
                    std::to_string(cameras.size()) + " cameras");
  return ok();
}

/// Renders every camera with geometry off (and the view's ignore mask, if any) and hands its
/// per-Gaussian statistic to `take(max_weight)`.
template <class Take>
Result<void> for_each_view_statistic(Rasterizer& rasterizer, const GaussianSet& model,
                                     std::span<const Camera> cameras, RenderOptions options,
                                     std::span<const ImageU8* const> ignore, ForwardOutput& scratch,
                                     Take&& take) {
  MVGSR_TRY_VOID(check_ignore(cameras, ignore));
  options.geometry = false;  // only the per-Gaussian statistic is needed
  options.max_weights = true;
  for (std::size_t v = 0; v < cameras.size(); ++v) {
    options.statistic_ignore = ignore.empty() ? nullptr : ignore[v];
    MVGSR_TRY_VOID(rasterizer.forward(model, cameras[v], options, scratch));
    take(std::span<const float>(scratch.max_weight));
  }
  return ok();
}

// Views in which the per-Gaussian statistic (T·α, or the transmittance in front) exceeds
// `threshold`.
Result<std::vector<std::uint32_t>> count_views_above(Rasterizer& rasterizer,
                                                     const GaussianSet& model,
                                                     std::span<const Camera> cameras,
                                                     RenderOptions options, bool transmittance,
                                                     float threshold, ForwardOutput& scratch,
                                                     std::span<const ImageU8* const> ignore) {
  std::vector<std::uint32_t> counts(model.size(), 0);
  options.max_transmittance = transmittance;
  MVGSR_TRY_VOID(for_each_view_statistic(rasterizer, model, cameras, options, ignore, scratch,
                                         [&](std::span<const float> m) {
                                           for (std::size_t i = 0; i < counts.size(); ++i)
                                             counts[i] += m[i] > threshold;
                                         }));
  return counts;
}

}  // namespace

Result<std::vector<float>> largest_blend_weights(Rasterizer& rasterizer, const GaussianSet& model,
                                                 std::span<const Camera> cameras,
                                                 RenderOptions options, ForwardOutput& scratch,
                                                 std::span<const ImageU8* const> ignore) {
  std::vector<float> largest(model.size(), 0.0f);
  options.max_transmittance = false;
  MVGSR_TRY_VOID(for_each_view_statistic(rasterizer, model, cameras, options, ignore, scratch,
                                         [&](std::span<const float> m) {
                                           for (std::size_t i = 0; i < largest.size(); ++i)
                                             largest[i] = std::max(largest[i], m[i]);
                                         }));
  return largest;
}

Result<std::vector<std::uint32_t>> count_contributing_views(
    Rasterizer& rasterizer, const GaussianSet& model, std::span<const Camera> cameras,
    RenderOptions options, float threshold, ForwardOutput& scratch,
    std::span<const ImageU8* const> ignore) {
  return count_views_above(rasterizer, model, cameras, options, false, threshold, scratch, ignore);
}

Result<std::vector<std::uint32_t>> count_observing_views(
    Rasterizer& rasterizer, const GaussianSet& model, std::span<const Camera> cameras,
    RenderOptions options, float min_transmittance, ForwardOutput& scratch,
    std::span<const ImageU8* const> ignore) {
  return count_views_above(rasterizer, model, cameras, options, true, min_transmittance, scratch,
                           ignore);
}

Result<std::unique_ptr<Rasterizer>> make_rasterizer(Backend backend) {
  switch (backend) {
    case Backend::kCpu:
      return std::unique_ptr<Rasterizer>(std::make_unique<CpuRasterizer>());
  }
  return fail(ErrorCode::kUnsupported, "rasterizer backend not built in");
}

}  // namespace mvgsr::splat
