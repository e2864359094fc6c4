#pragma once
/// Multi-view losses between one rendered reference view and one neighbour view: MVGSR's
/// photometric multi-view loss L_mv (paper §"Multi-view Consistency", REFERENCE.md step 7) and,
/// separately, PGSR's multi-view geometric loss. Both return the loss value and its analytic
/// gradient with respect to the rendered maps; the caller scales them by its weights (MVGSR: 0.2
/// for L_mv, PGSR: 0.03 for the geometric term) and adds them into splat::MapGradients.
///
/// Geometry. Camera frames are OpenCV's (docs/conventions.md); continuous pixel coordinates put
/// pixel (x, y)'s centre at (x + 0.5, y + 0.5). A rendered pixel's plane is {X : N·X + D = 0} in
/// the reference camera frame, with N = Σ w n the rendered (unnormalised) normal and D = Σ w d the
/// rendered distance (splat/rasterizer.h: n faces the camera, d = −n·p > 0). With the relative pose
/// R_rel = R_n R_rᵀ, t_rel = −R_rel t_r + t_n (cam_from_world of each view) the plane induces the
/// homography H = K_n (R_rel − t_rel Nᵀ / D) K_r⁻¹ (PGSR's formula; MVGSR's H_nr written in the
/// other direction). H depends on N / D only, so the blended alpha cancels and the raw maps can be
/// used as PGSR does; the gradients are those of the raw maps.
///
/// Forward–backward reprojection error e of a reference pixel centre p: back-project p with the
/// reference planar depth Z_r, project into the neighbour (p_n), sample the neighbour's planar
/// depth bilinearly at p_n, back-project that point, project it into the reference, e = |p' − p| in
/// pixels (PGSR's check; MVGSR's E_repro). Pixels with e above max_reprojection_error_px are
/// treated as occluded in the neighbour (or seen wrongly there) and excluded.
///
/// Bilinear sampling at continuous coordinates (u, v) reads the four pixels around (u − 0.5,
/// v − 0.5); it is defined for 0.5 ≤ u ≤ width − 0.5, 0.5 ≤ v ≤ height − 0.5 (outside = invalid,
/// no clamping or padding).
///
/// In a training step (MVGSR: L += 0.2 · L_mv), with the neighbour rendered for its depth:
///   Rng rng = Rng::for_item(seed ^ kSomeSalt, iteration);  // a pure function of the iteration
///   const MultiViewLoss mv = MVGSR_TRY(multiview_photometric_loss(
///       {view.camera, view.image, mask}, fwd, {nb.camera, nb.image, nb_mask}, nb_fwd.depth, rng));
///   loss += 0.2 * mv.value;
///   MVGSR_TRY_VOID(mv.add_gradients(map_grads.normal, map_grads.distance, 0.2f));
///
/// Determinism: per-sample work writes per-sample slots and all sums run serially in a fixed
/// order, so every result is bit-identical for every thread count.

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/random.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/splat/rasterizer.h"

