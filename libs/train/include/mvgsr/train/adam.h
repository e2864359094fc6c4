#pragma once
/// Adam (Kingma & Ba) over flat float arrays, as 3DGS uses it (β1 0.9, β2 0.999, ε 1e-15,
/// bias-corrected), with one step counter per item (a Gaussian's entries of one parameter group)
/// so that Gaussians created by densification start their own bias correction (3DGS keeps
/// per-tensor steps; per-item is the exact form, and an item's entries always step together).

#include <cstdint>
#include <span>
#include <vector>

namespace mvgsr::train {

struct AdamOptions {
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-15f;
};

/// First and second moments (one per entry) and step counts (one per item of `stride` entries)
/// of one parameter group.
struct AdamState {
  std::vector<float> m;
  std::vector<float> v;
  std::vector<std::uint32_t> steps;

  void resize(std::size_t items, std::size_t stride = 1) {
    m.resize(items * stride, 0.f);
    v.resize(items * stride, 0.f);
    steps.resize(items, 0);
  }
  [[nodiscard]] std::size_t size() const { return m.size(); }
  bool operator==(const AdamState&) const = default;
};

/// One Adam step: params -= lr · m̂ / (√v̂ + ε). Each entry has its own moments; the `stride`
/// consecutive entries of an item share its step count (state.steps has one per item). `touched`
/// (optional, one flag per Gaussian of `stride` entries) limits the update to Gaussians that were
/// visible, like 3DGS's sparse Adam / visibility-masked updates; empty = all. `column_lr_scale`
/// (optional, `stride` factors) multiplies the learning rate of entry i by column_lr_scale[i %
/// stride] — e.g. SH rest coefficients at 1/20 of the DC rate. `active_columns` (0: all) limits
/// the update to the first entries of each item; the caller guarantees that the others have a
/// zero gradient and zero moments, for which a step changes nothing (entry, moments stay as they
/// are), so skipping them gives the same bits: the SH bands above the active degree, whose
/// gradient is exactly zero and which never had one (the degree only rises).
void adam_step(std::span<float> params, std::span<const float> grads, AdamState& state, float lr,
               const AdamOptions& options = {}, std::span<const std::uint8_t> touched = {},
               int stride = 1, std::span<const float> column_lr_scale = {}, int threads = 1,
               int active_columns = 0);

/// 3DGS's exponential (log-linear) learning-rate decay from lr_init to lr_final over max_steps.
[[nodiscard]] double exponential_lr(int step, double lr_init, double lr_final, int max_steps);

}  // namespace mvgsr::train
