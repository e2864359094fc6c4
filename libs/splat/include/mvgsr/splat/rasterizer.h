#pragma once
/// The differentiable Gaussian rasterizer: 3D Gaussians → RGB, alpha and PGSR's planar geometry
/// maps, and analytic gradients of a scalar loss back to every Gaussian parameter.
///
/// Model (3DGS with PGSR's planar extras). For Gaussian i with normalised quaternion R_i, scales
/// s_i = exp(log_scales), opacity o_i = sigmoid(logit) and camera cam_from_world = (W, t_cw):
///   t_i = W μ_i + t_cw (camera-space mean), Σ_i = R_i S_i² R_iᵀ,
///   J_i = [[fx/tz, 0, −fx·tx'/tz²], [0, fy/tz, −fy·ty'/tz²]] with tx' = clamp(tx/tz,
///   ±1.3·frustum)·tz (the clamp is differentiated as what it is), Σ2d_i = J W Σ Wᵀ Jᵀ + 0.3·I
///   (low-pass dilation), mean (u, v) = (fx·tx/tz + cx, fy·ty/tz + cy) in continuous pixel
///   coordinates (pixel (x, y) has its centre at (x + 0.5, y + 0.5), docs/conventions.md).
/// Per pixel, Gaussians are blended front to back in order of camera z: α = min(0.99, o·G) with
/// G = exp(−½ dᵀ Σ2d⁻¹ d); a pair contributes only inside the 3σ ellipse (dᵀ Σ2d⁻¹ d ≤ 9) and when
/// α ≥ 1/255; a pixel stops before the Gaussian that would bring its transmittance T below 1e-4.
/// Weights w_i = T_i α_i. The 3σ ellipse is the only spatial cut-off, so the result does not depend
/// on the 16×16 tiling (tiles only bin work). Colour c = max(SH(view direction) + 0.5, 0) with the
/// direction μ − camera centre. The CPU backend evaluates o·G as 2^(exponent + log2 o) with a
/// degree-5 polynomial (relative error 1.6e-7). Normal: the axis of the smallest scale, in camera
/// space, flipped so that n·t < 0 (faces the camera); plane distance d_i = −n_i·t_i > 0.
///
/// Outputs per pixel (all blends are *unnormalised*, as PGSR renders them; divide by alpha for a
/// mean): rgb = Σ w c + T·background, alpha = 1 − T, normal N = Σ w n, distance D = Σ w d,
/// expected depth Z = Σ w t_z, and the unbiased planar depth D / −(N·r) with
/// r = ((u − cx)/fx, (v − cy)/fy, 1) at the pixel centre (alpha cancels; 0 where −(N·r) ≤ 1e-6).
///
/// A GPU backend implements the same interface; callers hold a `Rasterizer` from make_rasterizer.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::splat {

/// Tile size in pixels (square).
inline constexpr int kTileSize = 16;
/// Largest α of one Gaussian at one pixel.
inline constexpr float kMaxAlpha = 0.99f;
/// Contributions with α below this are skipped.
inline constexpr float kMinAlpha = 1.0f / 255.0f;
/// A pixel stops before the Gaussian that would bring its transmittance below this.
inline constexpr float kMinTransmittance = 1e-4f;
/// Variance (px²) added to every projected covariance (anti-aliasing low-pass filter).
inline constexpr float kDilation = 0.3f;
/// Planar depth is 0 where its denominator −(N·r) is at most this.
inline constexpr float kMinDepthDenominator = 1e-6f;

enum class Backend { kCpu };