namespace mvgsr::train {

/// The homography from reference to neighbour continuous pixel coordinates (homogeneous) induced
/// by the plane {X : normal·X + distance = 0} in the reference camera frame (see the file comment):
/// H = K_n (R_rel − t_rel normalᵀ / distance) K_r⁻¹. Scaling (normal, distance) together leaves the
/// mapping unchanged. `distance` must be non-zero (not checked).
[[nodiscard]] Mat3 plane_homography(const Camera& reference, const Camera& neighbour,
                                    const Vec3& normal, double distance);

/// The forward–backward reprojection error e (pixels, file comment) of every reference pixel
/// centre, the test both losses use, for callers that need per-pixel visibility in a neighbour
/// without a loss (mvgsr-mask: a reference pixel counts as visible in the neighbour where e is
/// small). Pixels that cannot be reprojected get −1: planar depth ≤ 0 or not finite, behind a
/// camera, outside the neighbour's bilinear domain, or a neighbour depth tap ≤ 0 (nothing rendered
/// there). Returns a reference-size, 1-channel map. `threads`: 0 = all hardware threads; the
/// result does not depend on it. Errors: kInconsistent (a depth map's size disagrees with its
/// camera; neighbour smaller than 2×2).
[[nodiscard]] Result<ImageF> reprojection_error_map(const Camera& reference_camera,
                                                    const ImageF& reference_depth,
                                                    const Camera& neighbour_camera,
                                                    const ImageF& neighbour_depth, int threads = 0);

/// Options of both multi-view losses. The geometric loss reads only max_reprojection_error_px,
/// min_alpha and threads.
struct MultiViewOptions {
  /// Side of the square patch in pixels, odd, 3..63. MVGSR: 11 (PGSR: 7). The patch is the
  /// patch_size² pixel centres at integer offsets around the sample pixel, warped as a whole with
  /// the centre pixel's homography (PGSR).
  int patch_size = 11;
  /// Spacing of the patch's points in pixels, 1..patch_size − 1: the points sit at offsets
  /// −r, −r + s, …, ≤ r (r = patch_size / 2, s the step) on both axes, so the patch keeps its
  /// patch_size footprint with ⌈(2r + 1) / s⌉² points (11, step 2: 36 points at ±1, ±3, ±5
  /// instead of 121). 2 (the default since the thirty-fifth session) is the sparse window that
  /// multi-view stereo uses at this size (ACMM: window 11, step 2); 1 is the paper's dense patch.
  /// A masked reference pixel anywhere in the footprint still excludes the centre, as for the
  /// dense patch. On DTU scan24 it held out the same as dense: clean 27.37 dB both (400×300,
  /// with τ = 0.1) and 26.70 against 26.71 (800×600), GT masks at τ = 0.05 25.37 against 25.38,
  /// and L_mv's NCC took 0.70× as long at 800×600 (README, thirty-fourth session).
  int patch_step = 2;
  /// Most reference pixels used as patch centres per call (PGSR: 102,400; see sample_share).
  /// When more pixels are candidates, this many are drawn uniformly without replacement with the
  /// caller's Rng; ≥ 1.
  std::size_t max_samples = 102400;
  /// The cap as a share of the reference image's pixels too: a call draws at most
  /// min(max_samples, ceil(sample_share · width · height)) centres; 1 leaves max_samples alone.
  /// The default, 102,400 / (800 · 600) = 0.2133, is PGSR's density at its DTU training size
  /// (800×600): 25,600 centres at 400×300, 102,400 (the cap) from 800×600 up. On DTU scan24 at
  /// 400×300 (clean, 30k) it held out 27.46 dB against 27.43 with the 102,400 cap, and L_mv's
  /// NCC fell from 25–29 to 9–12 ms per iteration (README, thirtieth session). (0, 1].
  double sample_share = 102400.0 / (800.0 * 600.0);
  /// Pixels whose forward–backward reprojection error exceeds this (pixels) count as occluded and
  /// are excluded (PGSR: 1). > 0.
  double max_reprojection_error_px = 1.0;
  /// Reference pixels with rendered alpha below this are not used (0..1). 0.5 is the threshold
  /// PGSR's TSDF fusion uses to drop pixels: below it the pixel is mostly background and its
  /// blended plane says little about a surface.
  double min_alpha = 0.5;
  /// Photometric samples with 1 − NCC above this are dropped (0 < value ≤ 2; 2 keeps all, which is
  /// the paper's formula as written). PGSR keeps samples whose per-sample NCC loss is below 0.9;
  /// the default keeps the same bound on our loss 1 − NCC, i.e. NCC ≥ 0.1, so that uncorrelated or
  /// anti-correlated patches (occlusions the reprojection test missed, specular highlights,
  /// unmasked distractors) give no gradient.
  double max_ncc_loss = 0.9;
  /// Photometric samples whose reference or warped neighbour patch has a grey-value variance
  /// (population, 0..1 units²) below this are dropped: NCC is undefined on flat patches and its
  /// gradient grows like 1/σ. Default 1e-4 (σ = 0.01, about 2.5 grey levels of 255). > 0.
  double min_patch_variance = 1e-4;
  /// Worker threads, 0 = all hardware threads. Never changes a bit of the result.
  int threads = 0;
  /// The photometric loss's per-point work (warp, bilinear sampling, patch sums, gradient) in
  /// double instead of float. Float is the trainer's path (twice the lanes per vector; the
  /// homography, the patch statistics after the lane totals and the last step of the gradient
  /// are double either way); double is the reference the float path is tested against, and the
  /// one checked against central differences. The reference path also runs the per-pixel
  /// reprojection test one pixel at a time (the trainer's path: 8 pixels per vector under
  /// AVX-512, in double as well). The geometric loss is double always.
  bool double_precision = false;

