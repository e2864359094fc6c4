#include "mvgsr/core/check.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr {

void keep_gaussians(GaussianSet& g, std::span<const std::uint8_t> keep) {
  MVGSR_CHECK(keep.size() == g.size(), "keep_gaussians: one keep flag per Gaussian");
  keep_rows(g.means, keep, 3);
  keep_rows(g.log_scales, keep, 3);
  keep_rows(g.quats, keep, 4);
  keep_rows(g.opacity_logits, keep, 1);
  keep_rows(g.sh, keep, static_cast<std::size_t>(g.coeffs()) * 3);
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

}  // namespace mvgsr
