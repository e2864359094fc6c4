#pragma once
/// MVGSR's distractor masks (paper §"Distractor Detection", REFERENCE.md steps 2–6) as pure
/// functions of in-memory maps, so they are testable without files; `mvgsr-mask` (mask_tool.h)
/// feeds them from a run dir.
///
/// Mask_mv (multiview_mask). For a reference view r rendered from the coarse model (normal N,
/// distance D, planar depth Z, alpha; splat/rasterizer.h) and features F_r of its *real* photo,
/// each reference pixel centre p with alpha ≥ min_alpha and a valid plane (D > 0, N ≠ 0, Z > 0) is
/// mapped into every neighbour n by the plane-induced homography p_n = H_nr(N, D) p
/// (train::plane_homography). Where p is visible in n (visibility below), the features F*_n of the
/// *rendered* neighbour (so n's own distractors do not mislead) are sampled bilinearly at p_n and
/// compared with F_r(p): similarity |cos| (the paper's Eq. "dist"; signed cos as an option) below
/// δ_near flags p in n. p is a distractor when at least min_votes neighbours in which it is
/// visible flag it. Pixels with alpha < min_alpha or no valid plane (background, holes of the
/// coarse model) have nothing to map and are never in Mask_mv; the refinement below may still
/// grow a component into them. Feature samples are taken at coordinates clamped to the feature
/// map's cell-centre domain (nearest extrapolation in the half-cell border band), so border pixels
/// are not lost to the feature stride.
///
/// Visibility of p in n: kReprojection (default) = the forward–backward reprojection error through
/// n's rendered planar depth (train::reprojection_error_map, PGSR's check and MVGSR's E_repro) is
/// at most max_reprojection_error_px; kDepth = p's point, moved into n, lies inside n's image and
/// its camera z is within max_relative_depth_error × the depth n renders at the nearest pixel.
///
/// Mask_sam (refine_mask). Per 8-connected component of Mask_mv of at least min_component_px
/// pixels: `positive_points` positive points drawn uniformly inside the component (from its
/// 1-px-eroded interior when that is not empty), `negative_points` drawn outside in the ring
/// around it (not on any Mask_mv pixel), and the region of interest = the component's box grown by
/// half its larger side (≥ 8 px); a refinement that reaches the ROI's border (the seed was a small
/// part of its distractor) is redone with the margin doubled (max_roi_expansions times at most).
/// The paper's vote ("the segmentation results being considered valid if the top 10 votes exceeded
/// 2"), read as: one prompt per positive point (that point, all negative points, the component as
/// prior), each prompt's best-scored candidate kept; the top_k candidates by score vote per pixel
/// and pixels with at least min_votes votes (> 2) form the refined component. Only its connected
/// parts that overlap the Mask_mv component are kept. A refinement that is empty, or larger than
/// max_growth × the component (a cut that leaked into the background), is rejected and the Mask_mv
/// component is kept as it is. Components below min_component_px are dropped from Mask_sam
/// (isolated specks of feature noise).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/features/features.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/tools/prompt_segmenter.h"