  /// Errors: kInvalidArgument naming the field.
  [[nodiscard]] Result<void> validate() const;
};

/// A real view: camera, photo (1 channel grey or 3 channels RGB, 0..1; RGB is converted with
/// 0.299 R + 0.587 G + 0.114 B) and optional ignore mask (1 channel, != 0 = ignored). Non-owning:
/// the referenced objects must outlive the call.
struct MultiViewFrame {
  const Camera& camera;
  const ImageF& image;
  const ImageU8* ignore_mask = nullptr;
};

/// Where the reference pixels went, for diagnostics and tests. Each line partitions the previous.
struct MultiViewCounts {
  /// Reference pixels usable as centres: not ignored, alpha ≥ min_alpha, planar depth > 0, N and D
  /// finite with D > 0 and N ≠ 0, the whole patch inside the reference image and on no ignored
  /// reference pixel.
  std::size_t reference_valid = 0;
  /// Of those, the pixels the draw reprojected (a uniformly drawn set, grown until it holds at
  /// least cap candidates): reference_valid when there are at most cap candidates, usually fewer
  /// otherwise. The next three lines partition the examined pixels.
  std::size_t examined = 0;
  /// The reprojection failed: behind a camera, outside the neighbour's bilinear domain, or a
  /// neighbour depth tap ≤ 0 (nothing rendered there).
  std::size_t unprojectable = 0;
  /// Reprojection error e > max_reprojection_error_px (occluded or wrong geometry).
  std::size_t occluded = 0;
  /// The rest: examined − unprojectable − occluded.
  std::size_t candidates = 0;
  /// min(candidates over all valid pixels, cap) centres, cap = min(max_samples,
  /// ⌈sample_share · pixels⌉): a uniform subset of the examined candidates. They split into the
  /// five counts below.
  std::size_t sampled = 0;
  std::size_t outside = 0;       ///< a warped patch point behind the neighbour or off its image
  std::size_t masked = 0;        ///< a warped patch point reads an ignored neighbour pixel
  std::size_t low_variance = 0;  ///< a patch variance < min_patch_variance
  std::size_t poor_match = 0;    ///< 1 − NCC > max_ncc_loss
  std::size_t used = 0;          ///< samples in the loss
};

/// Result of multiview_photometric_loss().
struct MultiViewLoss {
  /// (1 / used) Σ_used w_i (1 − NCC_i) with w_i = 1 / (1 + e_i): the mean runs over the used
  /// samples only (those passing every test above); 0 when none is used. Range 0..2.
  double value = 0;
  MultiViewCounts counts;
  /// Pixel indices y·width + x of the used centres, ascending.
  std::vector<std::int32_t> used_centres;
  /// d value / d N (the rendered normal) and d value / d D (the rendered distance) at each used
  /// centre, in used_centres' order; zero at every other pixel. Sparse: a full-size map per call
  /// cost more than the draw at 800×600. The weight w_i and the count `used` are held constant
  /// (no gradient), as are the reference planar depth (it only enters through w_i and the tests)
  /// and both photos.
  std::vector<std::array<float, 3>> grad_normal;
  std::vector<float> grad_distance;

