#include "mvgsr/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numeric>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/core/random.h"
#include "mvgsr/metrics/image_metrics.h"

namespace mvgsr::train {

Result<void> TrainOptions::validate() const {
  if (iterations < 1) return fail(ErrorCode::kInvalidArgument, "iterations must be >= 1");
  if (max_sh_degree < 0 || max_sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument, "max SH degree must be 0..3");
  if (!(lambda_dssim >= 0 && lambda_dssim <= 1))
    return fail(ErrorCode::kInvalidArgument, "lambda-dssim must be in [0, 1]");
  if (densify_every < 1 || sh_increase_every < 1 || mv_prune_every < 1 || observe_prune_every < 1 ||
      opacity_reset_every < 1)
    return fail(ErrorCode::kInvalidArgument, "intervals must be >= 1");
  if (observe_prune_views < 0)
    return fail(ErrorCode::kInvalidArgument, "observation trim views must be >= 0 (0: off)");
  if (observe_prune_until < 0)
    return fail(ErrorCode::kInvalidArgument,
                "observation trim end must be >= 0 (0: the end of densification)");
  if (weight_prune_at < 0)
    return fail(ErrorCode::kInvalidArgument, "weight prune iteration must be >= 0 (0: off)");
  if (!(weight_prune_min >= 0 && weight_prune_min < 1))
    return fail(ErrorCode::kInvalidArgument, "weight prune threshold must be in [0, 1)");
  if (!(observe_transmittance > 0 && observe_transmittance < 1))
    return fail(ErrorCode::kInvalidArgument, "observation trim transmittance must be in (0, 1)");
  for (double lr : {lr_position_init, lr_position_final, lr_sh_dc, lr_sh_rest, lr_opacity,
                    lr_scaling, lr_rotation, lr_exposure})
    if (!(lr >= 0)) return fail(ErrorCode::kInvalidArgument, "learning rates must be >= 0");
  // The position schedule is log-linear: a zero end would freeze the positions for the whole run.
  if (lr_position_init > 0 && !(lr_position_final > 0))
    return fail(ErrorCode::kInvalidArgument,
                "the final position learning rate must be > 0 (the decay is log-linear; 0 for "
                "both freezes the positions)");
  return ok();
}

Trainer::Trainer(Trainer&&) noexcept = default;
Trainer& Trainer::operator=(Trainer&&) noexcept = default;
Trainer::~Trainer() = default;

Result<Trainer> Trainer::create(std::vector<TrainView> views, GaussianSet initial, double extent,
                                const TrainOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  if (views.empty()) return fail(ErrorCode::kInvalidArgument, "no training views");
  if (initial.size() == 0) return fail(ErrorCode::kInvalidArgument, "no initial Gaussians");
  if (initial.sh_degree < options.max_sh_degree)
    return fail(ErrorCode::kInvalidArgument, "the model stores SH degree " +
                                                 std::to_string(initial.sh_degree) + " < max " +
                                                 std::to_string(options.max_sh_degree));
  for (std::size_t k = 0; k < views.size(); ++k) {
    const TrainView& v = views[k];
    const auto which = [&] {
      return "training view " + std::to_string(k) + " of " + std::to_string(views.size()) + ": ";
    };
    const auto size = [](int w, int h) { return std::to_string(w) + "x" + std::to_string(h); };
    if (v.image.width() != v.camera.intrinsics.width ||
        v.image.height() != v.camera.intrinsics.height || v.image.channels() != 3)
      return fail(ErrorCode::kInconsistent,
                  which() + "the image (" + size(v.image.width(), v.image.height()) + ", " +
                      std::to_string(v.image.channels()) +
                      " channels) does not match its camera (" +
                      size(v.camera.intrinsics.width, v.camera.intrinsics.height) + ", RGB)");
    if (v.ignore_mask &&
        (v.ignore_mask->width() != v.image.width() || v.ignore_mask->height() != v.image.height()))
      return fail(ErrorCode::kInconsistent,
                  which() + "the mask (" + size(v.ignore_mask->width(), v.ignore_mask->height()) +
                      ") does not match its image (" + size(v.image.width(), v.image.height()) +
                      ")");
    for (std::size_t nb : v.neighbors)
      if (nb >= views.size() || nb == k)
        return fail(ErrorCode::kInconsistent,
                    which() + "neighbour index " + std::to_string(nb) + " is out of range");
  }
  MVGSR_TRY_VOID(options.mv.validate());
  Trainer t;
  t.views_ = std::move(views);
  t.state_ = make_train_state(std::move(initial));
  if (options.spatial_sort) sort_spatially(t.state_, options.threads);
  t.options_ = options;
  t.extent_ = extent;
  t.raster_ = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  t.raster_nb_ = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  t.ssim_ = SsimLoss(options.threads);
  t.valid_masks_.resize(t.views_.size());
  t.depth_cache_.resize(t.views_.size());
  for (std::size_t i = 0; i < t.views_.size(); ++i) {
    const auto& m = t.views_[i].ignore_mask;
    if (!m) continue;
    t.valid_masks_[i] = ImageU8(m->width(), m->height(), 1);
    for (std::size_t p = 0; p < m->pixel_count(); ++p)
      t.valid_masks_[i].data()[p] = m->data()[p] ? 0 : 255;
  }
  const int K = t.state_.params.coeffs();
  // SH: one Adam call at the larger rate, the columns scaled to each band's own rate.
  const double sh_lr = std::max(options.lr_sh_dc, options.lr_sh_rest);
  t.sh_lr_columns_.assign(static_cast<std::size_t>(K) * 3,
                          sh_lr > 0 ? static_cast<float>(options.lr_sh_rest / sh_lr) : 0.f);
  for (int c = 0; c < 3; ++c)
    t.sh_lr_columns_[static_cast<std::size_t>(c)] =
        sh_lr > 0 ? static_cast<float>(options.lr_sh_dc / sh_lr) : 0.f;
  t.exposure_.assign(2 * t.views_.size(), 0.f);
  t.exposure_adam_.resize(t.views_.size(), 2);  // (a, b) per view
  t.exposure_grad_.assign(t.exposure_.size(), 0.f);
  return t;
}

namespace {

/// The last min(1000, iterations / 5) iterations: no opacity reset and no MV-Prune there (the
/// saved model would be left nearly transparent, or without time to regain what they remove).
bool in_final_stretch(const TrainOptions& o, int it) {
  return it + o.final_stretch() > o.iterations;
}

}  // namespace

bool TrainOptions::weight_prune_applies() const {
  return weight_prune_at > 0 && !in_final_stretch(*this, weight_prune_at);
}

namespace {

/// View order: a fresh seeded permutation per epoch, a pure function of (seed, iteration).
std::size_t view_for_iteration(std::uint64_t seed, int iteration, std::size_t n) {
  const auto epoch = static_cast<std::uint64_t>(iteration) / n;
  std::vector<std::size_t> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  Rng rng = Rng::for_item(seed ^ 0x5EEDull, epoch);
  for (std::size_t i = n; i > 1; --i)
    std::swap(perm[i - 1],
              perm[static_cast<std::size_t>(rng.uniform_int(0, static_cast<std::int64_t>(i) - 1))]);
  return perm[static_cast<std::size_t>(iteration) % n];
}

}  // namespace

// The value sums per row, added in row order; the gradient is per pixel (its unscaled form kept
// in double, so that the scaled one rounds once).
double normal_consistency(const splat::ForwardOutput& f, const TrainView& v, double weight,
                          ImageF& grad_normal, int threads) {
  const int w = f.depth.width(), h = f.depth.height();
  const auto& K = v.camera.intrinsics;
  grad_normal = ImageF(w, h, 3);
  const auto point = [&](int x, int y) {
    const double z = f.depth.at(x, y);
    return Vec3(z * (x + 0.5 - K.cx) / K.fx, z * (y + 0.5 - K.cy) / K.fy, z);
  };
  const auto grey = [&](int x, int y) {
    return 0.299 * v.image.at(x, y, 0) + 0.587 * v.image.at(x, y, 1) + 0.114 * v.image.at(x, y, 2);
  };
  // Pass 1 writes each used pixel's unscaled direction into the map (a pixel's entries belong to
  // its row); pass 2 scales the whole map by weight / count once the count is known. A separate
  // double direction map plus a used flag per pixel cost more than this at 800×600.
  std::vector<double> row_sum(static_cast<std::size_t>(h), 0.0);
  std::vector<std::size_t> row_count(static_cast<std::size_t>(h), 0);
  parallel_for(std::max(0, h - 2), threads, [&](std::int64_t yi) {
    const int y = static_cast<int>(yi) + 1;
    double sum = 0;
    std::size_t count = 0;
    for (int x = 1; x + 1 < w; ++x) {
      if (v.ignore_mask && v.ignore_mask->at(x, y)) continue;
      if (f.depth.at(x - 1, y) <= 0 || f.depth.at(x + 1, y) <= 0 || f.depth.at(x, y - 1) <= 0 ||
          f.depth.at(x, y + 1) <= 0 || f.depth.at(x, y) <= 0)
        continue;
      Vec3 nd = (point(x + 1, y) - point(x - 1, y)).cross(point(x, y + 1) - point(x, y - 1));
      if (nd.norm() < 1e-12) continue;
      nd.normalize();
      if (nd.dot(point(x, y)) > 0) nd = -nd;  // face the camera like the rendered normals
      const Vec3 N(f.normal.at(x, y, 0), f.normal.at(x, y, 1), f.normal.at(x, y, 2));
      const double len = N.norm();
      if (len < 1e-8) continue;
      const double g = 0.5 * (std::abs(grey(x + 1, y) - grey(x - 1, y)) +
                              std::abs(grey(x, y + 1) - grey(x, y - 1)));
      const double e = std::clamp(1.0 - g, 0.0, 1.0);
      const double edge = e * e;
      const Vec3 n_hat = N / len;
      const double c = n_hat.dot(nd);
      sum += edge * (1 - c);
      ++count;
      // d(1 - n̂·nd)/dN = -(nd - c n̂) / |N|
      const Vec3 dir = -(nd - c * n_hat) / len * edge;
      for (int k = 0; k < 3; ++k) grad_normal.at(x, y, k) = static_cast<float>(dir[k]);
    }
    row_sum[static_cast<std::size_t>(y)] = sum;
    row_count[static_cast<std::size_t>(y)] = count;
  });
  const std::size_t count = std::accumulate(row_count.begin(), row_count.end(), std::size_t{0});
  if (count == 0) return 0;
  const double sum = std::accumulate(row_sum.begin(), row_sum.end(), 0.0);
  const auto scale = static_cast<float>(weight / static_cast<double>(count));
  parallel_for(
      h, threads,
      [&](std::int64_t y) {
        for (float& g : grad_normal.row(static_cast<int>(y))) g *= scale;
      },
      8);
  return weight * sum / static_cast<double>(count);
}

namespace {
/// Whether training views keep their planar depth for L_mv (TrainOptions::
/// mv_cached_neighbour_depth) at iteration `it` (counted from 1).
bool caches_neighbour_depth(const TrainOptions& o, int it) {
  return o.mv_cached_neighbour_depth && o.mv_geometric_weight == 0 && it > o.densify_until;
}
/// The geometric terms of `view`'s training iteration `it` (counted from 1): the normal term, and
/// the multi-view terms when the view has neighbours. Either needs the render's geometry maps.
struct GeometryTerms {
  bool normal = false;
  bool mv = false;
  [[nodiscard]] bool any() const { return normal || mv; }
};
GeometryTerms geometry_terms(const TrainOptions& o, const TrainView& view, int it) {
  return {.normal = o.normal_weight > 0 && it > o.normal_from_iteration,
          .mv = (o.mv_weight > 0 || o.mv_geometric_weight > 0) && it > o.mv_from_iteration &&
                !view.neighbors.empty()};
}
/// Per-Gaussian loops run in fixed chunks on the threads; sums are kept per chunk and added in
/// chunk order, so nothing depends on the thread count.
constexpr std::size_t kChunk = 8192;
template <class Fn>
void for_chunks(std::size_t n, int threads, Fn&& fn) {
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  parallel_for(static_cast<std::int64_t>(chunks), threads, [&](std::int64_t c) {
    const std::size_t begin = static_cast<std::size_t>(c) * kChunk;
    fn(static_cast<std::size_t>(c), begin, std::min(n, begin + kChunk));
  });
}
}  // namespace

Result<void> Trainer::loss_and_gradient(std::size_t vi, IterationStats& st, bool& nb_backward,
                                        bool keep_depths, std::size_t& n_visible) {
  using Clock = std::chrono::steady_clock;
  const auto& o = options_;
  const int it = st.iteration;
  const TrainView& view = views_[vi];
  const GeometryTerms terms = geometry_terms(o, view, it);
  const bool normal_term = terms.normal, mv_term = terms.mv, geometry = terms.any();

  const auto t0 = Clock::now();
  splat::RenderOptions ro;
  ro.background = o.background;
  ro.sh_degree = active_sh_;
  ro.threads = o.threads;
  ro.geometry = geometry;
  ro.tight_bounds = o.tight_bounds;
  ro.max_weights = false;  // the per-view counts render on their own (count_options)
  // mean2d_abs feeds only the densification statistics (Trainer::step).
  ro.abs_gradients = it < o.densify_until;
  MVGSR_TRY_VOID(raster_->forward(state_.params, view.camera, ro, fwd_));
  // Depths are cached only once densification has ended: before it, densification, the trims,
  // MV-Prune and the opacity resets change the model between a view's iterations.
  if (keep_depths && caches_neighbour_depth(o, it) && geometry) keep_depth(vi, fwd_.depth);
  const auto t1 = Clock::now();

  // Photometric loss and its gradient with respect to the rendered RGB (after the exposure).
  const ImageU8* ignore = view.ignore_mask ? &*view.ignore_mask : nullptr;
  const float ea = o.exposure ? std::exp(exposure_[2 * vi]) : 1.f;
  const float eb = o.exposure ? exposure_[2 * vi + 1] : 0.f;
  if (o.exposure) {
    if (exposed_.width() != fwd_.rgb.width() || exposed_.height() != fwd_.rgb.height())
      exposed_ = ImageF(fwd_.rgb.width(), fwd_.rgb.height(), 3);
    const auto src = fwd_.rgb.data();
    auto dst = exposed_.data();
    for (std::size_t i = 0; i < src.size(); ++i) dst[i] = ea * src[i] + eb;
  }
  const ImageF& pred = o.exposure ? exposed_ : fwd_.rgb;
  st.l1 = l1_with_grad(pred, view.image, ignore, &l1_grad_, o.threads);
  const ImageF* ssim_target = &view.image;
  if (ignore && o.ssim_fill_masked) {
    if (ssim_target_.width() != pred.width() || ssim_target_.height() != pred.height())
      ssim_target_ = ImageF(pred.width(), pred.height(), 3);
    const auto m = ignore->data();
    const auto src = view.image.data(), r = pred.data();
    auto dst = ssim_target_.data();
    for (std::size_t p = 0; p < m.size(); ++p)
      for (std::size_t c = 0; c < 3; ++c) dst[3 * p + c] = m[p] ? r[3 * p + c] : src[3 * p + c];
    ssim_target = &ssim_target_;
  }
  const SsimLossResult& ss = ssim_.compute(pred, *ssim_target, ignore);
  st.ssim = ss.value;
  if (map_grads_.rgb.width() != fwd_.rgb.width() || map_grads_.rgb.height() != fwd_.rgb.height())
    map_grads_.rgb = ImageF(fwd_.rgb.width(), fwd_.rgb.height(), 3);
  map_grads_.normal = ImageF();
  {
    auto g = map_grads_.rgb.data();
    const auto a = l1_grad_.data();
    const auto b = ss.grad.data();
    const float wl1 = static_cast<float>(1 - o.lambda_dssim),
                wss = static_cast<float>(o.lambda_dssim);
    for_chunks(g.size(), o.threads, [&](std::size_t, std::size_t begin, std::size_t end) {
      for (std::size_t i = begin; i < end; ++i) g[i] = wl1 * a[i] - wss * b[i];
    });
    if (o.exposure) {
      // ∂L/∂a = Σ g·e^a·I, ∂L/∂b = Σ g; the render receives g·e^a.
      const auto rgb = fwd_.rgb.data();
      double ga = 0, gb = 0;
      for (std::size_t i = 0; i < g.size(); ++i) {
        ga += static_cast<double>(g[i]) * ea * rgb[i];
        gb += g[i];
        g[i] *= ea;
      }
      std::fill(exposure_grad_.begin(), exposure_grad_.end(), 0.f);
      exposure_grad_[2 * vi] = static_cast<float>(ga);
      exposure_grad_[2 * vi + 1] = static_cast<float>(gb);
    }
  }
  st.loss = (1 - o.lambda_dssim) * st.l1 + o.lambda_dssim * (1 - st.ssim);
  map_grads_.distance = ImageF();
  map_grads_.depth = ImageF();
  if (normal_term) {
    st.normal = normal_consistency(fwd_, view, o.normal_weight, map_grads_.normal, o.threads);
    st.loss += st.normal;
  }
  nb_backward = false;
  if (mv_term) {
    const auto tm = Clock::now();
    MVGSR_TRY_VOID(multiview_terms(view, ro, st, nb_backward, keep_depths));
    st.mv_ms = std::chrono::duration<double, std::milli>(Clock::now() - tm).count();
  }
  st.psnr = psnr(pred, view.image, ignore ? &valid_masks_[vi] : nullptr, o.threads);

  MVGSR_TRY_VOID(raster_->backward(map_grads_, grads_));
  if (nb_backward) {
    // L_geo's gradient through the neighbour's depth: parameters only (the densification
    // statistics stay those of the view being trained, as in PGSR).
    MVGSR_TRY_VOID(raster_nb_->backward(map_grads_nb_, grads_nb_));
    const auto add = [&](std::vector<float>& a, const std::vector<float>& b) {
      for_chunks(a.size(), o.threads, [&](std::size_t, std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) a[i] += b[i];
      });
    };
    add(grads_.means, grads_nb_.means), add(grads_.log_scales, grads_nb_.log_scales),
        add(grads_.quats, grads_nb_.quats), add(grads_.opacity_logits, grads_nb_.opacity_logits);
  }

