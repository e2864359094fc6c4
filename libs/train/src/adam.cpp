#include "mvgsr/train/adam.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "mvgsr/core/check.h"
#include "mvgsr/core/parallel.h"

namespace mvgsr::train {

namespace {

/// Adam over `count` elements that share the step count (bias corrections c1, c2). Restrict
/// parameters, not locals: GCC honours them only here, and without them the loop needs more
/// run-time alias checks than it allows and stays scalar.
void adam_run(float* __restrict p, const float* __restrict g, float* __restrict m,
              float* __restrict v, const float* __restrict rate, std::size_t count, float b1,
              float b2, float eps, float c1, float c2) {
  for (std::size_t k = 0; k < count; ++k) {
    const float mk = b1 * m[k] + (1 - b1) * g[k];
    const float vk = b2 * v[k] + (1 - b2) * g[k] * g[k];
    m[k] = mk;
    v[k] = vk;
    p[k] -= rate[k] * (mk * c1) / (std::sqrt(vk * c2) + eps);
  }
}

/// adam_run with a bias-correction pair per element (an item's repeated over its entries): the
/// same expression, so the same bits as adam_run item by item.
void adam_run_corrected(float* __restrict p, const float* __restrict g, float* __restrict m,
                        float* __restrict v, const float* __restrict rate, std::size_t count,
                        float b1, float b2, float eps, const float* __restrict c1,
                        const float* __restrict c2) {
  for (std::size_t k = 0; k < count; ++k) {
    const float mk = b1 * m[k] + (1 - b1) * g[k];
    const float vk = b2 * v[k] + (1 - b2) * g[k] * g[k];
    m[k] = mk;
    v[k] = vk;
    p[k] -= rate[k] * (mk * c1[k]) / (std::sqrt(vk * c2[k]) + eps);
  }
}

/// Items of up to kNarrow entries step in flat loops over many items (blocks of up to kBlock
/// entries where their step counts differ); wider ones (SH) item by item, whose own loop is long
/// enough.
constexpr std::size_t kBlock = 1024, kNarrow = 4;

/// Adam's bias correction 1 / (1 − β^t) after t steps.
float bias_correction(float beta, std::uint32_t t) {
  return 1 / (1 - std::pow(beta, static_cast<float>(t)));
}

/// Bias corrections 1 / (1 − β^t) by step count, memoised: a chunk of a spatially sorted model
/// mixes Gaussians of every densification step (a few hundred distinct counts, each recurring
/// often). Open addressing with linear probing and no eviction: the counts of a trained model
/// are multiples of the densification interval apart, and a direct-mapped table (t mod 512)
/// gave many of them one slot, recomputing both powers whenever two alternated. When the table
/// is half full, further counts are computed each time (same values).
class CorrectionCache {
 public:
  CorrectionCache(float b1, float b2) : b1_(b1), b2_(b2) { slots_.fill({0, 1, 1}); }
  void get(std::uint32_t t, float& inv1, float& inv2) {
    std::size_t h = (t * 0x9E3779B1u) >> (32 - kBits);
    for (;; h = (h + 1) & (kSlots - 1)) {
      Slot& s = slots_[h];
      if (s.t == t) {
        inv1 = s.inv1;
        inv2 = s.inv2;
        return;
      }
      if (s.t != 0) continue;
      inv1 = bias_correction(b1_, t);
      inv2 = bias_correction(b2_, t);
      if (used_ < kSlots / 2) s = {t, inv1, inv2}, ++used_;
      return;
    }
  }