/// What forward() renders and how.
struct RenderOptions {
  /// RGB 0..1 that shows through the final transmittance: rgb = Σ w c + T·background.
  Eigen::Vector3f background = Eigen::Vector3f::Zero();
  /// Active SH degree 0..3; −1 = the model's degree. Must not exceed the model's degree.
  int sh_degree = -1;
  /// Camera-space z (scene units) at or below which a Gaussian is culled; > 0. Default 0.2 as in
  /// 3DGS/PGSR, whose scenes are normalised like ours (cameras a few units from the object).
  float near_plane = 0.2f;
  /// Worker threads, 0 = all hardware threads. Never changes a bit of the result.
  int threads = 0;
  /// Render the geometry maps (normal, distance, planar depth, expected depth). Off: those images
  /// are left empty and the blend kernel does less work.
  bool geometry = true;
  /// What ForwardOutput::max_weight holds per Gaussian. Off (default): the largest blend weight
  /// T·α it reaches at a pixel (MV-Prune). On: the largest transmittance T in front of it at a
  /// pixel it blends into (PGSR's observation test: "seen" where T > 0.5). Nothing else changes.
  bool max_transmittance = false;
  /// Pixels that ForwardOutput::max_weight does not count (nonzero = not counted): the
  /// per-Gaussian statistic is then the largest over the other pixels only, so a Gaussian that
  /// blends only into these pixels reads 0. The trainer passes a view's ignore mask, so that its
  /// pruning counts (MV-Prune, the observation trim, the weight prune) take a Gaussian seen only
  /// behind a distractor mask as unseen in that view. Null (default): every pixel counts. Not
  /// owned: must outlive forward() and have the camera's image size (else kInvalidArgument).
  /// Nothing else changes.
  const ImageU8* statistic_ignore = nullptr;
  /// Compute ForwardOutput::max_weight. Off: it is left empty and the blend kernel skips the
  /// statistic (the trainer's renders, which never read it). Nothing else changes.
  bool max_weights = true;
  /// Compute GaussianGradients::mean2d_abs (the absolute-gradient densification statistic) in
  /// the backward() of this forward. Off: it is all zero and the backward kernel skips its two
  /// sums (the trainer after densification). Every other gradient keeps its bits.
  bool abs_gradients = true;
  /// Bin each Gaussian tightly (on) instead of over its whole 3σ box (off): over the tiles of
  /// the box of the pixels where it can pass the α ≥ 1/255 test (Mahalanobis distance² ≤
  /// 2·ln(255·o), inside the 3σ ellipse; a Gaussian of opacity below 0.35 covers fewer tiles,
  /// one below 1/255 none), and in each tile only over the rows where that ellipse reaches one
  /// of the tile's pixels. The pairs it drops never blend, so every output and gradient bit is
  /// the one of the 3σ box (test "the tight bounds change no bit"); `visible` and `radius` keep
  /// the 3σ box.
  bool tight_bounds = true;

  /// Errors: kInvalidArgument naming the field (sh_degree < −1 or > 3, near_plane ≤ 0 or not
  /// finite, background not finite, threads < 0).
  [[nodiscard]] Result<void> validate() const;
  /// validate(), and statistic_ignore (when set) of `width` × `height` × 1: else
  /// kInvalidArgument naming both sizes.
  [[nodiscard]] Result<void> validate(int width, int height) const;
};

/// Work counters and stage times of one forward().
struct ForwardCounters {
  /// (pixel, Gaussian) pairs for which the blend kernel computed the Gaussian (its exponent and
  /// G), before the α/1/255/3σ tests: pixels still blending × the tile-list Gaussians whose 3σ
  /// y-extent covers the pixel's row.
  std::uint64_t evaluations = 0;
  /// (pixel, Gaussian) pairs traversed front to back before the pixel stopped, including those the
  /// kernel skipped because the pixel row lies outside the Gaussian's 3σ y-extent (what a plain
  /// 3DGS tile traversal evaluates).
  std::uint64_t traversed = 0;
  std::uint64_t tile_pairs = 0;  ///< (tile, Gaussian) entries in the tile lists
  std::uint32_t visible = 0;     ///< Gaussians that touch at least one pixel's 3σ box
  double preprocess_ms = 0;      ///< projection, SH, culling
  double binning_ms = 0;         ///< depth sort and tile lists
  double blend_ms = 0;           ///< per-tile blending
  double finish_ms = 0;          ///< per-Gaussian statistics
};

/// Everything forward() produces. Images are row-major with interleaved channels.
struct ForwardOutput {
  ImageF rgb;             ///< 3 channels
  ImageF alpha;           ///< 1 channel, 1 − T
  ImageF normal;          ///< 3 channels, camera space, Σ w n (not normalised)
  ImageF distance;        ///< 1 channel, Σ w d
  ImageF depth;           ///< 1 channel, planar depth D / −(N·r) (camera z)
  ImageF expected_depth;  ///< 1 channel, Σ w t_z (not normalised: divide by alpha)
  /// Per Gaussian: ceil(3·sqrt(largest eigenvalue of Σ2d)) in pixels (3DGS's radius), 0 when not
  /// visible.
  std::vector<float> radius;
  /// Per Gaussian: 1 when in front of the near plane and its 3σ box covers a pixel centre.
  std::vector<std::uint8_t> visible;
  /// Per Gaussian: the largest blend weight T·α it reaches at any pixel (MV-Prune counts views
  /// where this exceeds 0.5); with RenderOptions::max_transmittance, the largest transmittance in
  /// front of it at a pixel it blends into.
  std::vector<float> max_weight;
  ForwardCounters counters;
};

/// ∂L/∂(each output map) for backward(). An empty image means a zero gradient; a non-empty one
/// must have the size of the rendered image and the map's channel count.
struct MapGradients {
  ImageF rgb;
  ImageF alpha;
  ImageF normal;
  ImageF distance;
  ImageF depth;
  ImageF expected_depth;
};

/// Stage times of one backward().
struct BackwardCounters {
  double blend_ms = 0;   ///< per-tile reverse traversal
  double reduce_ms = 0;  ///< per-Gaussian reduction and chain rule to the parameters
};