  const auto& g = state_.params;
  const std::size_t n = g.size();
  const std::size_t chunks = (n + kChunk - 1) / kChunk;
  std::vector<std::size_t> visible_in(chunks, 0);
  for_chunks(n, o.threads, [&](std::size_t c, std::size_t begin, std::size_t end) {
    std::size_t count = 0;
    for (std::size_t i = begin; i < end; ++i) count += fwd_.visible[i] != 0;
    visible_in[c] = count;
  });
  n_visible = std::accumulate(visible_in.begin(), visible_in.end(), std::size_t{0});
  // Flattening: the mean over visible Gaussians of the smallest scale (gradient on its
  // log-scale).
  if (o.flatten_weight > 0 && n_visible > 0) {
    const float k_flat = static_cast<float>(o.flatten_weight / static_cast<double>(n_visible));
    std::vector<double> flat_in(chunks, 0.0);
    for_chunks(n, o.threads, [&](std::size_t c, std::size_t begin, std::size_t end) {
      double flat = 0;
      for (std::size_t i = begin; i < end; ++i) {
        if (!fwd_.visible[i]) continue;
        std::size_t a = 3 * i;
        for (std::size_t b = 3 * i + 1; b < 3 * i + 3; ++b)
          if (g.log_scales[b] < g.log_scales[a]) a = b;
        const float sc = std::exp(g.log_scales[a]);
        flat += sc;
        grads_.log_scales[a] += k_flat * sc;
      }
      flat_in[c] = flat;
    });
    const double flat = std::accumulate(flat_in.begin(), flat_in.end(), 0.0);
    st.flatten = o.flatten_weight * flat / static_cast<double>(n_visible);
    st.loss += st.flatten;
  }
  const auto t2 = Clock::now();
  st.forward_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  st.backward_ms = std::chrono::duration<double, std::milli>(t2 - t1).count();
  return {};
}

