#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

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

TEST_CASE("geometry/gaussians: Morton order visits space block by block; permute applies it") {
  // An 8×8×8 grid of points, stored in a scrambled order, plus a non-finite mean (first) and a
  // duplicate of one grid point (last).
  const std::size_t cells = 512, n = cells + 2;
  GaussianSet g = numbered(n, 1);
  std::vector<std::array<int, 3>> cell(n);
  for (std::size_t s = 0; s < cells; ++s) {
    const std::size_t c = (s * 189 + 7) % cells;  // 189 is odd: a permutation of 0..511
    cell[s + 1] = {static_cast<int>(c % 8), static_cast<int>(c / 8 % 8), static_cast<int>(c / 64)};
  }
  cell[n - 1] = cell[5];
  for (std::size_t i = 1; i < n; ++i)
    for (int a = 0; a < 3; ++a) g.means[3 * i + a] = 0.25f * static_cast<float>(cell[i][a]) - 1.f;
  g.means[1] = std::numeric_limits<float>::quiet_NaN();
  const std::vector<std::uint32_t> order = morton_order(g);
  REQUIRE(order.size() == n);
  std::vector<std::uint32_t> sorted_idx = order;
  std::sort(sorted_idx.begin(), sorted_idx.end());
  for (std::size_t i = 0; i < n; ++i) CHECK(sorted_idx[i] == i);  // a permutation
  CHECK(order.back() == 0);                                       // the non-finite mean
  // Every aligned 2×2×2 and 4×4×4 block is one consecutive run (the duplicate sits right after
  // its twin, ties keeping index order).
  std::vector<std::uint32_t> grid(order.begin(), order.end() - 1);
  const auto twin = std::find(grid.begin(), grid.end(), 5u);
  REQUIRE(twin + 1 != grid.end());
  CHECK(*(twin + 1) == n - 1);
  grid.erase(twin + 1);
  for (const int block : {2, 4})
    for (std::size_t run = 0; run < cells; run += static_cast<std::size_t>(block * block * block))
      for (std::size_t k = run; k < run + static_cast<std::size_t>(block * block * block); ++k)
        for (int a = 0; a < 3; ++a) CHECK(cell[grid[k]][a] / block == cell[grid[run]][a] / block);
  // permute_gaussians is gather_gaussians with that order.
  GaussianSet p = g;
  permute_gaussians(p, order);
  const std::vector<std::size_t> idx(order.begin(), order.end());
  const GaussianSet expected = gather_gaussians(g, idx);
  CHECK(p.sh == expected.sh);
  CHECK(p.opacity_logits == expected.opacity_logits);
  CHECK(p.quats == expected.quats);
  CHECK(p.log_scales == expected.log_scales);
  CHECK(std::equal(p.means.begin(), p.means.end() - 3, expected.means.begin()));
  CHECK(std::isnan(p.means[3 * (n - 1) + 1]));
}
