#include <doctest/doctest.h>

#include "mvgsr/geometry/mesh.h"

using namespace mvgsr;

namespace {
/// Gaussian i has every value equal to i (+ a per-field offset), so rows can be told apart.
GaussianSet numbered(std::size_t n, int sh_degree) {
  GaussianSet g;
  g.sh_degree = sh_degree;
  g.resize(n);
  const std::size_t k3 = static_cast<std::size_t>(g.coeffs()) * 3;
  for (std::size_t i = 0; i < n; ++i) {
    const auto v = static_cast<float>(i);
    for (int k = 0; k < 3; ++k) g.means[3 * i + k] = v + 0.1f * k;
    for (int k = 0; k < 3; ++k) g.log_scales[3 * i + k] = -v - 0.1f * k;
    for (int k = 0; k < 4; ++k) g.quats[4 * i + k] = 10 * v + k;
    g.opacity_logits[i] = 100 * v;
    for (std::size_t k = 0; k < k3; ++k) g.sh[k3 * i + k] = 1000 * v + static_cast<float>(k);
  }
  return g;
}
}  // namespace

TEST_CASE("geometry/gaussians: keep and gather select whole rows in order") {
  const GaussianSet g = numbered(5, 2);
  const std::vector<std::uint8_t> keep{1, 0, 0, 1, 1};
  GaussianSet kept = g;
  keep_gaussians(kept, keep);
  const std::vector<std::size_t> idx{0, 3, 4};
  CHECK(kept == gather_gaussians(g, idx));
  CHECK(g == numbered(5, 2));  // the source is unchanged
  REQUIRE(kept.size() == 3);
  CHECK(kept.sh_degree == 2);
  CHECK(kept.means[3] == doctest::Approx(3.0));
  CHECK(kept.log_scales[8] == doctest::Approx(-4.2));
  CHECK(kept.quats[7] == doctest::Approx(33.0));
  CHECK(kept.opacity_logits[2] == doctest::Approx(400.0));
  CHECK(kept.sh.size() == 3 * 27);
  CHECK(kept.sh[27 + 26] == doctest::Approx(3026.0));

  const std::vector<std::size_t> repeat{4, 4, 1};
  const GaussianSet r = gather_gaussians(g, repeat);
  CHECK(r.opacity_logits == std::vector<float>{400, 400, 100});
  CHECK(gather_gaussians(g, {}).size() == 0);

  GaussianSet none = g;
  keep_gaussians(none, std::vector<std::uint8_t>(5, 0));
  CHECK(none.size() == 0);
  CHECK(none.sh.empty());
}