Result<IterationStats> Trainer::step() {
  using Clock = std::chrono::steady_clock;
  const auto& o = options_;
  IterationStats st;
  const int it = iteration_ + 1;  // 3DGS counts from 1
  st.iteration = it;
  if (it % o.sh_increase_every == 0) active_sh_ = std::min(active_sh_ + 1, o.max_sh_degree);
  const std::size_t vi = view_for_iteration(o.seed, iteration_, views_.size());
  st.view = vi;
  const TrainView& view = views_[vi];
  const ImageU8* ignore = view.ignore_mask ? &*view.ignore_mask : nullptr;
  bool nb_backward = false;
  std::size_t n_visible = 0;
  MVGSR_TRY_VOID(loss_and_gradient(vi, st, nb_backward, /*keep_depths=*/true, n_visible));
  const auto t2 = Clock::now();

  auto& g = state_.params;
  const std::size_t n = g.size();
  // Densification statistics in 3DGS's NDC units (sqrt of the sum of squares, not std::hypot:
  // the values are far from overflow and hypot's care costs ~20 ns per call, 15+ ms per
  // iteration at 400k Gaussians).
  const float half_w = 0.5f * static_cast<float>(fwd_.rgb.width()),
              half_h = 0.5f * static_cast<float>(fwd_.rgb.height());
  // TrainOptions::densify_masked_centres: is Gaussian i's projected centre on a masked pixel?
  const bool mask_centres = ignore != nullptr && o.densify_masked_centres;
  const auto centre_masked = [&](std::size_t i) {
    const Vec3 q =
        view.camera.project(Vec3(g.means[3 * i], g.means[3 * i + 1], g.means[3 * i + 2]));
    const double u = std::floor(q.x()), v = std::floor(q.y());
    return q.z() > 0 && u >= 0 && v >= 0 && u < ignore->width() && v < ignore->height() &&
           ignore->at(static_cast<int>(u), static_cast<int>(v)) != 0;
  };
  // Only densification reads them (and resets them after each step): none after densify_until.
  if (it < o.densify_until)
    for_chunks(n, o.threads, [&](std::size_t, std::size_t begin, std::size_t end) {
      const auto norm2 = [](float a, float b) { return std::sqrt(a * a + b * b); };
      for (std::size_t i = begin; i < end; ++i) {
        if (!fwd_.visible[i]) continue;
        state_.max_radius[i] = std::max(state_.max_radius[i], fwd_.radius[i]);
        if (mask_centres && centre_masked(i)) continue;
        state_.grad_accum[i] +=
            norm2(grads_.mean2d[2 * i] * half_w, grads_.mean2d[2 * i + 1] * half_h);
        state_.abs_grad_accum[i] +=
            norm2(grads_.mean2d_abs[2 * i] * half_w, grads_.mean2d_abs[2 * i + 1] * half_h);
        state_.denom[i] += 1;
      }
    });

  // Adam steps with the per-group learning rates.
  const float lr_pos = static_cast<float>(exponential_lr(
      iteration_, o.lr_position_init * extent_, o.lr_position_final * extent_, o.iterations));
  // Sparse Adam: the Gaussians with a gradient this step (the view's visible ones, plus the
  // neighbour's when the geometric term back-propagated through its render).
  if (nb_backward && o.sparse_adam) {
    touched_.assign(fwd_.visible.begin(), fwd_.visible.end());
    for (std::size_t i = 0; i < touched_.size(); ++i) touched_[i] |= fwd_nb_.visible[i];
  }
  const std::span<const std::uint8_t> touched = !o.sparse_adam ? std::span<const std::uint8_t>()
                                                : nb_backward
                                                    ? std::span<const std::uint8_t>(touched_)
                                                    : std::span<const std::uint8_t>(fwd_.visible);
  adam_step(g.means, grads_.means, state_.means, lr_pos, {}, touched, 3, {}, o.threads);
  adam_step(g.log_scales, grads_.log_scales, state_.log_scales, static_cast<float>(o.lr_scaling),
            {}, touched, 3, {}, o.threads);
  adam_step(g.quats, grads_.quats, state_.quats, static_cast<float>(o.lr_rotation), {}, touched, 4,
            {}, o.threads);
  adam_step(g.opacity_logits, grads_.opacity_logits, state_.opacity,
            static_cast<float>(o.lr_opacity), {}, touched, 1, {}, o.threads);
  // Only the active SH bands: the higher ones have had a zero gradient since the start (the
  // degree only rises), so their step would change nothing.
  adam_step(g.sh, grads_.sh, state_.sh, static_cast<float>(std::max(o.lr_sh_dc, o.lr_sh_rest)), {},
            touched, g.coeffs() * 3, sh_lr_columns_, o.threads,
            3 * (active_sh_ + 1) * (active_sh_ + 1));
  if (o.exposure) {
    // Only this view's pair has a gradient; the others must not move (Adam's momentum would).
    std::vector<std::uint8_t> this_view(views_.size(), 0);
    this_view[vi] = 1;
    adam_step(exposure_, exposure_grad_, exposure_adam_, static_cast<float>(o.lr_exposure), {},
              this_view, 2);
  }

  // Adaptive density control.
  if (it < o.densify_until) {
    if (it > o.densify_from && it % o.densify_every == 0) {
      Rng rng = Rng::for_item(o.seed ^ 0xDE45ull, static_cast<std::uint64_t>(it));
      st.densified = densify_and_prune(state_, o.densify, extent_, it > o.opacity_reset_every, rng,
                                       o.spatial_sort, o.threads);
    }
  }
  // The observation trim runs before a reset of the same iteration (after it every Gaussian
  // would be nearly transparent, hence seen wherever it lands).
  if (o.observe_prune_views > 0 && it < o.observe_prune_end() && it % o.observe_prune_every == 0) {
    const auto counts = MVGSR_TRY(observation_counts(active_sh_));
    std::vector<std::uint8_t> keep(counts.size());
    std::size_t kept = 0;
    for (std::size_t i = 0; i < counts.size(); ++i) {
      keep[i] = counts[i] >= static_cast<std::uint32_t>(o.observe_prune_views);
      kept += keep[i];
    }
    if (kept > 0 && kept < counts.size()) {  // never empty the model
      keep_only(state_, keep);
      // L_mv's cached depths (kept after densifying) show the untrimmed model.
      if (it >= o.densify_until)
        for (ImageF& d : depth_cache_) d = ImageF();
    }
    st.observe_pruned = kept > 0 ? counts.size() - kept : 0;
  }
  if (it < o.densify_until && resets_opacity_at(o, it)) reset_opacity(state_);
  if (o.mv_prune != MvPrune::kOff && !in_final_stretch(o, it) && it >= o.mv_prune_from &&
      it <= o.densify_until && (it - o.mv_prune_from) % o.mv_prune_every == 0) {
    const auto counts = MVGSR_TRY(multiview_contribution(active_sh_));
    IterationStats::MvPruneReport rep;
    std::vector<std::uint8_t> above(counts.size());
    for (std::size_t i = 0; i < counts.size(); ++i) {
      above[i] = counts[i] > static_cast<std::uint32_t>(o.mv_prune_views);
      rep.above += above[i];
    }
    if (o.mv_prune == MvPrune::kReset) {
      reset_opacity(state_, 0.01f, above);
      rep.reset = rep.above;
    } else if (rep.above > 0) {  // never empty the model
      keep_only(state_, above);
      rep.removed = counts.size() - rep.above;
    }
    st.mv_pruned = rep;
  }
  if (it == o.weight_prune_at && o.weight_prune_applies()) {
    const auto largest = MVGSR_TRY(largest_weights(active_sh_));
    std::vector<std::uint8_t> keep(largest.size());
    std::size_t kept = 0;
    for (std::size_t i = 0; i < largest.size(); ++i) {
      keep[i] = largest[i] >= static_cast<float>(o.weight_prune_min);
      kept += keep[i];
    }
    if (kept > 0 && kept < largest.size()) {  // never empty the model
      keep_only(state_, keep);
      for (ImageF& d : depth_cache_) d = ImageF();  // L_mv's cached depths show the old model
    }
    st.weight_pruned = kept > 0 ? largest.size() - kept : 0;
  }
  const auto t3 = Clock::now();
  iteration_ = it;
  st.gaussians = state_.size();
  st.step_ms = std::chrono::duration<double, std::milli>(t3 - t2).count();
  return st;
}