namespace mvgsr::tools {

enum class Visibility {
  kReprojection,  ///< forward–backward reprojection error ≤ max_reprojection_error_px
  kDepth,         ///< relative depth difference ≤ max_relative_depth_error
};

/// Options of multiview_mask().
struct MaskMvOptions {
  /// δ_near: similarity below this flags a pixel in a neighbour; in (0, 1]. Paper: 0.5 (its
  /// ablation: 0.3 and 0.8 are worse).
  double near_threshold = 0.5;
  /// true: similarity = |cos| as the paper's Eq. "dist" writes it; false: the signed cosine, so
  /// anti-correlated features (cos < 0) also count as dissimilar.
  bool absolute_cosine = true;
  /// Visible neighbours that must flag a pixel, ≥ 1. Paper: 2.
  int min_votes = 2;
  /// Reference pixels with rendered alpha below this are skipped (never distractors); [0, 1].
  /// 0.5 as PGSR's fusion: below it the pixel is mostly background.
  double min_alpha = 0.5;
  Visibility visibility = Visibility::kReprojection;
  /// kReprojection: largest forward–backward error (pixels) of a visible pixel; > 0. PGSR's loss
  /// uses 1 px; a coarse (7k-iteration) model's depth is noisier, hence 2.
  double max_reprojection_error_px = 2.0;
  /// kDepth: largest |z − z_n| / z_n of a visible pixel; > 0.
  double max_relative_depth_error = 0.03;
  /// Evaluate the centre pixel of every stride × stride block and give the whole block its
  /// decision (nearest upsampling); 1 = every pixel (the default, full resolution). ≥ 1.
  int stride = 1;
  /// Worker threads, 0 = all hardware threads. Never changes the result.
  int threads = 0;
  /// Errors: kInvalidArgument naming the field.
  [[nodiscard]] Result<void> validate() const;
};

/// The reference view. Non-owning: the referenced objects must outlive the call.
struct MaskReference {
  const Camera& camera;
  const features::FeatureMap& features;  ///< of the real photo I_r
  const splat::ForwardOutput& render;    ///< coarse render of r with geometry (N, D, Z, alpha)
};

/// One neighbour view. Non-owning.
struct MaskNeighbour {
  const Camera& camera;
  const features::FeatureMap& features;  ///< of the rendered neighbour I*_n
  const ImageF& depth;                   ///< n's rendered planar depth (camera z), n's image size
};

/// Result of multiview_mask(); all images have the reference size, 1 channel.
struct MaskMvResult {
  ImageU8 mask;                ///< Mask_mv, 255 = distractor
  ImageU8 votes;               ///< visible neighbours that flag the pixel
  ImageU8 visible;             ///< neighbours in which the pixel is visible
  ImageU8 surface_mask;        ///< 255 where evaluated (alpha ≥ min_alpha, valid plane)
  std::size_t evaluated = 0;   ///< pixels evaluated (block centres when stride > 1)
  std::size_t surface = 0;     ///< of those, alpha ≥ min_alpha with a valid plane
  std::size_t distractor = 0;  ///< of those, distractors (before upsampling)
  /// (surface pixel, neighbour) pairs: mapped inside the neighbour, visible there, flagged.
  std::size_t inside_pairs = 0, visible_pairs = 0, flagged_pairs = 0;
  /// Mean similarity over the visible pairs (0 when none).
  double mean_similarity = 0;
};

/// Mask_mv of one reference view (file comment). Feature maps must have equal channel counts.
/// With no neighbour the mask is empty. Errors: kInvalidArgument (options, a feature map with no
/// cells or another channel count), kInconsistent (a map size disagrees with its camera).
[[nodiscard]] Result<MaskMvResult> multiview_mask(const MaskReference& reference,
                                                  std::span<const MaskNeighbour> neighbours,
                                                  const MaskMvOptions& options = {});

/// Options of empty_space_mask().
struct EmptySpaceOptions {
  bool enabled = true;
  /// Render alpha below this counts as empty space; in (0, 1].
  double max_alpha = 0.5;
  /// Largest per-channel |photo − render| (render = background there) above this flags; in (0, 1).
  double min_residual = 0.15;
  /// Flagged regions (after a 3×3 opening) smaller than this are dropped; ≥ 1.
  int min_component_px = 64;
  [[nodiscard]] Result<void> validate() const;
};

/// Mask_empty: content of a photo where the coarse model, fitted to every training view, renders
/// empty space (alpha < max_alpha) and its render (the background colour) does not explain the
/// photo. Other views saw through these rays, so what the photo shows there is not part of the
/// static scene. Mask_mv cannot see these pixels: they have no rendered surface to map into the
/// neighbours. An extension of the paper's masks, for distractors in front of empty background.
/// Sizes must match (photo RGB, render RGB + alpha). Errors: kInvalidArgument.
[[nodiscard]] Result<ImageU8> empty_space_mask(const ImageF& photo, const ImageF& render_rgb,
                                               const ImageF& render_alpha,
                                               const EmptySpaceOptions& options = {});

/// Options of render_veto_mask().
struct RenderVetoOptions {
  bool enabled = true;
  /// A pixel whose largest per-channel |photo − render| is at most this is explained by the
  /// coarse render; in (0, 1).
  double max_explained = 0.05;
  /// Diameter of the elliptic closing of the unexplained pixels (fills thin gaps inside a
  /// distractor whose colour locally matches the scene); odd, ≥ 1 (1: none).
  int close_px = 7;
  /// The render the photo is compared with shows only the coarse model's multi-view supported
  /// Gaussians: those whose largest blend weight T·α exceeds `support_weight` in at least
  /// `min_views` training views (multiview_supported()). A distractor the coarse model baked in
  /// is carried by Gaussians that only its own view sees, so it is not "explained"; the static
  /// scene is. 1: the whole model. ≥ 1.
  int min_views = 2;
  /// In (0, 1).
  double support_weight = 0.02;
  [[nodiscard]] Result<void> validate() const;
};

/// The Gaussians of `model` whose largest blend weight T·α exceeds `options.support_weight` in
/// at least `options.min_views` of `cameras` (splat::count_contributing_views), in model order:
/// the part of a coarse model that more than one view agrees on. With min_views = 1 the whole
/// model. Errors: invalid options, or a rendering error.
[[nodiscard]] Result<GaussianSet> multiview_supported(splat::Rasterizer& rasterizer,
                                                      const GaussianSet& model,
                                                      std::span<const Camera> cameras,
                                                      const RenderVetoOptions& options,
                                                      int threads);

/// The render veto's keep-set: 255 where the coarse render does *not* explain the photo (largest
/// channel residual > max_explained, then closed). Mask_sam keeps a pixel only inside this set or
/// inside Mask_mv, which removes the static surroundings a prompted cut leaks into (on DTU scan24
/// the white table) while the cut's true growth, over distractor colours the coarse model never
/// learnt, stays. An extension of the paper's masks. With enabled = false every pixel is kept.
/// Sizes must match (both RGB). Errors: kInvalidArgument.
[[nodiscard]] Result<ImageU8> render_veto_mask(const ImageF& photo, const ImageF& render_rgb,
                                               const RenderVetoOptions& options = {});

/// Options of residual_mask().
struct ResidualMaskOptions {
  bool enabled = true;
  /// A pixel is unexplained when its largest per-channel |photo − render| exceeds this; in (0, 1).
  double min_residual = 0.2;
  /// Diameter of the elliptic opening that removes thin residuals (edges, slight misalignment)
  /// before the components are formed; odd, ≥ 1 (1: none).
  int open_px = 5;
  /// Smallest component kept, as a fraction of the image area; in [0, 1). 0.02: on DTU scan24 all
  /// false-positive components (static table edges few views see) are smaller, and nearly all
  /// distractor pixels lie in larger ones (README); 0.005 kept 9 false regions at r = 1.0.
  double min_area = 0.02;
  /// SH degree of the supported render Mask_res compares with, 0..3 (capped at the model's). 0,
  /// the default: a coarse model fitted to every training view paints many distractors onto the
  /// static surfaces through its view-dependent colour (higher SH bands), so the full render
  /// "explains" them; its view-independent colour does not. On DTU scan24 at r = 1.0 the degree-0
  /// render raises Mask_sam recall from 0.969 to 0.98 (README).
  int sh_degree = 0;
  /// With a lowered sh_degree (and the full-SH render passed to residual_mask()): a pixel is not
  /// unexplained where the full-SH render explains the photo (largest channel difference ≤
  /// min_residual) and the photo departs from the lowered render only as view-dependent colour
  /// does: darker in every channel by more than 0.02 (Gaussians whose higher bands hide them in
  /// this view, such as another view's baked-in distractor or a floater: this photo shows empty
  /// space there, the evidence that removes them) or brighter by a near-grey offset (channel
  /// spread < 0.1: a specular highlight). On DTU scan24 the mask stage's Mask_res false-positive
  /// pixels fall from 11,585 to 1,900 at r = 0.3 and from 12,790 to 5,652 at r = 1.0 (README).
  bool view_dependent_exempt = true;
  /// The "darker in every channel" half of that exemption (false: only the grey highlight half).
  /// The photo agreement below covers its static cases (another view's baked-in distractor that
  /// this photo shows as the scene) by evidence rather than by the sign of the difference.
  /// Off, on DTU scan24 at r = 1.0 with the agreement at 1 view, Mask_sam's missed pixels fall
  /// from 23,961 to 19,914 (the largest missed region from 6,485 to 2,581 px) for 9 more false
  /// positives, but those sit on the far table edge (view-dependent: dark from near views, white
  /// from far ones, which the full-SH render explains) and the final training lost 0.9 dB held
  /// out at 19k (README), so it stays on.
  bool view_dependent_darker = true;
  /// With a photo-agreement count passed to residual_mask() (photo_agreement()): a pixel is not
  /// unexplained where at least this many neighbours' *photos* show its colour at the point the
  /// coarse model's depth puts it. A distractor is in one photo only; what the photos agree on is
  /// the static scene, and a residual there is the coarse model's error (on DTU scan24 a haze that
  /// extends the white table over the dark surroundings), where the final training needs the
  /// supervision most. 0: no exemption. ≥ 0. 1, the default: on DTU scan24 at r = 0.3 the
  /// masks' false positives at the far table edge beside held-out view 47 go (Mask_sam's false
  /// positives 15,439 → 14,305 px, misses 2,439 → 2,597) and the 30k final training holds out
  /// 26.97 dB instead of 25.10 (README); 2 removed only a fifth of them.
  int agreement_views = 1;
  /// Largest per-channel |difference| of two photos that still agree; in (0, 1).
  double agreement_max_difference = 0.1;
  [[nodiscard]] Result<void> validate() const;
};

/// One neighbour of photo_agreement(). Non-owning.
struct PhotoNeighbour {
  const Camera& camera;
  const ImageF& photo;  ///< RGB, the neighbour's image size
};

/// For each reference pixel with a rendered depth (camera z > 0, finite), the number of
/// neighbours whose photo shows the reference photo's colour at that point: the pixel centre
/// lifted with `depth`, moved into the neighbour, projected (in front of it, inside its image),
/// and the smallest largest-per-channel |difference| over the 3×3 pixels around the projection
/// at most `max_difference` (the slack absorbs a pixel of misregistration). No visibility test:
/// a point that is occluded in a neighbour, or that the depth puts in the wrong place, shows
/// another colour there, so the count errs low. 1 channel, the reference size; 0 without depth.
/// Errors: kInconsistent (a map of another size or channel count), kInvalidArgument
/// (max_difference outside (0, 1)).
[[nodiscard]] Result<ImageU8> photo_agreement(const Camera& camera, const ImageF& photo,
                                              const ImageF& depth,
                                              std::span<const PhotoNeighbour> neighbours,
                                              double max_difference, int threads = 0);

/// Mask_res: the large connected regions (8-connected, after the opening) where the photo differs
/// strongly from a render of the coarse model's multi-view supported Gaussians
/// (multiview_supported(); pass that render). A distractor the coarse model baked in over the
/// dark surroundings has no Mask_mv seed (no rendered surface for the features to disagree on),
/// and the supported render does not show it; the static scene is shown, so only large strong
/// residuals remain. Merged into Mask_sam. An extension of the paper's masks: on DTU scan24 at
/// r = 1.0 it raises Mask_sam IoU from 0.888 to 0.948, at r = 0.3 from 0.916 to 0.936. With a
/// 0.5 % area floor its false positives (static table edges few views see) cost 1.5 dB of 7k
/// test PSNR at r = 0.3; the 2 % floor drops them (README). With enabled = false the mask is empty.
/// `full_rgb`: the same Gaussians rendered at their full SH degree, when `supported_rgb` is at a
/// lowered one (ResidualMaskOptions::view_dependent_exempt; null: no exemption).
/// `agreement`: photo_agreement() of the view (1 channel, the photo's size; null: no
/// exemption); pixels with at least options.agreement_views are exempt before the opening.
/// Sizes must match (all RGB). Errors: kInvalidArgument.
[[nodiscard]] Result<ImageU8> residual_mask(const ImageF& photo, const ImageF& supported_rgb,
                                            const ResidualMaskOptions& options = {},
                                            const ImageF* full_rgb = nullptr,
                                            const ImageU8* agreement = nullptr);

/// Sets the holes of `mask` (1 channel): 4-connected regions of unset pixels that do not touch
/// the image border and cover at most `max_area` × the image area (in [0, 1]; 0: none). A hole
/// inside a distractor's mask is almost always distractor that the cut or the thresholds missed,
/// and each one left open lets the distractor into training. Returns the pixels set.
std::size_t fill_holes(ImageU8& mask, double max_area);

/// `mask` (1 channel) dilated by a disk of radius `radius_px` (0: unchanged).
[[nodiscard]] ImageU8 dilate_mask(ImageU8 mask, int radius_px);

/// Clears the pixels of `mask` outside `keep` and outside `mask_mv` (all one size, 1 channel);
/// returns how many were cleared.
std::size_t apply_render_veto(ImageU8& mask, const ImageU8& mask_mv, const ImageU8& keep);

/// Options of refine_mask().
struct RefineOptions {
  int positive_points = 20;  ///< per component, ≥ 1 (paper: 20)
  int negative_points = 1;   ///< per component, ≥ 0 (paper: 1)
  int top_k = 10;            ///< best-scored prompt results that vote, 1..255 (paper: 10)
  int min_votes = 3;         ///< votes a pixel needs, 1..top_k (paper: "exceeded 2")
  /// Components smaller than this (pixels) are dropped from Mask_sam; ≥ 1.
  int min_component_px = 16;
  /// A refined component larger than this × its Mask_mv area is rejected; ≥ 1. Measured on the
  /// synthetic sample at r = 1.0: 4 → 0.727 Mask_sam IoU, 10 → 0.753, 30 → 0.753.
  double max_growth = 10.0;
  /// A cut that touches its ROI's border (not the image's) is redone with the margin doubled, at
  /// most this many times; ≥ 0.
  int max_roi_expansions = 2;
  std::uint64_t seed = 0;  ///< point sampling; the view's index is mixed in by the caller
  [[nodiscard]] Result<void> validate() const;
};

/// Result of refine_mask().
struct RefineResult {
  ImageU8 mask;                ///< Mask_sam, 255 = distractor
  std::size_t components = 0;  ///< components of Mask_mv
  std::size_t refined = 0;     ///< replaced by their refinement
  std::size_t kept = 0;        ///< refinement rejected, Mask_mv component kept
  std::size_t dropped = 0;     ///< below min_component_px
  std::size_t expanded = 0;    ///< components whose ROI was grown at least once
};

/// Mask_sam from Mask_mv and the real photo (file comment). Errors: kInvalidArgument (options,
/// sizes), the segmenter's errors.
[[nodiscard]] Result<RefineResult> refine_mask(const ImageF& photo, const ImageU8& mask_mv,
                                               PromptSegmenter& segmenter,
                                               const RefineOptions& options = {});

/// One view's parts of Mask_sam (all one size, 1 channel). Non-owning.
struct MaskParts {
  const ImageU8& mv;     ///< Mask_mv
  const ImageU8& res;    ///< Mask_res (all zero when off)
  const ImageU8& empty;  ///< Mask_empty (all zero when off)
  /// The render veto's keep-set (render_veto_mask); null: no veto.
  const ImageU8* veto_keep = nullptr;
};

/// How compose_mask_sam() refines.
struct ComposeOptions {
  bool refine = true;  ///< false: no cut (Mask_sam = Mask_mv ∪ Mask_res ∪ Mask_empty)
  /// Mask_res ∪ Mask_empty is cut too, as a seed of its own, and its cut joins Mask_sam; the veto
  /// protects both seeds (MaskToolOptions::refine_residual).
  bool refine_residual = false;
  RefineOptions refine_options;
};

struct ComposedMask {
  ImageU8 sam;     ///< Mask_sam before the hole filling
  ImageU8 vetoed;  ///< what the veto removed (255), empty without a veto or a cut
  std::size_t components = 0, refined = 0, vetoed_pixels = 0;
};

/// Mask_sam of one view: the cut of Mask_mv (with refine_residual ∪ the cut of Mask_res ∪
/// Mask_empty), less the growth the render veto removes outside the seeds, ∪ Mask_res ∪
/// Mask_empty. Errors: refine_mask()'s.
[[nodiscard]] Result<ComposedMask> compose_mask_sam(const ImageF& photo, const MaskParts& parts,
                                                    PromptSegmenter& segmenter,
                                                    const ComposeOptions& options);

/// Pixel counts of a predicted mask against a ground-truth mask (non-zero = set).
struct MaskScore {
  std::size_t predicted = 0, truth = 0, intersection = 0, union_size = 0;
  /// Missed truth pixels farther than kMissRimPx from every predicted pixel: whole regions the
  /// mask never reached, not a rim it drew too tight (a training leaks those as floaters).
  std::size_t missed_far = 0;
  /// Pixels of the largest 8-connected region of missed truth pixels (pooled: the largest of any
  /// view).
  std::size_t largest_miss = 0;
  static constexpr double kMissRimPx = 3.0;
  /// |P ∩ G| / |P|; none when nothing is predicted.
  [[nodiscard]] std::optional<double> precision() const;
  /// |P ∩ G| / |G|; none when the truth is empty.
  [[nodiscard]] std::optional<double> recall() const;
  /// |P ∩ G| / |P ∪ G|; none when both are empty.
  [[nodiscard]] std::optional<double> iou() const;
  MaskScore& operator+=(const MaskScore& o);
};
/// Masks of different sizes are a bug (checked).
[[nodiscard]] MaskScore score_mask(const ImageU8& predicted, const ImageU8& truth);

/// The photo with Mask_mv outlined in yellow and Mask_sam in magenta (outline width grows with
/// the image: 1 px up to 400 px on the short side), and the pixels the render veto removed from
/// the refinement (`vetoed`; empty: none) tinted cyan. Masks of another size are a bug (checked).
[[nodiscard]] ImageF mask_overlay(const ImageF& photo, const ImageU8& mask_mv,
                                  const ImageU8& mask_sam, const ImageU8& vetoed = {});

}  // namespace mvgsr::tools
