#include "mvgsr/train/model.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "mvgsr/core/check.h"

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

std::size_t sh_stride(const GaussianSet& g) {
  return static_cast<std::size_t>(g.coeffs()) * 3;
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

void reorder(TrainState& s, std::span<const std::uint32_t> order) {
  MVGSR_CHECK(order.size() == s.size(), "reorder: one index per Gaussian");
  const std::size_t shs = sh_stride(s.params);
  permute_gaussians(s.params, order);
  const auto adam = [&](AdamState& a, std::size_t stride) {
    permute_rows(a.m, order, stride);
    permute_rows(a.v, order, stride);
    permute_rows(a.steps, order, 1);  // one count per item
  };
  adam(s.means, 3);
  adam(s.log_scales, 3);
  adam(s.quats, 4);
  adam(s.opacity, 1);
  adam(s.sh, shs);
  permute_rows(s.grad_accum, order, 1);
  permute_rows(s.abs_grad_accum, order, 1);
  permute_rows(s.max_radius, order, 1);
  permute_rows(s.denom, order, 1);
}

void sort_spatially(TrainState& s) {
  reorder(s, morton_order(s.params));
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
    const Eigen::Quaternionf q(g.quats[4 * j], g.quats[4 * j + 1], g.quats[4 * j + 2],
                               g.quats[4 * j + 3]);
    const Eigen::Matrix3f R = q.normalized().toRotationMatrix();
    Eigen::Vector3f offset;
    for (int a = 0; a < 3; ++a)
      offset[a] = static_cast<float>(rng.normal()) *
                  std::exp(g.log_scales[3 * j + static_cast<std::size_t>(a)]);
    const Eigen::Vector3f delta = R * offset;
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

DensifyReport densify_and_prune(TrainState& s, const DensifyOptions& o, double extent,
                                bool prune_large, Rng& rng) {
  DensifyReport rep;
  const std::size_t n = s.size();
  std::vector<std::uint32_t> clone_idx, split_idx;
  const auto max_scale = [&](std::size_t i) {
    return std::exp(std::max({s.params.log_scales[3 * i], s.params.log_scales[3 * i + 1],
                              s.params.log_scales[3 * i + 2]}));
  };
  if (n < o.max_gaussians) {
    for (std::size_t i = 0; i < n; ++i) {
      if (s.denom[i] == 0) continue;
      const double grad = s.grad_accum[i] / s.denom[i];
      const double abs_grad = s.abs_grad_accum[i] / s.denom[i];
      const bool big = max_scale(i) > o.percent_dense * extent;
      if (grad >= o.grad_threshold && !big)
        clone_idx.push_back(static_cast<std::uint32_t>(i));
      else if (big && (grad >= o.grad_threshold || abs_grad >= o.abs_grad_threshold))
        split_idx.push_back(static_cast<std::uint32_t>(i));
    }
    const std::size_t room = o.max_gaussians - n;
    if (clone_idx.size() > room) clone_idx.resize(room);
    if (clone_idx.size() + split_idx.size() > room) split_idx.resize(room - clone_idx.size());
  }
  rep.cloned = clone_idx.size();
  rep.split = split_idx.size();
  clone_gaussians(s, clone_idx);
  split_gaussians(s, split_idx, 2,
                  rng);  // indices refer to originals, which come before the clones
  std::vector<std::uint8_t> keep(s.size(), 1);
  for (std::size_t i = 0; i < s.size(); ++i) {
    const float o_i = 1.f / (1.f + std::exp(-s.params.opacity_logits[i]));
    bool prune = o_i < o.min_opacity;
    if (prune_large && o.max_screen_radius > 0)
      prune = prune || s.max_radius[i] > o.max_screen_radius ||
              max_scale(i) > o.max_world_scale * extent;
    keep[i] = !prune;
    rep.pruned += prune;
  }
  keep_only(s, keep);
  s.reset_stats();
  return rep;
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