Result<Trainer::LossGradient> Trainer::evaluate(std::size_t view, const GaussianSet& model,
                                                std::span<const float> exposure) {
  if (view >= views_.size())
    return fail(ErrorCode::kInvalidArgument,
                "evaluate: view " + std::to_string(view) + " of " + std::to_string(views_.size()));
  if (options_.exposure && exposure.size() != exposure_.size())
    return fail(ErrorCode::kInvalidArgument, "evaluate: " + std::to_string(exposure.size()) +
                                                 " exposure values for " +
                                                 std::to_string(views_.size()) + " views (2 each)");
  // The trainer's own buffers serve the evaluation: swap the parameters in, and back on every
  // path out.
  GaussianSet params = model;
  std::vector<float> expo =
      options_.exposure ? std::vector<float>(exposure.begin(), exposure.end()) : exposure_;
  std::swap(state_.params, params);
  std::swap(exposure_, expo);
  LossGradient out;
  out.stats.iteration = iteration_ + 1;
  out.stats.view = view;
  bool nb_backward = false;
  std::size_t n_visible = 0;
  auto done = loss_and_gradient(view, out.stats, nb_backward, /*keep_depths=*/false, n_visible);
  std::swap(state_.params, params);
  std::swap(exposure_, expo);
  if (!done) return fail(done.error());
  out.stats.gaussians = model.size();
  out.model = grads_;
  out.exposure = options_.exposure ? exposure_grad_ : std::vector<float>(exposure_.size(), 0.f);
  return out;
}

