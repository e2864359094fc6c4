#include <doctest/doctest.h>

#include <cmath>

#include "mvgsr/core/random.h"
#include "mvgsr/train/trainer.h"

using namespace mvgsr;
using namespace mvgsr::train;

namespace {

/// Geometry maps of a wavy surface seen head-on, with holes (depth 0), a rendered normal map that
/// disagrees with the depth's normals, a textured photo and an ignore mask.
struct NormalCase {
  splat::ForwardOutput maps;
  TrainView view;
};

NormalCase make_case(int w, int h) {
  NormalCase c;
  c.view.camera.intrinsics = {w, h, 0.9 * w, 0.9 * w, 0.47 * w, 0.52 * h};
  c.view.image = ImageF(w, h, 3);
  c.view.ignore_mask = ImageU8(w, h, 1);
  c.maps.depth = ImageF(w, h, 1);
  c.maps.normal = ImageF(w, h, 3);
  Rng rng(11);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool hole = (x * 7 + y * 3) % 23 == 0;
      c.maps.depth.at(x, y) =
          hole ? 0.f : static_cast<float>(2.0 + 0.3 * std::sin(x / 4.0) + 0.2 * std::cos(y / 3.0));
      // Unnormalised (alpha-scaled), facing the camera roughly, far from the depth's normals.
      c.maps.normal.at(x, y, 0) = static_cast<float>(rng.uniform(-0.4, 0.4));
      c.maps.normal.at(x, y, 1) = static_cast<float>(rng.uniform(-0.4, 0.4));
      c.maps.normal.at(x, y, 2) = static_cast<float>(rng.uniform(-0.9, -0.4));
      for (int ch = 0; ch < 3; ++ch)
        c.view.image.at(x, y, ch) =
            static_cast<float>(0.5 + 0.3 * std::sin(0.9 * x + 0.4 * y + ch) * rng.uniform(0, 1));
      c.view.ignore_mask->at(x, y) = (x > w / 2 && y < h / 4) ? 255 : 0;
    }
  return c;
}

}  // namespace

TEST_CASE("train/normal: the normal-consistency gradient matches central differences") {
  NormalCase c = make_case(24, 18);
  ImageF grad;
  const double weight = 0.015;
  const double value = normal_consistency(c.maps, c.view, weight, grad, 1);
  REQUIRE(value > 0);
  int checked = 0, zero_checked = 0;
  double worst = 0;
  for (int y = 0; y < 18; ++y)
    for (int x = 0; x < 24; ++x)
      for (int ch = 0; ch < 3; ++ch) {
        if ((x * 5 + y * 11 + ch) % 7 != 0) continue;
        float& n = c.maps.normal.at(x, y, ch);
        const float n0 = n;
        const float step = 1e-3f;
        n = n0 + step;
        const float up = n;
        ImageF scratch;
        const double fp = normal_consistency(c.maps, c.view, weight, scratch, 1);
        n = n0 - step;
        const float down = n;
        const double fm = normal_consistency(c.maps, c.view, weight, scratch, 1);
        n = n0;
        const double fd = (fp - fm) / (static_cast<double>(up) - static_cast<double>(down));
        const double an = grad.at(x, y, ch);
        worst = std::max(worst, std::abs(an - fd) / std::max(1e-6, std::abs(fd)));
        CHECK(an == doctest::Approx(fd).epsilon(2e-3).scale(1e-7));
        ++checked;
        if (c.view.ignore_mask->at(x, y) || x == 0 || y == 0 || x == 23 || y == 17) {
          CHECK(an == 0);  // masked and border pixels: no gradient
          ++zero_checked;
        }
      }
  MESSAGE("checked ", checked, " entries (", zero_checked, " masked or border), worst relative ",
          worst);
  CHECK(checked > 100);
  CHECK(zero_checked > 10);
}

TEST_CASE("train/normal: the normal-consistency value and gradient do not depend on threads") {
  const NormalCase c = make_case(61, 47);
  ImageF g1, g3;
  const double v1 = normal_consistency(c.maps, c.view, 0.015, g1, 1);
  const double v3 = normal_consistency(c.maps, c.view, 0.015, g3, 3);
  CHECK(v1 == v3);
  CHECK(g1.data().size() == g3.data().size());
  bool same = true;
  for (std::size_t i = 0; i < g1.data().size(); ++i) same = same && g1.data()[i] == g3.data()[i];
  CHECK(same);
}