/// ∂L/∂(every Gaussian parameter), in GaussianSet's layout, plus densification statistics.
struct GaussianGradients {
  std::vector<float> means;           ///< 3 per Gaussian
  std::vector<float> log_scales;      ///< 3 per Gaussian
  std::vector<float> quats;           ///< 4 per Gaussian (w x y z), w.r.t. the unnormalised values
  std::vector<float> opacity_logits;  ///< 1 per Gaussian
  std::vector<float> sh;              ///< K·3 per Gaussian; 0 above the active degree
  /// 2 per Gaussian: ∂L/∂(u, v) of the projected mean, in pixels⁻¹ (3DGS's mean-2D gradient is in
  /// NDC: multiply by (W/2, H/2)).
  std::vector<float> mean2d;
  /// 2 per Gaussian: Σ over pixels p of |∂L_p/∂u|, |∂L_p/∂v| (AbsGS/PGSR absolute gradient),
  /// pixels⁻¹.
  std::vector<float> mean2d_abs;
  BackwardCounters counters;

  [[nodiscard]] std::size_t size() const { return opacity_logits.size(); }
  /// |∂L/∂(u, v)| of Gaussian i.
  [[nodiscard]] float mean2d_norm(std::size_t i) const;
  /// |(Σ|∂L_p/∂u|, Σ|∂L_p/∂v|)| of Gaussian i.
  [[nodiscard]] float mean2d_abs_norm(std::size_t i) const;
};

/// A rasterizer owns its workspace: buffers grow to the largest scene seen and are reused, so
/// repeated calls allocate nothing once warm (pass the same ForwardOutput / GaussianGradients).
/// An instance is not safe to use from two threads at once; use one per thread.
class Rasterizer {
 public:
  virtual ~Rasterizer();
  [[nodiscard]] virtual Backend backend() const = 0;

  /// Renders `model` seen by `camera` into `out`, reusing out's buffers when their sizes match.
  /// Saves what backward() needs. `model` must stay alive and unchanged until the matching
  /// backward() (the saved state refers to it, like autograd's saved tensors).
  /// Errors: kInvalidArgument (options, camera intrinsics, SH degree above the model's),
  /// kInconsistent (array sizes of `model` disagree).
  [[nodiscard]] virtual Result<void> forward(const GaussianSet& model, const Camera& camera,
                                             const RenderOptions& options, ForwardOutput& out) = 0;
  /// Same, returning a fresh output.
  [[nodiscard]] Result<ForwardOutput> forward(const GaussianSet& model, const Camera& camera,
                                              const RenderOptions& options);

  /// Gradients of L w.r.t. the model of the last forward(), given ∂L/∂(maps). Overwrites `out`
  /// (resized to the model). Errors: kInvalidArgument when no forward() ran or geometry gradients
  /// are given for a forward without geometry; kInconsistent for a map of the wrong size.
  [[nodiscard]] virtual Result<void> backward(const MapGradients& map_grads,
                                              GaussianGradients& out) = 0;
};

/// The per-view statistics below render every camera once with their `options` (geometry off)
/// into `scratch`. `ignore`, when not empty, has one entry per camera: the pixels of that view
/// the statistic does not count (RenderOptions::statistic_ignore; a null entry: all count).
/// Errors: kInvalidArgument when `ignore` is neither empty nor one per camera; the rasterizer's.

/// MV-Prune's per-Gaussian count: the number of `cameras` in which the Gaussian's largest blend
/// weight T·α exceeds `threshold` (REFERENCE.md item 8: 0.5).
[[nodiscard]] Result<std::vector<std::uint32_t>> count_contributing_views(
    Rasterizer& rasterizer, const GaussianSet& model, std::span<const Camera> cameras,
    RenderOptions options, float threshold, ForwardOutput& scratch,
    std::span<const ImageU8* const> ignore = {});

/// PGSR's observation count: the number of `cameras` in which the Gaussian blends into at least
/// one pixel with a transmittance in front of it above `min_transmittance` (PGSR: 0.5), i.e. in
/// which it is seen rather than hidden (max_transmittance on).
[[nodiscard]] Result<std::vector<std::uint32_t>> count_observing_views(
    Rasterizer& rasterizer, const GaussianSet& model, std::span<const Camera> cameras,
    RenderOptions options, float min_transmittance, ForwardOutput& scratch,
    std::span<const ImageU8* const> ignore = {});

/// Per Gaussian, the largest blend weight T·α it reaches at any pixel of any of `cameras` (0 for
/// one no camera sees): the contribution test of the trainer's weight prune.
[[nodiscard]] Result<std::vector<float>> largest_blend_weights(
    Rasterizer& rasterizer, const GaussianSet& model, std::span<const Camera> cameras,
    RenderOptions options, ForwardOutput& scratch, std::span<const ImageU8* const> ignore = {});

/// Creates a rasterizer for `backend`. Errors: kUnsupported for a backend not built in.
[[nodiscard]] Result<std::unique_ptr<Rasterizer>> make_rasterizer(Backend backend);

}  // namespace mvgsr::splat