bool resets_opacity_at(const TrainOptions& o, int it) {
  return it < o.densify_until && it % o.opacity_reset_every == 0 && !in_final_stretch(o, it);
}

Result<std::vector<std::uint32_t>> Trainer::multiview_contribution(int sh_degree) {
  return splat::count_contributing_views(
      *raster_nb_, state_.params, view_cameras(), count_options(sh_degree),
      static_cast<float>(options_.mv_prune_opacity), fwd_nb_, count_masks());
}

Result<std::vector<std::uint32_t>> Trainer::observation_counts(int sh_degree) {
  return splat::count_observing_views(
      *raster_nb_, state_.params, view_cameras(), count_options(sh_degree),
      static_cast<float>(options_.observe_transmittance), fwd_nb_, count_masks());
}

Result<std::vector<float>> Trainer::largest_weights(int sh_degree) {
  return splat::largest_blend_weights(*raster_nb_, state_.params, view_cameras(),
                                      count_options(sh_degree), fwd_nb_, count_masks());
}

std::vector<const ImageU8*> Trainer::count_masks() const {
  std::vector<const ImageU8*> masks;
  if (!options_.counts_skip_masked) return masks;
  masks.reserve(views_.size());
  for (const TrainView& v : views_) masks.push_back(v.ignore_mask ? &*v.ignore_mask : nullptr);
  return masks;
}

