#pragma once
/// The planar-Gaussian trainer (3DGS optimisation + PGSR's planar terms), one iteration at a time,
/// so that the CLI, the MVGSR pipeline stages and tests drive the same loop.
///
/// Loss per iteration on one training view:
///   L = (1 − λ)·L1 + λ·(1 − SSIM)                          photometric, ignored pixels excluded
///     + w_flat · mean_visible(min scale)                    PGSR flattening (log-scale gradient)
///     + w_normal · mean(edge · (1 − ⟨N̂_render, N̂_depth⟩))   after normal_from_iteration
///     + w_mv · L_mv(view, random neighbour)                 after mv_from_iteration (MVGSR)
///     + w_mv_geo · L_geo(view, same neighbour)              optional (PGSR's geometric term)
/// L_mv and L_geo are train/multiview.h's losses; the neighbour is drawn from the view's neighbour
/// list and rendered with geometry for its planar depth (and back-propagated for L_geo), or, with
/// mv_cached_neighbour_depth (the default), its planar depth taken from its own latest render.
/// With `exposure` on, the photometric terms compare exp(a_v)·I + b_v (one scalar pair per training
/// image, PGSR's exposure compensation) with the photo; a_v, b_v start at 0 and are optimised by
/// Adam; renders of test views use none.
/// N̂_depth is the normal of the back-projected planar depth map (finite differences); it is held
/// constant in the gradient (the rendered normal is pulled towards it), a simplification of PGSR,
/// which differentiates both. Edge weight (1 − |∇I|)² as PGSR (grey image gradient, clamped).

#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/metrics/image_metrics.h"
#include "mvgsr/scene/scene.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/train/init.h"
#include "mvgsr/train/model.h"
#include "mvgsr/train/multiview.h"

