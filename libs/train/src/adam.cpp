#include "mvgsr/train/adam.h"

#include <algorithm>
#include <cmath>

#include "mvgsr/core/check.h"
#include "mvgsr/core/parallel.h"

namespace mvgsr::train {

void adam_step(std::span<float> params, std::span<const float> grads, AdamState& state, float lr,
               const AdamOptions& o, std::span<const std::uint8_t> touched, int stride,
               std::span<const float> column_lr_scale, int threads) {
  MVGSR_CHECK(column_lr_scale.empty() || column_lr_scale.size() == static_cast<std::size_t>(stride),
              "adam: lr scale size");
  MVGSR_CHECK(params.size() == grads.size() && params.size() == state.size(),
              "adam: size mismatch");
  MVGSR_CHECK(touched.empty() || touched.size() * static_cast<std::size_t>(stride) == params.size(),
              "adam: touched size");
  const std::size_t n = params.size();
  constexpr std::size_t kChunk = 16384;
  const auto chunks = static_cast<std::int64_t>((n + kChunk - 1) / kChunk);
  // Element-wise, so chunks are independent and the result does not depend on the thread count.
  parallel_for(chunks, threads, [&](std::int64_t c) {
    // Bias corrections depend on the element's step count; neighbouring elements almost always
    // share it (Gaussians created together), so the two pow() calls are memoised.
    std::uint32_t memo_t = 0;
    float corr1 = 1, corr2 = 1;
    const std::size_t begin = static_cast<std::size_t>(c) * kChunk,
                      end = std::min(n, begin + kChunk);
    for (std::size_t i = begin; i < end; ++i) {
      if (!touched.empty() && !touched[i / static_cast<std::size_t>(stride)]) continue;
      const float g = grads[i];
      const std::uint32_t t = ++state.steps[i];
      if (t != memo_t) {
        memo_t = t;
        corr1 = 1 - std::pow(o.beta1, static_cast<float>(t));
        corr2 = 1 - std::pow(o.beta2, static_cast<float>(t));
      }
      state.m[i] = o.beta1 * state.m[i] + (1 - o.beta1) * g;
      state.v[i] = o.beta2 * state.v[i] + (1 - o.beta2) * g * g;
      const float mhat = state.m[i] / corr1;
      const float vhat = state.v[i] / corr2;
      const float rate =
          column_lr_scale.empty() ? lr : lr * column_lr_scale[i % static_cast<std::size_t>(stride)];
      params[i] -= rate * mhat / (std::sqrt(vhat) + o.eps);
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