splat::RenderOptions Trainer::count_options(int sh_degree) const {
  splat::RenderOptions ro;
  ro.background = options_.background;
  ro.sh_degree = sh_degree;
  ro.threads = options_.threads;
  ro.tight_bounds = options_.tight_bounds;
  return ro;
}

std::vector<Camera> Trainer::view_cameras() const {
  std::vector<Camera> cameras;
  cameras.reserve(views_.size());
  for (const TrainView& v : views_) cameras.push_back(v.camera);
  return cameras;
}

void Trainer::keep_depth(std::size_t view, const ImageF& depth) {
  ImageF& d = depth_cache_[view];
  if (d.width() != depth.width() || d.height() != depth.height() || d.channels() != 1)
    d = ImageF(depth.width(), depth.height(), 1);
  std::copy(depth.data().begin(), depth.data().end(), d.data().begin());
}

Result<void> Trainer::multiview_terms(const TrainView& view, const splat::RenderOptions& ro,
                                      IterationStats& st, bool& nb_backward, bool keep_depths) {
  const auto& o = options_;
  Rng pick = Rng::for_item(o.seed ^ 0x4E16ull, static_cast<std::uint64_t>(st.iteration));
  const std::size_t ni = view.neighbors[static_cast<std::size_t>(
      pick.uniform_int(0, static_cast<std::int64_t>(view.neighbors.size()) - 1))];
  st.neighbor = ni;
  const TrainView& nb = views_[ni];
  // Only the neighbour's planar depth (and visibility) is used, and only a depth gradient flows
  // back through it: render it at SH degree 0, which changes its colours and nothing else (test
  // "the SH degree changes colour only") and skips the SH evaluation and its backward.
  splat::RenderOptions nro = ro;
  nro.sh_degree = 0;
  nro.abs_gradients = false;  // the densification statistics are the trained view's
  using Clock = std::chrono::steady_clock;
  const auto ms_since = [](Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
  };
  auto tm = Clock::now();
  // The neighbour's entry is fresh only when the neighbour renders with geometry in its own
  // iterations: otherwise it would be written once and then frozen, so it is rendered here.
  const int it = st.iteration;
  const bool refreshed = geometry_terms(o, views_[ni], it).any();
  const bool keeps_depth = caches_neighbour_depth(o, it);
  const bool cached = keeps_depth && refreshed && !depth_cache_[ni].empty();
  if (!cached) {
    MVGSR_TRY_VOID(raster_nb_->forward(state_.params, nb.camera, nro, fwd_nb_));
    if (keep_depths && keeps_depth && refreshed) keep_depth(ni, fwd_nb_.depth);
  }
  const ImageF& nb_depth = cached ? depth_cache_[ni] : fwd_nb_.depth;
  st.mv_render_ms = ms_since(tm);
  MultiViewOptions mo = o.mv;
  mo.threads = o.threads;
  const ImageU8* ref_mask = view.ignore_mask ? &*view.ignore_mask : nullptr;
  const ImageU8* nb_mask = nb.ignore_mask ? &*nb.ignore_mask : nullptr;
  const auto ensure = [&](ImageF& img, int channels) {
    if (img.empty()) img = ImageF(fwd_.rgb.width(), fwd_.rgb.height(), channels);
  };
  if (o.mv_weight > 0) {
    tm = Clock::now();
    Rng rng = Rng::for_item(o.seed ^ 0x3B5Full, static_cast<std::uint64_t>(st.iteration));
    const MultiViewLoss mv =
        MVGSR_TRY(multiview_photometric_loss({view.camera, view.image, ref_mask}, fwd_,
                                             {nb.camera, nb.image, nb_mask}, nb_depth, rng, mo));
    st.mv = o.mv_weight * mv.value;
    st.mv_samples = mv.counts.used;
    st.loss += st.mv;
    ensure(map_grads_.normal, 3);
    ensure(map_grads_.distance, 1);
    MVGSR_TRY_VOID(
        mv.add_gradients(map_grads_.normal, map_grads_.distance, static_cast<float>(o.mv_weight)));
    st.mv_photometric_ms = ms_since(tm);
  }
  if (o.mv_geometric_weight > 0) {
    tm = Clock::now();
    const GeometricLoss geo =
        MVGSR_TRY(multiview_geometric_loss(view.camera, fwd_, ref_mask, nb.camera, nb_depth, mo));
    st.mv_geometric = o.mv_geometric_weight * geo.value;
    st.loss += st.mv_geometric;
    ensure(map_grads_.depth, 1);
    const float w = static_cast<float>(o.mv_geometric_weight);
    auto gz = map_grads_.depth.data();
    const auto rz = geo.grad_reference_depth.data();
    for (std::size_t i = 0; i < gz.size(); ++i) gz[i] += w * rz[i];
    map_grads_nb_ = splat::MapGradients();
    map_grads_nb_.depth = geo.grad_neighbour_depth;
    for (float& x : map_grads_nb_.depth.data()) x *= w;
    nb_backward = geo.used > 0;
    st.mv_geometric_ms = ms_since(tm);
  }
  return ok();
}