  /// Adds weight × the gradients into full maps (normal: 3 channels, distance: 1, the reference
  /// size). Errors: kInconsistent (map shapes, or a centre outside them).
  [[nodiscard]] Result<void> add_gradients(ImageF& grad_normal_map, ImageF& grad_distance_map,
                                           float weight = 1) const;
};

/// MVGSR's multi-view photometric loss L_mv for one (reference, neighbour) pair.
///
/// For each drawn reference centre p: H from p's rendered N and D; the reference grey patch
/// (patch_size², pixel values at integer offsets) and the neighbour grey image sampled bilinearly
/// at H·(patch point centres); NCC = Σ a'b' / sqrt(Σ a'² Σ b'²) of the mean-free patches; the
/// sample contributes w (1 − NCC) with w = 1 / (1 + e) (MVGSR's w_repro, per pixel as in PGSR's
/// weighting; the paper's mean-of-errors reading would weight all samples equally). MVGSR's
/// 1 − NCC is used rather than PGSR's clamp(1 − NCC², 0, 2), which also rewards anti-correlation.
/// Candidates are the reference pixels that pass the reprojection test (as PGSR draws its NCC
/// samples from its geometrically valid pixels); the centres are a uniform subset of cap of them
/// when there are more (cap: MultiViewCounts::sampled), drawn with `rng` without reprojecting
/// every valid pixel; `rng` is not used when there are at most cap valid pixels.
///
/// `reference_render` supplies normal, distance, depth (planar) and alpha at the reference image
/// size; `neighbour_depth` is the neighbour render's planar depth at the neighbour image size.
/// Errors: kInvalidArgument (options), kInconsistent (a size or channel count disagrees with the
/// camera, a map or a mask; reference smaller than the patch; neighbour smaller than 2×2).
[[nodiscard]] Result<MultiViewLoss> multiview_photometric_loss(
    const MultiViewFrame& reference, const splat::ForwardOutput& reference_render,
    const MultiViewFrame& neighbour, const ImageF& neighbour_depth, Rng& rng,
    const MultiViewOptions& options = {});

/// Result of multiview_geometric_loss().
struct GeometricLoss {
  /// (1 / used) Σ_used w_i e_i with w_i = exp(−e_i) held constant (PGSR); 0 when none is used.
  double value = 0;
  /// Reference pixels in the mean: not ignored, alpha ≥ min_alpha, depth > 0, reprojectable and
  /// e ≤ max_reprojection_error_px (every such pixel; no subsampling, as PGSR).
  std::size_t used = 0;
  /// The reprojection error e (pixels) at used pixels, 0 elsewhere; reference size, 1 channel.
  ImageF error;
  /// d value / d(reference planar depth), reference size, 1 channel.
  ImageF grad_reference_depth;
  /// d value / d(neighbour planar depth), neighbour size, 1 channel (through the bilinear taps).
  ImageF grad_neighbour_depth;
};

/// PGSR's multi-view geometric loss for one pair: the forward–backward reprojection error e of
/// every valid reference pixel centre (file comment), weighted by exp(−e) (constant). The
/// neighbour's ignore mask plays no part (its depth is rendered, not observed); `reference_ignore`
/// (optional, != 0 = ignored) removes reference pixels. e is not differentiable at e = 0; the
/// gradient used there is 0.
/// Errors: kInvalidArgument (options), kInconsistent (sizes disagree with the cameras; neighbour
/// smaller than 2×2).
[[nodiscard]] Result<GeometricLoss> multiview_geometric_loss(
    const Camera& reference_camera, const splat::ForwardOutput& reference_render,
    const ImageU8* reference_ignore, const Camera& neighbour_camera, const ImageF& neighbour_depth,
    const MultiViewOptions& options = {});

}  // namespace mvgsr::train
