#include "mvgsr/features/builtin.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "mvgsr/io/image_io.h"
#include "mvgsr/synth/synth.h"
#include "test_util.h"

using namespace mvgsr;
using namespace mvgsr::features;

namespace {

struct Rect {
  int x0, y0, x1, y1;  ///< [x0, x1) × [y0, y1)
  /// Signed distance of (u, v) to the border: > 0 inside.
  [[nodiscard]] double inside_by(double u, double v) const {
    return std::min({u - x0, x1 - u, v - y0, y1 - v});
  }
};

/// What a render of the altered view looks like: shifted right by `shift` px (edge replicated),
/// Gaussian-blurred with `sigma` px, scaled by `gain` (exposure), plus N(0, noise) colour noise.
ImageF simulate_render(const ImageF& img, int shift, float sigma, float gain, float noise,
                       std::uint32_t seed) {
  const int w = img.width(), h = img.height();
  const int r = static_cast<int>(std::ceil(3 * sigma));
  std::vector<float> k(2 * r + 1);
  float sum = 0;
  for (int i = -r; i <= r; ++i)
    sum += k[i + r] = std::exp(-0.5f * static_cast<float>(i * i) / (sigma * sigma));
  for (float& v : k) v /= sum;
  ImageF a(w, h, 3), b(w, h, 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        float s = 0;
        for (int i = -r; i <= r; ++i)
          s += k[i + r] * img.at(std::clamp(x - shift + i, 0, w - 1), y, c);
        a.at(x, y, c) = s;
      }
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0.0f, noise);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      for (int c = 0; c < 3; ++c) {
        float s = 0;
        for (int i = -r; i <= r; ++i) s += k[i + r] * a.at(x, std::clamp(y + i, 0, h - 1), c);
        b.at(x, y, c) = std::clamp(gain * s + n(rng), 0.0f, 1.0f);
      }
  return b;
}

float cosine(const FeatureMap& a, const FeatureMap& b, int x, int y) {
  const float* p = a.cell(x, y);
  const float* q = b.cell(x, y);
  float d = 0;
  for (int c = 0; c < a.channels; ++c) d += p[c] * q[c];
  return d;
}

std::string percentiles(std::vector<float> v) {
  std::sort(v.begin(), v.end());
  std::ostringstream s;
  s.precision(3);
  for (const double q : {0.05, 0.1, 0.5, 0.9, 0.95})
    s << "p" << static_cast<int>(q * 100) << " " << v[static_cast<std::size_t>(q * (v.size() - 1))]
      << (q < 0.95 ? ", " : "");
  return s.str();
}

struct Split {
  std::vector<float> inside, outside;
};

/// Cosines of cells well inside a pasted region (centre >= 8 px from its border) and well
/// outside all of them (>= 24 px away); cells on the borders are ambiguous and left out.
Split split_cosines(const FeatureMap& a, const FeatureMap& b, const std::vector<Rect>& rects) {
  Split s;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) {
      const double u = (x + 0.5) * a.stride_x, v = (y + 0.5) * a.stride_y;
      double best = -1e9;
      for (const Rect& r : rects) best = std::max(best, r.inside_by(u, v));
      if (best >= 8) s.inside.push_back(cosine(a, b, x, y));
      if (best <= -24) s.outside.push_back(cosine(a, b, x, y));
    }
  return s;
}

double share(const std::vector<float>& v, bool below, float t) {
  const auto n = std::count_if(v.begin(), v.end(), [&](float c) { return below ? c < t : c > t; });
  return static_cast<double>(n) / static_cast<double>(v.size());
}

}  // namespace