namespace mvgsr::train {

/// MVGSR's MV-Prune (REFERENCE.md item 8). C_MV(i) = number of training views in which Gaussian i
/// reaches a blend weight T·α > mv_prune_opacity at some pixel. kReset: Gaussians with
/// C_MV > mv_prune_views get their opacity reset (to 0.01) so that gradients pass them again, and
/// those that do not regain opacity fall to the ordinary opacity culling (the paper's method
/// text). kRetain: only Gaussians with C_MV > mv_prune_views are kept (its implementation section).
enum class MvPrune { kOff, kReset, kRetain };

/// Every schedule number with the 3DGS/PGSR default (REFERENCE.md).
struct TrainOptions {
  int iterations = 30000;
  // Learning rates. Positions: exponential decay, scaled by the scene extent (3DGS).
  double lr_position_init = 1.6e-4;
  double lr_position_final = 1.6e-6;
  double lr_sh_dc = 2.5e-3;
  double lr_sh_rest = 2.5e-3 / 20;
  double lr_opacity = 0.05;
  double lr_scaling = 5e-3;
  double lr_rotation = 1e-3;
  bool exposure = false;
  double lr_exposure = 1e-3;
  /// Adam updates only the Gaussians visible in the iteration's view (3DGS's sparse Adam, gsplat's
  /// visible_adam); each entry's step count then counts its own updates, so bias correction stays
  /// exact. Off (default, PGSR): every Gaussian moves with its momentum every iteration. Measured
  /// on the sample, 3k iterations (scripts/bench_adam.sh): sparse 30.74 dB vs dense 31.21 dB.
  bool sparse_adam = false;
  /// Keeps the Gaussians in Morton order of their means (sorted at the start and after every
  /// densification): a view's frustum then holds whole runs of them, and the rasterizer skips the
  /// colour, the records and the chain rule of every 16-Gaussian batch with none on the image.
  /// Changes only the order (and so the floating-point sums over Gaussians in the densification
  /// and the sampling of split offsets), not the method.
  bool spatial_sort = true;
  /// The rasterizer's tight binning (splat::RenderOptions::tight_bounds): a Gaussian is binned
  /// only over the pixels where its α can reach 1/255. The same bits as without (test "train/
  /// trainer: the tight bounds change no bit of a training"), fewer pairs to walk.
  bool tight_bounds = true;
  int sh_increase_every = 1000;  ///< active SH degree +1 every this many iterations
  int max_sh_degree = 3;
  double lambda_dssim = 0.2;
  /// With a mask, the SSIM windows of the counted pixels next to it would read the masked photo
  /// pixels (a distractor's colour) and pull the render there towards them. When set (default),
  /// the SSIM target takes the render's own values at masked pixels (held constant), so those
  /// windows see no masked content; the gradient at masked pixels stays zero either way. DTU
  /// scan24 r = 1.0, 7k iterations, MVGSR masks: 22.72 dB test PSNR without, 23.89 dB with (seed
  /// 0; seed 1 without: 23.25); the sample at r = 1.0 with GT masks: 29.40 → 29.49 dB.
  bool ssim_fill_masked = true;
  /// With a mask, a view adds to a Gaussian's densification statistics (gradient sums and the
  /// view count they are averaged over) only when the Gaussian's projected centre lies on a
  /// counted pixel. Otherwise every view where the Gaussian sits under a mask adds a zero
  /// gradient to the sum and one to the count, and what masks often cover densifies less than
  /// the same surface in clean training. No effect without masks. Off by default: on DTU scan24
  /// r = 1.0 with GT masks (30k protocol) it densified to 357k Gaussians instead of 254k and
  /// held out 24.61 dB at 7k against 24.94 (23.11 vs 23.55 at 4k): more Gaussians fit the
  /// training views, not the held-out ones (README, DTU scan24).
  bool densify_masked_centres = false;
  double flatten_weight = 100.0;  ///< PGSR's smallest-scale loss weight
  double normal_weight = 0.015;   ///< single-view normal consistency weight
  int normal_from_iteration = 7000;
  double mv_weight = 0.2;            ///< MVGSR's multi-view photometric loss weight (0: off)
  double mv_geometric_weight = 0.0;  ///< PGSR's multi-view geometric loss (PGSR: 0.03; 0: off)
  int mv_from_iteration = 7000;
  /// L_mv takes the neighbour's planar depth (its occlusion test and w_repro) from that view's own
  /// latest render with geometry — its last training iteration, a view list ago at most twice —
  /// instead of rendering the neighbour again in every iteration (PGSR). Saves the neighbour's
  /// forward pass, about a fifth of an iteration after mv_from_iteration. Only without the
  /// geometric term (mv_geometric_weight = 0), which back-propagates through the neighbour's
  /// render, and only after densify_until (before it, densification, the trims, MV-Prune and the
  /// opacity resets change the model between a view's iterations; `mvgsr run`'s 30k schedule
  /// starts L_mv at 7,000, after densifying to 3,500). A neighbour with no depth yet is rendered
  /// (and kept), and so is one that never renders with geometry in its own iterations (no
  /// neighbours of its own and the normal term off). On by default since the twenty-fourth session:
  /// on DTU scan24 r = 1.0 with GT masks (30k, `mvgsr run`'s final-training options) the loop took
  /// 1,861 s instead of 2,244 (−17 %) and held out 25.28 dB against 25.42 (the run-to-run spread
  /// there is about 0.5 dB); at 15k 19.76 vs 19.79 dB (README, Performance).
  bool mv_cached_neighbour_depth = true;
  MultiViewOptions mv;  ///< patch size, samples, thresholds (threads: taken from `threads`)
  MvPrune mv_prune = MvPrune::kReset;  // measured: scripts/bench_prune.sh (README)
  double mv_prune_opacity = 0.5;       ///< δ_opacity
  int mv_prune_views = 8;              ///< δ_prune
  /// MV-Prune at iterations from + k·every up to densify_until (between the opacity resets).
  int mv_prune_from = 1500;
  int mv_prune_every = 3000;
  /// PGSR's multi-view observation trim: every `observe_prune_every` iterations while densifying,
  /// the Gaussians seen (blending into a pixel with transmittance > observe_transmittance in
  /// front) in fewer than `observe_prune_views` training views are removed: what only one view
  /// sees is a floater or a baked-in distractor (REFERENCE.md, PGSR). 0: off, the default: on
  /// clean DTU scan24 (400×300, 30k schedule) the trim cost 2.1–2.8 dB of held-out PSNR at 6k–7k
  /// iterations (it removes the background that one training view and the held-out views see);
  /// `mvgsr run`'s final training sets 2 (PipelineOptions::mvgsr_defaults).
  int observe_prune_views = 0;
  int observe_prune_every = 1000;
  /// The trim runs at iterations below this (0: `densify_until`, PGSR's, the default). Later than
  /// densify_until it keeps removing what too few views see after densifying has stopped (a
  /// floater that one view's unmasked distractor pixels feed); L_mv's cached depths are dropped
  /// after such a trim, as after the weight prune.
  int observe_prune_until = 0;
  double observe_transmittance = 0.5;
  /// The iteration the observation trim stops before (observe_prune_until, else densify_until).
  [[nodiscard]] int observe_prune_end() const {
    return observe_prune_until > 0 ? observe_prune_until : densify_until;
  }
  /// A one-time prune by contribution after densifying (LightGaussian's idea, with the largest
  /// blend weight as the score): at iteration `weight_prune_at` (0: off; skipped when it falls in
  /// the final stretch of the run), every Gaussian whose largest blend weight T·α at any pixel of
  /// any training view stays below `weight_prune_min` is removed. Such a Gaussian changes no
  /// training pixel by more than that fraction; the iterations after it train the rest at a lower
  /// cost. On by default since the thirty-second session: on DTU scan24 at 400×300, 30k, it
  /// removed 43 % (clean) and 46 % (r = 1.0, GT masks) of the Gaussians at 7,000, held out
  /// 27.37 dB against 27.42 clean and 25.38 against 25.37 masked, and made the later
  /// iterations 0.67–0.73× as long (README, DTU scan24).
  int weight_prune_at = 7000;
  double weight_prune_min = 0.05;
  /// Whether the weight prune runs in this training: on and not in the final stretch.
  [[nodiscard]] bool weight_prune_applies() const;
  /// The per-view counts of MV-Prune, the observation trim and the weight prune skip each view's
  /// ignored pixels (splat::RenderOptions::statistic_ignore): a Gaussian seen in a view only
  /// behind its mask, where no loss supervises it, counts as unseen there, as the masks keep
  /// those pixels out of the losses and the densification statistics. Off: every pixel counts
  /// (before the thirty-seventh session). Changes nothing for views without a mask. On DTU
  /// scan24 at 400×300, r = 1.0, 30k: GT masks 25.37 → 25.47 dB held out, MVGSR masks (`mvgsr
  /// run`) 24.06 → 24.42; inside the objects −0.1 dB each (one run each, docs/results/pipeline.md).
  bool counts_skip_masked = true;
  /// Length of the final stretch, the last min(1000, iterations / 5) iterations: no opacity
  /// reset, MV-Prune or weight prune there.
  [[nodiscard]] int final_stretch() const { return std::min(1000, iterations / 5); }
  // Densification, as 3DGS: in the iterations it with densify_from < it < densify_until, every
  // densify_every.
  int densify_from = 500;
  /// 3,500, not PGSR's 15,000 (the 7k schedule's figure; REFERENCE.md): on DTU scan24 at 400×300,
  /// 30k iterations, densifying through 15,000 with its opacity resets every 3,000 keeps growing
  /// Gaussians that fit the training views but not the held-out ones. Stopping at 3,500 gave
  /// +1.5 dB held out on the clean photos and +1.9 dB with the MVGSR masks (README: DTU scan24,
  /// Pipeline).
  int densify_until = 3500;
  int densify_every = 100;
  int opacity_reset_every = 3000;
  DensifyOptions densify;
  Eigen::Vector3f background = Eigen::Vector3f::Zero();
  std::uint64_t seed = 0;
  int threads = 0;
  [[nodiscard]] Result<void> validate() const;
};

/// Whether iteration `iteration` (1-based) ends with 3DGS's periodic opacity reset: every
/// opacity_reset_every iterations while densifying, never in the final stretch of the run (a reset
/// there would leave the saved model nearly transparent).
[[nodiscard]] bool resets_opacity_at(const TrainOptions& options, int iteration);

/// One training image with its optional ignore mask (255 = pixel gives no gradient) and its
/// multi-view neighbours (indices into the trainer's view list; empty: no multi-view terms).
struct TrainView {
  Camera camera;
  ImageF image;
  std::optional<ImageU8> ignore_mask;
  std::vector<std::size_t> neighbors;
};

/// PGSR's single-view normal consistency on a forward pass with geometry maps: `weight` · the
/// mean, over pixels with a valid planar depth at themselves and their 4 neighbours and outside
/// the view's ignore mask, of edge · (1 − ⟨N̂, N̂_d⟩), where N̂ is the rendered normal normalised,
/// N̂_d the normal of the back-projected depth's central differences (facing the camera, held
/// constant) and edge = (1 − mean grey gradient)² clamped. Writes ∂/∂(rendered normal map) into
/// `grad_normal` (zero elsewhere). Rows run on `threads`; the result does not depend on them.
[[nodiscard]] double normal_consistency(const splat::ForwardOutput& forward, const TrainView& view,
                                        double weight, ImageF& grad_normal, int threads = 1);

/// Losses and counters of one iteration.
struct IterationStats {
  int iteration = 0;  ///< 1-based, after the step
  double loss = 0, l1 = 0, ssim = 0, flatten = 0, normal = 0, psnr = 0;
  double mv = 0, mv_geometric = 0;  ///< weighted terms (0 when inactive)
  std::size_t mv_samples = 0;       ///< samples used by L_mv
  std::optional<std::size_t> neighbor;
  std::size_t gaussians = 0;
  std::size_t view = 0;
  double forward_ms = 0, backward_ms = 0, step_ms = 0, mv_ms = 0;
  /// Of mv_ms: the neighbour's render, the photometric (NCC) term, the geometric term.
  double mv_render_ms = 0, mv_photometric_ms = 0, mv_geometric_ms = 0;
  std::optional<DensifyReport> densified;
  /// MV-Prune ran: Gaussians whose count passed δ_prune, and those reset (kReset) or removed
  /// (kRetain).
  struct MvPruneReport {
    std::size_t above = 0, reset = 0, removed = 0;
  };
  std::optional<MvPruneReport> mv_pruned;
  /// The observation trim ran: Gaussians removed (seen in fewer than observe_prune_views views).
  std::optional<std::size_t> observe_pruned;
  /// The weight prune ran: Gaussians removed (largest blend weight below weight_prune_min).
  std::optional<std::size_t> weight_pruned;
};

class Trainer {
 public:
  /// `extent`: 3DGS's cameras_extent (normalised camera radius); scales position LRs and the
  /// densification size tests.
  static Result<Trainer> create(std::vector<TrainView> views, GaussianSet initial, double extent,
                                const TrainOptions& options);
  Trainer(Trainer&&) noexcept;
  Trainer& operator=(Trainer&&) noexcept;
  ~Trainer();