namespace {
/// Version 3 appends the depth cache; version 2 (no cache) still loads, with an empty one.
constexpr char kMagic[8] = {'M', 'V', 'G', 'S', 'R', 'C', 'K', '3'};
constexpr char kMagicV2[8] = {'M', 'V', 'G', 'S', 'R', 'C', 'K', '2'};

template <typename T>
void put_vec(std::vector<std::uint8_t>& out, std::span<const T> v) {
  const std::uint64_t n = v.size();
  const auto* p = reinterpret_cast<const std::uint8_t*>(&n);
  out.insert(out.end(), p, p + 8);
  const auto* q = reinterpret_cast<const std::uint8_t*>(v.data());
  out.insert(out.end(), q, q + n * sizeof(T));
}

template <typename T>
bool get_vec(std::span<const std::uint8_t>& in, std::vector<T>& v) {
  if (in.size() < 8) return false;
  std::uint64_t n;
  std::memcpy(&n, in.data(), 8);
  in = in.subspan(8);
  if (in.size() / sizeof(T) < n) return false;
  v.resize(n);
  std::memcpy(v.data(), in.data(), n * sizeof(T));
  in = in.subspan(n * sizeof(T));
  return true;
}

template <typename F>
void for_each_array(TrainState& s, F&& f) {
  f(s.params.means), f(s.params.log_scales), f(s.params.quats), f(s.params.opacity_logits),
      f(s.params.sh);
  for (AdamState* a : {&s.means, &s.log_scales, &s.quats, &s.opacity, &s.sh})
    f(a->m), f(a->v), f(a->steps);
  f(s.grad_accum), f(s.abs_grad_accum), f(s.max_radius), f(s.denom);
}
/// One step count per item. Checkpoints written before that held one per entry (all entries of
/// an item equal): they load as one per item. False when the counts fit neither layout.
bool per_item_steps(AdamState& a, std::size_t stride) {
  if (a.m.size() % stride != 0 || a.v.size() != a.m.size()) return false;
  const std::size_t items = a.m.size() / stride;
  if (a.steps.size() == items) return true;
  if (a.steps.size() != a.m.size()) return false;
  std::vector<std::uint32_t> per_item(items);
  for (std::size_t i = 0; i < items; ++i) {
    per_item[i] = a.steps[i * stride];
    for (std::size_t k = 1; k < stride; ++k)
      if (a.steps[i * stride + k] != per_item[i]) return false;
  }
  a.steps = std::move(per_item);
  return true;
}

}  // namespace