TEST_CASE("features/builtin: DTU photo vs a shifted, blurred copy with pasted distractors") {
  const auto path = test::dtu_scan24() / "image" / "000000.png";
  if (!std::filesystem::exists(path)) {
    MESSAGE("DTU scan24 image not found at " << path.string() << "; skipped");
    return;
  }
  const auto loaded = read_image(path);
  REQUIRE(loaded);
  const ImageF& photo = loaded->rgb;
  REQUIRE(photo.width() == 800);
  REQUIRE(photo.height() == 600);

  // Case 1: random saturated squares (random hue, saturation 0.5..1, value 0.3..1), 100..180 px.
  std::mt19937 rng(2024);
  std::uniform_real_distribution<float> u01(0, 1);
  ImageF squares = photo;
  std::vector<Rect> rects;
  for (int i = 0; i < 5; ++i) {
    const int side = 100 + static_cast<int>(u01(rng) * 80);
    const int x0 = static_cast<int>(u01(rng) * (800 - side)),
              y0 = static_cast<int>(u01(rng) * (600 - side));
    const Vec3 col = hsv_to_rgb(u01(rng), 0.5 + 0.5 * u01(rng), 0.3 + 0.7 * u01(rng));
    rects.push_back({x0, y0, x0 + side, y0 + side});
    for (int y = y0; y < y0 + side; ++y)
      for (int x = x0; x < x0 + side; ++x)
        for (int c = 0; c < 3; ++c) squares.at(x, y, c) = static_cast<float>(col[c]);
  }
  // Case 2: pasted objects — textured patches of the photo itself moved elsewhere (brick and roof
  // over other parts), harder than flat colour.
  ImageF pasted = photo;
  std::vector<Rect> patches;
  const struct {
    int sx, sy, dx, dy, side;
  } moves[] = {{330, 200, 600, 380, 150},
               {20, 180, 420, 40, 140},
               {60, 460, 560, 180, 120},
               {400, 250, 120, 380, 130}};
  for (const auto& m : moves) {
    patches.push_back({m.dx, m.dy, m.dx + m.side, m.dy + m.side});
    for (int y = 0; y < m.side; ++y)
      for (int x = 0; x < m.side; ++x)
        for (int c = 0; c < 3; ++c)
          pasted.at(m.dx + x, m.dy + y, c) = photo.at(m.sx + x, m.sy + y, c);
  }

  const auto t0 = std::chrono::steady_clock::now();
  const FeatureMap ref = builtin_features(photo, 2);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  MESSAGE("builtin 800x600 -> " << ref.width << "x" << ref.height << "x" << ref.channels << " in "
                                << secs << " s (2 threads)");
  CHECK(ref.width == 100);
  CHECK(ref.height == 75);

  // Renders: the asked-for one (1 px shift, σ 1 blur, noise 0.01) and a harsher one (3 px, σ 2,
  // exposure ×0.9, noise 0.03). Thresholds: share of inside cells below 0.5 and of outside cells
  // above 0.5 (the mask stage's cut); pasted photo patches are harder (similar colours and
  // texture moved onto similar surfaces), so their inside bound is lower.
  struct Render {
    std::string name;
    int shift;
    float sigma, gain, noise;
  };
  struct Case {
    std::string name;
    const ImageF* altered;
    const std::vector<Rect>* regions;
    double min_inside_low;
  };
  for (const Render& r : {Render{"render 1px/σ1", 1, 1.0f, 1.0f, 0.01f},
                          Render{"render 3px/σ2/×0.9", 3, 2.0f, 0.9f, 0.03f}})
    for (const Case& c : {Case{"coloured squares", &squares, &rects, 0.8},
                          Case{"pasted photo patches", &pasted, &patches, 0.7}}) {
      CAPTURE(r.name);
      CAPTURE(c.name);
      const FeatureMap alt =
          builtin_features(simulate_render(*c.altered, r.shift, r.sigma, r.gain, r.noise, 1), 2);
      const Split s = split_cosines(ref, alt, *c.regions);
      const double in_low = share(s.inside, true, 0.5), out_high = share(s.outside, false, 0.5);
      MESSAGE(c.name << ", " << r.name << ": inside " << s.inside.size() << " cells, "
                     << 100 * in_low << "% < 0.5 (" << percentiles(s.inside) << "); outside "
                     << s.outside.size() << " cells, " << 100 * out_high << "% > 0.5 ("
                     << percentiles(s.outside) << ")");
      CHECK(in_low >= c.min_inside_low);
      CHECK(out_high >= 0.9);
    }
}

TEST_CASE("features/builtin: unit vectors, identical images give cosine 1, tiny images work") {
  ImageF img(37, 21, 3);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0, 1);
  for (float& v : img.data()) v = u(rng);
  const FeatureMap a = builtin_features(img, 1);
  const FeatureMap b = builtin_features(img, 2);
  CHECK(a.width == 5);
  CHECK(a.height == 3);
  CHECK(a.stride_x == doctest::Approx(37.0 / 5));
  CHECK(a.channels == kBuiltinChannels);
  CHECK(a.data == b.data);  // independent of the thread count
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x)
      CHECK(cosine(a, a, x, y) == doctest::Approx(1.0).epsilon(1e-5));
  const FeatureMap one = builtin_features(ImageF(3, 2, 3, 0.5f), 1);
  CHECK(one.width == 1);
  CHECK(one.height == 1);
  CHECK(cosine(one, one, 0, 0) == doctest::Approx(1.0).epsilon(1e-5));
  // Non-finite pixels (a float photo's, a render's) count as black, not as an index far outside
  // the colour histogram: the same features as the image with zeros there, all finite.
  ImageF holes = img, zeros = img;
  for (int k = 0; k < 40; ++k) {
    const int x = (k * 7) % img.width(), y = (k * 5) % img.height(), c = k % 3;
    holes.at(x, y, c) = k % 2 ? std::nanf("") : -std::numeric_limits<float>::infinity();
    zeros.at(x, y, c) = 0.0f;
  }
  const FeatureMap h = builtin_features(holes, 2);
  CHECK(h.data == builtin_features(zeros, 2).data);
  CHECK(std::all_of(h.data.begin(), h.data.end(), [](float v) { return std::isfinite(v); }));
}