 private:
  struct Slot {
    std::uint32_t t;  // 0: empty (step counts start at 1)
    float inv1, inv2;
  };
  static constexpr int kBits = 11;
  static constexpr std::size_t kSlots = std::size_t{1} << kBits;
  float b1_, b2_;
  std::size_t used_ = 0;
  std::array<Slot, kSlots> slots_;
};

}  // namespace

void adam_step(std::span<float> params, std::span<const float> grads, AdamState& state, float lr,
               const AdamOptions& o, std::span<const std::uint8_t> touched, int stride,
               std::span<const float> column_lr_scale, int threads, int active_columns) {
  MVGSR_CHECK(stride >= 1, "adam: stride");
  MVGSR_CHECK(active_columns >= 0 && active_columns <= stride, "adam: active columns");
  MVGSR_CHECK(column_lr_scale.empty() || column_lr_scale.size() == static_cast<std::size_t>(stride),
              "adam: lr scale size");
  MVGSR_CHECK(params.size() == grads.size() && params.size() == state.size() &&
                  state.v.size() == state.size(),
              "adam: size mismatch");
  MVGSR_CHECK(params.size() % static_cast<std::size_t>(stride) == 0, "adam: stride");
  MVGSR_CHECK(state.steps.size() * static_cast<std::size_t>(stride) == params.size(),
              "adam: one step count per item");
  MVGSR_CHECK(touched.empty() || touched.size() * static_cast<std::size_t>(stride) == params.size(),
              "adam: touched size");
  const auto stride_sz = static_cast<std::size_t>(stride);
  const std::size_t active =
      active_columns == 0 ? stride_sz : static_cast<std::size_t>(active_columns);
  const std::size_t items = params.size() / stride_sz;
  // Per-column rates (lr × scale), so the inner loop is a plain element-wise expression.
  std::vector<float> rate(stride_sz, lr);
  for (std::size_t k = 0; k < column_lr_scale.size(); ++k) rate[k] = lr * column_lr_scale[k];
  const std::size_t chunk_items = std::max<std::size_t>(1, 16384 / stride_sz);
  // The per-column rates repeated over a chunk, for the flat loops below, by doubling copies (a
  // modulo per element, or a copy per item, cost more than the Adam step of a small model).
  const std::size_t full_items = stride_sz <= kNarrow ? std::min(chunk_items, items) : 1;
  std::vector<float> rate_full(full_items * stride_sz);
  std::copy(rate.begin(), rate.end(), rate_full.begin());
  for (std::size_t done = stride_sz; done < rate_full.size(); done *= 2)
    std::copy_n(rate_full.begin(), std::min(done, rate_full.size() - done),
                rate_full.begin() + static_cast<std::ptrdiff_t>(done));
  const auto chunks = static_cast<std::int64_t>((items + chunk_items - 1) / chunk_items);
  std::vector<CorrectionCache> caches(static_cast<std::size_t>(resolve_threads(threads)),
                                      CorrectionCache(o.beta1, o.beta2));
  // Element-wise, so chunks are independent and the result does not depend on the thread count.
  parallel_for(chunks, threads, [&](std::int64_t c) {
    // Local copies: loads through the lambda's captured references would have to be repeated
    // after every store (possible aliasing), which stops the loops from vectorising.
    const float b1 = o.beta1, b2 = o.beta2, eps = o.eps;
    const std::size_t S = stride_sz;
    const std::size_t begin = static_cast<std::size_t>(c) * chunk_items,
                      end = std::min(items, begin + chunk_items);
    const float* __restrict rates = rate.data();
    std::uint32_t* __restrict steps = state.steps.data();
    const std::size_t e0 = begin * S, count = (end - begin) * S;
    if (touched.empty() && active == S && S <= kNarrow) {
      // Dense: every item steps. One flat loop over the chunk's elements, with one correction
      // pair when the chunk's items share their step count (Gaussians created together, in
      // creation order); the same expressions as the per-item loop below, so the same bits.
      const std::uint32_t t0 = steps[begin];
      std::uint32_t diff = 0;
      for (std::size_t it = begin; it < end; ++it) diff |= steps[it] ^ t0;
      if (diff == 0) {
        const std::uint32_t t = t0 + 1;
        adam_run(params.data() + e0, grads.data() + e0, state.m.data() + e0, state.v.data() + e0,
                 rate_full.data(), count, b1, b2, eps, bias_correction(b1, t),
                 bias_correction(b2, t));
        std::fill(steps + begin, steps + end, t);
        return;
      }
    }
    // Bias corrections depend on the item's step count (its creation time in a dense run); one
    // memo per thread, kept over its chunks.
    CorrectionCache& corrections = caches[static_cast<std::size_t>(omp_get_thread_num())];
    float inv1 = 1, inv2 = 1;
    if (touched.empty() && active == S && S <= kNarrow) {
      // Mixed counts (a spatially sorted model) of narrow items (positions, scales, rotations,
      // opacities): flat loops over blocks of whole items, with a correction pair per element
      // (in L1). Wider items (SH) step item by item below: their own loop is long enough, and
      // filling the pair per element cost as much as the step.
      alignas(64) float c1[kBlock], c2[kBlock];
      const std::size_t block_items = kBlock / S;
      for (std::size_t b0 = begin; b0 < end; b0 += block_items) {
        const std::size_t block_end = std::min(end, b0 + block_items);
        float* __restrict f1 = c1;
        float* __restrict f2 = c2;
        for (std::size_t it = b0; it < block_end; ++it, f1 += S, f2 += S) {
          corrections.get(++steps[it], inv1, inv2);
          for (std::size_t k = 0; k < S; ++k) f1[k] = inv1, f2[k] = inv2;
        }
        const std::size_t e = b0 * S;
        adam_run_corrected(params.data() + e, grads.data() + e, state.m.data() + e,
                           state.v.data() + e, rate_full.data() + (e - e0), (block_end - b0) * S,
                           b1, b2, eps, c1, c2);
      }
      return;
    }
    // Item by item: the sparse steps (only `touched` items), wide items, or only their active
    // columns.
    for (std::size_t it = begin; it < end; ++it) {
      if (!touched.empty() && !touched[it]) continue;
      const std::size_t base = it * S;
      corrections.get(++steps[it], inv1, inv2);
      adam_run(params.data() + base, grads.data() + base, state.m.data() + base,
               state.v.data() + base, rates, active, b1, b2, eps, inv1, inv2);
    }
  });
}

double exponential_lr(int step, double lr_init, double lr_final, int max_steps) {
  if (max_steps <= 0) return lr_final;
  if (lr_init <= 0 || lr_final <= 0) return 0;  // a frozen group (log-linear needs both > 0)
  const double t = std::clamp(static_cast<double>(step) / max_steps, 0.0, 1.0);
  return std::exp(std::log(lr_init) * (1 - t) + std::log(lr_final) * t);
}

}  // namespace mvgsr::train