Result<void> Trainer::save_checkpoint(const std::filesystem::path& path) const {
  std::vector<std::uint8_t> out(kMagic, kMagic + 8);
  const std::int32_t header[3] = {iteration_, active_sh_, state_.params.sh_degree};
  const auto* h = reinterpret_cast<const std::uint8_t*>(header);
  out.insert(out.end(), h, h + sizeof header);
  auto& s = const_cast<TrainState&>(state_);  // for_each_array only reads here
  const auto put = [&](const auto& v) {
    put_vec(out, std::span<const typename std::decay_t<decltype(v)>::value_type>(v));
  };
  for_each_array(s, put);
  put(exposure_), put(exposure_adam_.m), put(exposure_adam_.v), put(exposure_adam_.steps);
  // The depth cache: (width, height) per view, then each view's depth values.
  std::vector<std::int32_t> dims;
  for (const ImageF& d : depth_cache_) dims.push_back(d.width()), dims.push_back(d.height());
  put(dims);
  for (const ImageF& d : depth_cache_) put_vec(out, std::span<const float>(d.data()));
  return write_file_atomic(path, out);
}

Result<void> Trainer::load_checkpoint(const std::filesystem::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  std::span<const std::uint8_t> in(bytes);
  const bool v3 = in.size() >= 20 && std::memcmp(in.data(), kMagic, 8) == 0;
  if (!v3 && (in.size() < 20 || std::memcmp(in.data(), kMagicV2, 8) != 0))
    return fail(ErrorCode::kParse, path.string() + ": not an mvgsr checkpoint");
  std::int32_t header[3];
  std::memcpy(header, in.data() + 8, sizeof header);
  in = in.subspan(20);
  if (header[2] < 0 || header[2] > 3 || header[1] < 0 || header[1] > header[2] || header[0] < 0)
    return fail(ErrorCode::kParse, path.string() + ": corrupt checkpoint header");
  TrainState s;
  s.params.sh_degree = header[2];
  bool good = true;
  for_each_array(s, [&](auto& v) { good = good && get_vec(in, v); });
  std::vector<float> exposure;
  AdamState exposure_adam;
  good = good && get_vec(in, exposure) && get_vec(in, exposure_adam.m) &&
         get_vec(in, exposure_adam.v) && get_vec(in, exposure_adam.steps);
  std::vector<ImageF> depth_cache(views_.size());
  if (good && v3) {
    std::vector<std::int32_t> dims;
    good = get_vec(in, dims);
    if (good && dims.size() != 2 * views_.size())
      return fail(ErrorCode::kInconsistent,
                  path.string() + ": checkpoint was written for a different number of views");
    for (std::size_t i = 0; good && i < views_.size(); ++i) {
      std::vector<float> values;
      good = get_vec(in, values) && dims[2 * i] >= 0 && dims[2 * i + 1] >= 0 &&
             values.size() == static_cast<std::size_t>(dims[2 * i]) * dims[2 * i + 1];
      if (!good || values.empty()) continue;
      const auto& K = views_[i].camera.intrinsics;
      if (dims[2 * i] != K.width || dims[2 * i + 1] != K.height)
        return fail(ErrorCode::kInconsistent,
                    path.string() + ": the cached depth of view " + std::to_string(i) + " is " +
                        std::to_string(dims[2 * i]) + "x" + std::to_string(dims[2 * i + 1]) +
                        ", its camera " + std::to_string(K.width) + "x" + std::to_string(K.height) +
                        " (checkpoint of another scene size?)");
      depth_cache[i] = ImageF(dims[2 * i], dims[2 * i + 1], 1);
      std::copy(values.begin(), values.end(), depth_cache[i].data().begin());
    }
  }
  if (!good || !in.empty())
    return fail(ErrorCode::kParse, path.string() + ": truncated or corrupt checkpoint");
  const std::size_t n = s.params.opacity_logits.size();
  const std::size_t sh_entries = static_cast<std::size_t>(s.params.coeffs()) * 3;
  if (s.params.means.size() != 3 * n || s.means.size() != 3 * n || s.log_scales.size() != 3 * n ||
      s.quats.size() != 4 * n || s.opacity.size() != n || s.sh.size() != sh_entries * n ||
      s.params.sh.size() != sh_entries * n || s.params.log_scales.size() != 3 * n ||
      s.params.quats.size() != 4 * n || s.grad_accum.size() != n || s.abs_grad_accum.size() != n ||
      s.max_radius.size() != n || s.denom.size() != n || !per_item_steps(s.means, 3) ||
      !per_item_steps(s.log_scales, 3) || !per_item_steps(s.quats, 4) ||
      !per_item_steps(s.opacity, 1) || !per_item_steps(s.sh, sh_entries))
    return fail(ErrorCode::kParse, path.string() + ": inconsistent array sizes");
  if (exposure.size() != exposure_.size() || exposure_adam.m.size() != exposure.size() ||
      !per_item_steps(exposure_adam, 2))
    return fail(ErrorCode::kInconsistent,
                path.string() + ": checkpoint was written for a different number of views");
  state_ = std::move(s);
  exposure_ = std::move(exposure);
  exposure_adam_ = std::move(exposure_adam);
  depth_cache_ = std::move(depth_cache);
  iteration_ = header[0];
  active_sh_ = header[1];
  return ok();
}

}  // namespace mvgsr::train
