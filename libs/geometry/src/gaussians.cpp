#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include "mvgsr/core/check.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr {

namespace {

/// f(array, values per Gaussian) for each per-Gaussian array of g.
template <typename F>
void for_each_array(GaussianSet& g, F&& f) {
  f(g.means, 3);
  f(g.log_scales, 3);
  f(g.quats, 4);
  f(g.opacity_logits, 1);
  f(g.sh, static_cast<std::size_t>(g.coeffs()) * 3);
}

}  // namespace

void keep_gaussians(GaussianSet& g, std::span<const std::uint8_t> keep) {
  MVGSR_CHECK(keep.size() == g.size(), "keep_gaussians: one keep flag per Gaussian");
  for_each_array(g, [&](std::vector<float>& v, std::size_t stride) { keep_rows(v, keep, stride); });
}

GaussianSet gather_gaussians(const GaussianSet& g, std::span<const std::size_t> idx) {
  GaussianSet out;
  out.sh_degree = g.sh_degree;
  out.resize(idx.size());
  const std::size_t k3 = static_cast<std::size_t>(g.coeffs()) * 3;
  for (std::size_t j = 0; j < idx.size(); ++j) {
    const std::size_t i = idx[j];
    MVGSR_CHECK(i < g.size(), "gather_gaussians: index out of range");
    std::copy_n(&g.means[3 * i], 3, &out.means[3 * j]);
    std::copy_n(&g.log_scales[3 * i], 3, &out.log_scales[3 * j]);
    std::copy_n(&g.quats[4 * i], 4, &out.quats[4 * j]);
    out.opacity_logits[j] = g.opacity_logits[i];
    std::copy_n(&g.sh[k3 * i], k3, &out.sh[k3 * j]);
  }
  return out;
}

void permute_gaussians(GaussianSet& g, std::span<const std::uint32_t> order) {
  MVGSR_CHECK(order.size() == g.size(), "permute_gaussians: one index per Gaussian");
  for_each_array(
      g, [&](std::vector<float>& v, std::size_t stride) { permute_rows(v, order, stride); });
}

namespace {

/// The 21 low bits of x spread to every third bit.
std::uint64_t spread_bits(std::uint64_t x) {
  x &= 0x1fffffull;
  x = (x | x << 32) & 0x1f00000000ffffull;
  x = (x | x << 16) & 0x1f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

}  // namespace

std::vector<std::uint32_t> morton_order(const GaussianSet& g) {
  return morton_order(g.means);
}

std::vector<std::uint32_t> morton_order(std::span<const float> means) {
  MVGSR_CHECK(means.size() % 3 == 0, "morton_order: three values per mean");
  const std::size_t n = means.size() / 3;
  MVGSR_CHECK(n < (std::size_t{1} << 32), "morton_order: too many Gaussians");
  std::array<float, 3> lo{}, hi{};
  lo.fill(std::numeric_limits<float>::infinity());
  hi.fill(-std::numeric_limits<float>::infinity());
  for (std::size_t i = 0; i < n; ++i)
    for (int a = 0; a < 3; ++a) {
      const float x = means[3 * i + a];
      if (!std::isfinite(x)) continue;
      lo[a] = std::min(lo[a], x);
      hi[a] = std::max(hi[a], x);
    }
  constexpr double kMaxCell = (1 << 21) - 1;
  std::array<double, 3> scale{};
  for (int a = 0; a < 3; ++a)
    scale[a] = hi[a] > lo[a] ? kMaxCell / (static_cast<double>(hi[a]) - lo[a]) : 0.0;
  // (key, index) pairs: sorting them orders by key, ties by index.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t key = 0;
    bool finite = true;
    for (int a = 0; a < 3; ++a) {
      const float x = means[3 * i + a];
      finite = finite && std::isfinite(x);
      const double cell = finite ? std::clamp((x - lo[a]) * scale[a], 0.0, kMaxCell) : 0.0;
      key |= spread_bits(static_cast<std::uint64_t>(cell)) << a;
    }
    keyed[i] = {finite ? key : ~std::uint64_t{0}, static_cast<std::uint32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<std::uint32_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = keyed[i].second;
  return order;
}

}  // namespace mvgsr
