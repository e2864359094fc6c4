#include "mvgsr/train/model.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "mvgsr/core/check.h"
#include "mvgsr/core/memory.h"
#include "mvgsr/core/parallel.h"

namespace mvgsr::train {

namespace {

template <typename T>
void append_rows(std::vector<T>& v, std::span<const std::uint32_t> idx, std::size_t stride) {
  const std::size_t old = v.size();
  v.resize(old + idx.size() * stride);
  for (std::size_t k = 0; k < idx.size(); ++k)
    std::copy_n(v.begin() + static_cast<std::ptrdiff_t>(idx[k] * stride), stride,
                v.begin() + static_cast<std::ptrdiff_t>(old + k * stride));
}

void keep_adam(AdamState& a, std::span<const std::uint8_t> keep, std::size_t stride) {
  keep_rows(a.m, keep, stride);
  keep_rows(a.v, keep, stride);
  keep_rows(a.steps, keep, 1);  // one count per item
}

/// A split child's offset from its parent's mean: a sample of the parent's Gaussian (3DGS).
Eigen::Vector3f split_offset(std::span<const float, 4> quat, std::span<const float, 3> log_scales,
                             Rng& rng) {
  const Eigen::Quaternionf q(quat[0], quat[1], quat[2], quat[3]);
  const Eigen::Matrix3f R = q.normalized().toRotationMatrix();
  Eigen::Vector3f offset;
  for (int a = 0; a < 3; ++a)
    offset[a] = static_cast<float>(rng.normal()) * std::exp(log_scales[a]);
  return R * offset;
}

std::size_t sh_stride(const GaussianSet& g) {
  return static_cast<std::size_t>(g.coeffs()) * 3;
}

/// Rows k of the result are rows src[k] of v (`stride` values per row); rows with fresh[k]
/// (when given) are zero. Chunks of rows on `threads` threads: the result does not depend on it.
template <typename T>
void gather_rows(std::vector<T>& v, std::span<const std::uint32_t> src,
                 std::span<const std::uint8_t> fresh, std::size_t stride, int threads) {
  // Zero-initialised (the fresh rows stay so); huge pages: at 450k Gaussians the model's arrays
  // are 350 MB, faulted in anew at every densification.
  std::vector<T> out = huge_page_vector<T>(src.size() * stride);
  constexpr std::int64_t kRows = 4096;
  const auto chunks = static_cast<std::int64_t>((src.size() + kRows - 1) / kRows);
  parallel_for(chunks, threads, [&](std::int64_t c) {
    const std::size_t begin = static_cast<std::size_t>(c) * kRows,
                      end = std::min(src.size(), begin + kRows);
    for (std::size_t k = begin; k < end; ++k)
      if (fresh.empty() || !fresh[k])
        std::copy_n(v.data() + static_cast<std::size_t>(src[k]) * stride, stride,
                    out.data() + k * stride);
  });
  v.swap(out);
}

void gather_adam(AdamState& a, std::span<const std::uint32_t> src,
                 std::span<const std::uint8_t> fresh, std::size_t stride, int threads) {
  gather_rows(a.m, src, fresh, stride, threads);
  gather_rows(a.v, src, fresh, stride, threads);
  gather_rows(a.steps, src, fresh, 1, threads);  // one count per item
}

/// Gaussian k of the result is Gaussian src[k] of s, every array gathered once; the Adam state of
/// those with fresh[k] (when given) is zero. The densification statistics are gathered too
/// (densify_and_prune resets them instead).
void gather_state(TrainState& s, std::span<const std::uint32_t> src,
                  std::span<const std::uint8_t> fresh, int threads) {
  const std::size_t shs = sh_stride(s.params);
  auto& g = s.params;
  gather_rows(g.means, src, {}, 3, threads);
  gather_rows(g.log_scales, src, {}, 3, threads);
  gather_rows(g.quats, src, {}, 4, threads);
  gather_rows(g.opacity_logits, src, {}, 1, threads);
  gather_rows(g.sh, src, {}, shs, threads);
  gather_adam(s.means, src, fresh, 3, threads);
  gather_adam(s.log_scales, src, fresh, 3, threads);
  gather_adam(s.quats, src, fresh, 4, threads);
  gather_adam(s.opacity, src, fresh, 1, threads);
  gather_adam(s.sh, src, fresh, shs, threads);
  gather_rows(s.grad_accum, src, {}, 1, threads);
  gather_rows(s.abs_grad_accum, src, {}, 1, threads);
  gather_rows(s.max_radius, src, {}, 1, threads);
  gather_rows(s.denom, src, {}, 1, threads);
}

}  // namespace

void TrainState::sync_sizes() {
  const std::size_t n = size();
  means.resize(n, 3);
  log_scales.resize(n, 3);
  quats.resize(n, 4);
  opacity.resize(n);
  sh.resize(n, sh_stride(params));
  grad_accum.resize(n, 0.f);
  abs_grad_accum.resize(n, 0.f);
  max_radius.resize(n, 0.f);
  denom.resize(n, 0);
}

void TrainState::reset_stats() {
  std::fill(grad_accum.begin(), grad_accum.end(), 0.f);
  std::fill(abs_grad_accum.begin(), abs_grad_accum.end(), 0.f);
  std::fill(max_radius.begin(), max_radius.end(), 0.f);
  std::fill(denom.begin(), denom.end(), 0u);
}

TrainState make_train_state(GaussianSet params) {
  TrainState s;
  s.params = std::move(params);
  s.sync_sizes();
  return s;
}

void keep_only(TrainState& s, std::span<const std::uint8_t> keep) {
  MVGSR_CHECK(keep.size() == s.size(), "keep_only: mask size");
  const std::size_t shs = sh_stride(s.params);
  keep_gaussians(s.params, keep);
  keep_adam(s.means, keep, 3);
  keep_adam(s.log_scales, keep, 3);
  keep_adam(s.quats, keep, 4);
  keep_adam(s.opacity, keep, 1);
  keep_adam(s.sh, keep, shs);
  keep_rows(s.grad_accum, keep, 1);
  keep_rows(s.abs_grad_accum, keep, 1);
  keep_rows(s.max_radius, keep, 1);
  keep_rows(s.denom, keep, 1);
}

void reorder(TrainState& s, std::span<const std::uint32_t> order, int threads) {
  MVGSR_CHECK(order.size() == s.size(), "reorder: one index per Gaussian");
  gather_state(s, order, {}, threads);
}

void sort_spatially(TrainState& s, int threads) {
  reorder(s, morton_order(s.params), threads);
}

void clone_gaussians(TrainState& s, std::span<const std::uint32_t> idx) {
  auto& g = s.params;
  append_rows(g.means, idx, 3);
  append_rows(g.log_scales, idx, 3);
  append_rows(g.quats, idx, 4);
  append_rows(g.opacity_logits, idx, 1);
  append_rows(g.sh, idx, sh_stride(g));
  s.sync_sizes();  // fresh (zero) optimiser state and statistics for the new entries
}

void split_gaussians(TrainState& s, std::span<const std::uint32_t> idx, int n, Rng& rng) {
  auto& g = s.params;
  const std::size_t first_new = s.size();
  std::vector<std::uint32_t> rep;
  rep.reserve(idx.size() * static_cast<std::size_t>(n));
  for (const auto i : idx)
    for (int k = 0; k < n; ++k) rep.push_back(i);
  clone_gaussians(s, rep);
  for (std::size_t k = 0; k < rep.size(); ++k) {
    const std::size_t j = first_new + k;
    const Eigen::Vector3f delta =
        split_offset(std::span<const float, 4>(&g.quats[4 * j], 4),
                     std::span<const float, 3>(&g.log_scales[3 * j], 3), rng);
    for (int a = 0; a < 3; ++a) {
      g.means[3 * j + static_cast<std::size_t>(a)] += delta[a];
      g.log_scales[3 * j + static_cast<std::size_t>(a)] -=
          std::log(1.6f);  // scale / (0.8 · n) with n = 2
    }
  }
  std::vector<std::uint8_t> keep(s.size(), 1);
  for (const auto i : idx) keep[i] = 0;
  keep_only(s, keep);
}

namespace {

float max_scale_of(const float* log_scales) {
  return std::exp(std::max({log_scales[0], log_scales[1], log_scales[2]}));
}

/// Whether densification's pruning removes a Gaussian of this opacity logit, screen radius and
/// log-scales.
bool prunes(const DensifyOptions& o, double extent, bool prune_large, float opacity_logit,
            float radius, const float* log_scales) {
  const float o_i = 1.f / (1.f + std::exp(-opacity_logit));
  bool out = o_i < o.min_opacity;
  if (prune_large && o.max_screen_radius > 0)
    out = out || radius > o.max_screen_radius ||
          max_scale_of(log_scales) > o.max_world_scale * extent;
  return out;
}

constexpr std::uint32_t kNotChild = ~std::uint32_t{0};

}  // namespace

DensifyCandidates densify_candidates(const TrainState& s, const DensifyOptions& o, double extent) {
  DensifyCandidates c;
  const std::size_t n = s.size();
  if (n >= o.max_gaussians) return c;
  for (std::size_t i = 0; i < n; ++i) {
    if (s.denom[i] == 0) continue;
    const double grad = s.grad_accum[i] / s.denom[i];
    const double abs_grad = s.abs_grad_accum[i] / s.denom[i];
    const bool big = max_scale_of(&s.params.log_scales[3 * i]) > o.percent_dense * extent;
    if (grad >= o.grad_threshold && !big)
      c.clone.push_back(static_cast<std::uint32_t>(i));
    else if (big && (grad >= o.grad_threshold || abs_grad >= o.abs_grad_threshold))
      c.split.push_back(static_cast<std::uint32_t>(i));
  }
  const std::size_t room = o.max_gaussians - n;
  if (c.clone.size() > room) c.clone.resize(room);
  if (c.clone.size() + c.split.size() > room) c.split.resize(room - c.clone.size());
  return c;
}

DensifyReport densify_and_prune_stepwise(TrainState& s, const DensifyOptions& o, double extent,
                                         bool prune_large, Rng& rng, bool spatial_sort) {
  DensifyReport rep;
  const auto [clone_idx, split_idx] = densify_candidates(s, o, extent);
  rep.cloned = clone_idx.size();
  rep.split = split_idx.size();
  clone_gaussians(s, clone_idx);
  split_gaussians(s, split_idx, 2, rng);  // indices refer to originals, before the clones
  std::vector<std::uint8_t> keep(s.size(), 1);
  for (std::size_t i = 0; i < s.size(); ++i) {
    const bool out = prunes(o, extent, prune_large, s.params.opacity_logits[i], s.max_radius[i],
                            &s.params.log_scales[3 * i]);
    keep[i] = !out;
    rep.pruned += out;
  }
  keep_only(s, keep);
  s.reset_stats();
  if (spatial_sort) sort_spatially(s);
  return rep;
}

DensifyReport densify_and_prune(TrainState& s, const DensifyOptions& o, double extent,
                                bool prune_large, Rng& rng, bool spatial_sort, int threads) {
  // One pass over the model instead of one per structural change: densify_and_prune_stepwise's
  // result bit for bit (tests/train/model_test.cpp), but every array is gathered once from a
  // list of sources.
  DensifyReport rep;
  const std::size_t n = s.size();
  const auto& p = s.params;
  const auto [clone_idx, split_idx] = densify_candidates(s, o, extent);
  rep.cloned = clone_idx.size();
  rep.split = split_idx.size();

  // Two children per split Gaussian, sampled from it in the order split_gaussians draws them.
  constexpr int kChildren = 2;
  const float log_shrink = std::log(1.6f);  // scale / (0.8 · n) with n = 2
  std::vector<float> child_means(3 * kChildren * split_idx.size()),
      child_log_scales(child_means.size());
  for (std::size_t c = 0; c < kChildren * split_idx.size(); ++c) {
    const std::size_t i = split_idx[c / kChildren];
    const Eigen::Vector3f delta =
        split_offset(std::span<const float, 4>(&p.quats[4 * i], 4),
                     std::span<const float, 3>(&p.log_scales[3 * i], 3), rng);
    for (std::size_t a = 0; a < 3; ++a) {
      child_means[3 * c + a] = p.means[3 * i + a] + delta[static_cast<int>(a)];
      child_log_scales[3 * c + a] = p.log_scales[3 * i + a] - log_shrink;
    }
  }

  // The model before pruning: the unsplit originals, the clones, the children (the order the
  // appends and the split's keep_only leave them in).
  std::vector<std::uint8_t> is_split(n, 0);
  for (const auto i : split_idx) is_split[i] = 1;
  std::vector<std::uint32_t> src, child;
  std::vector<std::uint8_t> fresh;
  const std::size_t candidates = n - split_idx.size() + clone_idx.size() + child_means.size() / 3;
  src.reserve(candidates), child.reserve(candidates), fresh.reserve(candidates);
  const auto prune = [&](std::uint32_t i, float radius, const float* log_scales) {
    const bool out = prunes(o, extent, prune_large, p.opacity_logits[i], radius, log_scales);
    rep.pruned += out;
    return out;
  };
  const auto add = [&](std::uint32_t i, std::uint32_t c, bool is_fresh, float radius,
                       const float* log_scales) {
    if (prune(i, radius, log_scales)) return;
    src.push_back(i), child.push_back(c), fresh.push_back(is_fresh);
  };
  for (std::size_t i = 0; i < n; ++i)
    if (!is_split[i])
      add(static_cast<std::uint32_t>(i), kNotChild, false, s.max_radius[i], &p.log_scales[3 * i]);
  for (const auto i : clone_idx) add(i, kNotChild, true, 0.f, &p.log_scales[3 * i]);
  for (std::size_t c = 0; c < child_means.size() / 3; ++c)
    add(split_idx[c / kChildren], static_cast<std::uint32_t>(c), true, 0.f,
        &child_log_scales[3 * c]);

  const std::size_t m = src.size();
  if (spatial_sort) {
    std::vector<float> means(3 * m);
    for (std::size_t k = 0; k < m; ++k)
      std::copy_n(child[k] == kNotChild ? &p.means[3 * src[k]] : &child_means[3 * child[k]], 3,
                  &means[3 * k]);
    const auto order = morton_order(means);
    gather_rows(src, order, {}, 1, threads);
    gather_rows(child, order, {}, 1, threads);
    gather_rows(fresh, order, {}, 1, threads);
  }
  gather_state(s, src, fresh, threads);
  for (std::size_t k = 0; k < m; ++k)
    if (child[k] != kNotChild) {
      std::copy_n(&child_means[3 * child[k]], 3, &s.params.means[3 * k]);
      std::copy_n(&child_log_scales[3 * child[k]], 3, &s.params.log_scales[3 * k]);
    }
  s.reset_stats();
  return rep;
}

TrainState random_train_state(std::size_t n, int sh_degree, std::uint64_t seed) {
  GaussianSet g;
  g.sh_degree = sh_degree;
  g.resize(n);
  Rng fill(seed);
  const auto uniform = [&](std::vector<float>& v, double lo, double hi) {
    for (auto& x : v) x = static_cast<float>(fill.uniform(lo, hi));
  };
  uniform(g.means, -1, 1);
  uniform(g.log_scales, std::log(1e-4), std::log(0.2));
  uniform(g.quats, -1, 1);
  uniform(g.opacity_logits, -7, 4);
  uniform(g.sh, -1, 1);
  auto s = make_train_state(std::move(g));
  for (AdamState* a : {&s.means, &s.log_scales, &s.quats, &s.opacity, &s.sh}) {
    uniform(a->m, 0, 1);
    uniform(a->v, 0, 1);
    for (auto& t : a->steps) t = static_cast<std::uint32_t>(fill.uniform_int(1, 900));
  }
  for (std::size_t i = 0; i < n; ++i) {
    s.denom[i] = static_cast<std::uint32_t>(fill.uniform_int(0, 3));
    const auto d = static_cast<float>(s.denom[i]);
    s.grad_accum[i] = static_cast<float>(fill.uniform(0, 0.0006)) * d;
    s.abs_grad_accum[i] = static_cast<float>(fill.uniform(0, 0.0016)) * d;
    s.max_radius[i] = static_cast<float>(fill.uniform(0, 30));
  }
  return s;
}

void reset_opacity(TrainState& s, float reset_to, std::span<const std::uint8_t> select) {
  const float logit = std::log(reset_to / (1 - reset_to));
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (!select.empty() && !select[i]) continue;
    s.params.opacity_logits[i] = std::min(s.params.opacity_logits[i], logit);
    s.opacity.m[i] = s.opacity.v[i] = 0.f;
    s.opacity.steps[i] = 0;
  }
}

}  // namespace mvgsr::train