  /// Runs one iteration (the next view of a seeded per-epoch permutation).
  [[nodiscard]] Result<IterationStats> step();

  /// What step() differentiates, without the update: the loss of the next iteration's terms on
  /// training view `view` (at the current SH degree) for the parameters `model` and the per-view
  /// exposures `exposure` (2 per view: a, b; read only with TrainOptions::exposure), and its
  /// gradient. Nothing of the optimisation changes (no statistics, caches or steps): a handle for
  /// finite-difference checks of the whole loss. Errors: kInvalidArgument for a view out of range
  /// or an exposure of the wrong size; the rasterizer's for a model it cannot render.
  struct LossGradient {
    IterationStats stats;  ///< the loss and its terms
    splat::GaussianGradients model;
    std::vector<float> exposure;  ///< 2 per view; zero but for `view`'s pair
  };
  [[nodiscard]] Result<LossGradient> evaluate(std::size_t view, const GaussianSet& model,
                                              std::span<const float> exposure);
  [[nodiscard]] int iteration() const { return iteration_; }
  [[nodiscard]] const TrainState& state() const { return state_; }
  [[nodiscard]] const GaussianSet& model() const { return state_.params; }
  [[nodiscard]] int active_sh_degree() const { return active_sh_; }
  /// Per training view (a, b) of exp(a)·I + b; all zero unless `exposure` is on.
  [[nodiscard]] std::span<const float> exposure() const { return exposure_; }
  /// MV-Prune's count C_MV of every Gaussian of the current model (renders every training view).
  [[nodiscard]] Result<std::vector<std::uint32_t>> multiview_contribution() {
    return multiview_contribution(active_sh_);
  }

