#pragma once
/// A brute-force double-precision renderer with the rasterizer's model (rasterizer.h): no tiles,
/// no SIMD, no culling other than the near plane; every pixel walks all Gaussians in depth order
/// with the same α clamp, 1/255 skip, 3σ ellipse cut-off and T < 1e-4 stop. Written independently
/// of the CPU backend, to check its forward and (by finite differences) its backward, and to
/// validate future backends. Slow: O(pixels × Gaussians).
///
/// For finite differences it can record the discrete decisions of a render (which Gaussians
/// contribute to each pixel and in which order, the 0.99 clamps, each Gaussian's normal axis and
/// flip, mean clamp, colour clamps, the depth guard) and replay them, so that perturbed renders
/// stay on the same smooth piece of the piecewise-smooth image function — the piece whose
/// gradient the analytic backward computes.

#include <cstdint>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"
#include "mvgsr/splat/rasterizer.h"

namespace mvgsr::splat {

/// Gaussians in double precision, in GaussianSet's layout.
struct ReferenceGaussians {
  int sh_degree = 0;
  std::vector<double> means, log_scales, quats, opacity_logits, sh;
  /// Empty, or 2 per Gaussian: pixels added to the projected mean (u, v), so that finite
  /// differences can be taken w.r.t. the 2D mean.
  std::vector<double> mean2d_offsets;

  [[nodiscard]] std::size_t size() const { return opacity_logits.size(); }
  [[nodiscard]] static ReferenceGaussians from(const GaussianSet& g);
};

/// The discrete decisions of one render (see the file comment).
struct ReferenceTrace {
  struct Contribution {
    std::uint32_t gaussian = 0;
    bool clamped = false;  ///< α was min(0.99, o·G) = 0.99
  };
  struct GaussianDecisions {
    bool in_front = false;         ///< camera z > near plane and Σ2d positive definite
    int axis = 0;                  ///< index of the smallest scale
    double flip = 1;               ///< ±1 that turns the normal towards the camera
    int clamp_x = 0, clamp_y = 0;  ///< −1 / 0 / +1: tx/tz (ty/tz) clamped low / not / high
    bool color_clamped[3] = {false, false, false};
  };
  std::vector<std::uint32_t> pixel_start;   ///< width·height + 1 offsets into contributions
  std::vector<Contribution> contributions;  ///< per pixel, front to back
  std::vector<std::uint8_t> depth_valid;    ///< per pixel: −(N·r) > kMinDepthDenominator
  std::vector<GaussianDecisions> gaussians;
};

/// Maps in double, row-major, channels interleaved (as ImageF), and per-Gaussian values.
struct ReferenceImage {
  int width = 0, height = 0;
  std::vector<double> rgb, alpha, normal, distance, depth, expected_depth;
  std::vector<double> radius, max_weight;
  std::vector<std::uint8_t> visible;
};

/// Renders with options.background, options.sh_degree and options.near_plane (geometry maps are
/// always rendered). `record` (optional) receives the decisions; `replay` (optional) imposes those
/// of an earlier render of the same scene size. Errors: kInvalidArgument (options, intrinsics,
/// SH degree), kInconsistent (array sizes, a replay trace of another scene).
[[nodiscard]] Result<ReferenceImage> render_reference(const ReferenceGaussians& gaussians,
                                                      const Camera& camera,
                                                      const RenderOptions& options,
                                                      ReferenceTrace* record = nullptr,
                                                      const ReferenceTrace* replay = nullptr);

}  // namespace mvgsr::splat
