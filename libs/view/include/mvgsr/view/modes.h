#pragma once
/// What the viewer colours Gaussians by, shared by its two render paths. Every mode except RGB
/// gives each Gaussian one colour (the GL path computes it in shaders/splat_preprocess.glsl, the
/// CPU path with mode_model() here — the two are kept equal by tests/view), which is then
/// alpha-blended like RGB: depth, normal, opacity and size show the blended per-Gaussian
/// quantity, as splat viewers do.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::view {

enum class RenderMode : int {
  kRgb = 0,           ///< SH colour
  kDepth = 1,         ///< camera z of the mean, turbo between depth_near and depth_far
  kNormal = 2,        ///< camera-space normal (smallest axis, facing the camera), 0.5·(n + 1)
  kOpacity = 3,       ///< turbo(sigmoid(opacity logit))
  kSize = 4,          ///< turbo of log10(largest scale) between size_lo and size_hi
  kContribution = 5,  ///< training views where the Gaussian's max T·α > 0.5: 1 view red … cap
                      ///< views blue; 0 views (never dominant) dimmed RGB
  kFloaters = 6,      ///< Gaussians near a training camera in red, the rest dimmed
};
inline constexpr int kRenderModeCount = 7;
[[nodiscard]] std::string_view to_string(RenderMode mode);
/// "rgb", "depth", "normal", "opacity", "size", "contribution", "floaters".
[[nodiscard]] Result<RenderMode> parse_render_mode(std::string_view name);

/// Per-Gaussian tags the viewer computes on the CPU and both paths read: 4 floats per Gaussian,
/// (contribution count or −1 when not computed, near-camera flag 0/1, selected flag 0/1, 0).
struct GaussianTags {
  std::vector<float> values;
  void reset(std::size_t n) { values.assign(4 * n, 0.f), set_unknown_contribution(); }
  void set_unknown_contribution() {
    for (std::size_t i = 0; i < values.size(); i += 4) values[i] = -1.f;
  }
  [[nodiscard]] std::size_t size() const { return values.size() / 4; }
};

/// Mode parameters (uniforms of the GL path).
struct ModeParams {
  RenderMode mode = RenderMode::kRgb;
  float depth_near = 0.5f, depth_far = 5.f;
  float size_lo = -3.f, size_hi = -1.f;  ///< log10 of the largest scale
  float contribution_cap = 2.f;          ///< counts at or above this show as the "many views" end
  bool show_selection = true;            ///< tint selected Gaussians orange (every mode)
};

/// Google's Turbo colour map (polynomial fit), t clamped to [0, 1]. The GLSL copy is identical.
[[nodiscard]] Eigen::Vector3f turbo(float t);

/// The 2nd and 98th percentiles of camera z over the Gaussians in front of `camera` (for the
/// depth mode's range); (0.5, 5) when none is.
[[nodiscard]] std::pair<float, float> depth_range(const GaussianSet& model, const Camera& camera);
/// The 2nd and 98th percentiles of log10(largest scale) (for the size mode).
[[nodiscard]] std::pair<float, float> size_range(const GaussianSet& model);

/// The model the CPU path renders for `params` seen from `camera`: for RGB the model itself
/// (returns false, `out` untouched) unless selected Gaussians must be tinted; otherwise a copy in
/// `out` whose SH encodes the per-Gaussian mode colour (degree 0 for the colour modes; for RGB
/// with a selection, the SH of selected Gaussians is blended with orange). Returns true when `out`
/// should be rendered instead of `model`. `tags` has tags.size() == model.size().
bool mode_model(const GaussianSet& model, const Camera& camera, const ModeParams& params,
                const GaussianTags& tags, GaussianSet& out);

/// Flags (tag 1) the Gaussians whose mean lies within `radius` of a camera centre.
void tag_near_cameras(const GaussianSet& model, std::span<const Vec3> centers, float radius,
                      GaussianTags& tags);
/// Flags (tag 2) the Gaussians whose mean lies inside the axis-aligned box [lo, hi]; returns the
/// count.
std::size_t tag_in_box(const GaussianSet& model, const Eigen::Vector3f& lo,
                       const Eigen::Vector3f& hi, GaussianTags& tags);
/// Clears the selection flags.
void clear_selection(GaussianTags& tags);

}  // namespace mvgsr::view