  /// Checkpoint: the whole optimisation state (parameters, Adam moments, statistics, iteration).
  /// Randomness is derived from (seed, iteration), so no RNG state needs saving and a resumed run
  /// continues bit-identically.
  [[nodiscard]] Result<void> save_checkpoint(const std::filesystem::path& path) const;
  [[nodiscard]] Result<void> load_checkpoint(const std::filesystem::path& path);

 private:
  Trainer() = default;
  /// C_MV per Gaussian over all training views (forward renders of the current model).
  [[nodiscard]] Result<std::vector<std::uint32_t>> multiview_contribution(int sh_degree);
  /// Per Gaussian: the training views that see it (splat::count_observing_views).
  [[nodiscard]] Result<std::vector<std::uint32_t>> observation_counts(int sh_degree);
  [[nodiscard]] Result<std::vector<float>> largest_weights(int sh_degree);
  [[nodiscard]] splat::RenderOptions count_options(int sh_degree) const;
  [[nodiscard]] std::vector<Camera> view_cameras() const;
  /// Per training view its ignore mask (null: none) for the per-view counts; empty when
  /// TrainOptions::counts_skip_masked is off.
  [[nodiscard]] std::vector<const ImageU8*> count_masks() const;
  /// Renders a neighbour of `view` and adds the multi-view terms to the loss and map gradients.
  void keep_depth(std::size_t view, const ImageF& depth);  ///< into depth_cache_
  /// Depth caches are written only with `keep_depths` (step(), not evaluate()).
  [[nodiscard]] Result<void> multiview_terms(const TrainView& view, const splat::RenderOptions& ro,
                                             IterationStats& st, bool& nb_backward,
                                             bool keep_depths);
  /// The forward pass of view `vi` for st.iteration's terms, the loss into `st`, the gradient
  /// into grads_ (+ exposure_grad_); `nb_backward`: the neighbour's render was back-propagated;
  /// `n_visible`: the Gaussians the view sees.
  [[nodiscard]] Result<void> loss_and_gradient(std::size_t vi, IterationStats& st,
                                               bool& nb_backward, bool keep_depths,
                                               std::size_t& n_visible);
  std::vector<TrainView> views_;
  TrainState state_;
  TrainOptions options_;
  double extent_ = 1;
  int iteration_ = 0;
  int active_sh_ = 0;
  std::unique_ptr<splat::Rasterizer> raster_;
  std::unique_ptr<splat::Rasterizer> raster_nb_;  ///< the neighbour's render (multi-view terms)
  splat::ForwardOutput fwd_;
  splat::ForwardOutput fwd_nb_;
  /// Per view: its planar depth from its latest render with geometry (mv_cached_neighbour_depth;
  /// empty until then). Checkpointed, so that a resumed run is the uninterrupted one.
  std::vector<ImageF> depth_cache_;
  std::vector<std::uint8_t> touched_;  ///< sparse Adam with the neighbour's backward
  splat::MapGradients map_grads_nb_;
  splat::GaussianGradients grads_nb_;
  splat::MapGradients map_grads_;
  splat::GaussianGradients grads_;
  // Per-iteration buffers reused across steps (no allocation once warm).
  SsimLoss ssim_;
  ImageF l1_grad_;
  std::vector<ImageU8> valid_masks_;  ///< complement of each view's ignore mask (for PSNR)
  std::vector<float> sh_lr_columns_;
  std::vector<float> exposure_;  ///< 2 per view: a, b
  AdamState exposure_adam_;
  std::vector<float> exposure_grad_;
  ImageF exposed_;      ///< exp(a)·rgb + b of the current view
  ImageF ssim_target_;  ///< the photo with the render at masked pixels (ssim_fill_masked)
};

}  // namespace mvgsr::train
