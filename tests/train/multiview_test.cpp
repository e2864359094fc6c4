#include "mvgsr/train/multiview.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <numbers>
#include <set>

using namespace mvgsr;
using namespace mvgsr::train;

namespace {

/// A textured plane in world coordinates.
struct Plane {
  Vec3 point;
  Vec3 normal;  // unit
};

/// Smooth grey texture on the plane (a sum of sinusoids in plane coordinates, wavelengths of
/// 0.45–0.8 scene units = 13–25 px at the test scales, so bilinear sampling stays smooth).
double texture(const Plane& pl, const Vec3& X) {
  const Vec3 e1 = pl.normal.unitOrthogonal();
  const Vec3 e2 = pl.normal.cross(e1);
  const double s = (X - pl.point).dot(e1), t = (X - pl.point).dot(e2);
  constexpr double k = 2 * std::numbers::pi;
  return 0.5 + 0.18 * std::sin(k * s / 0.45) + 0.12 * std::sin(k * (0.6 * s + 0.8 * t) / 0.6 + 1) +
         0.1 * std::cos(k * t / 0.8);
}

Camera make_camera(int w, int h, double f, const Vec3& eye, const Vec3& target) {
  Camera c;
  c.intrinsics = {w, h, f, f, 0.5 * w, 0.5 * h};
  c.cam_from_world = look_at(eye, target, Vec3(0, -1, 0));
  return c;
}

/// The plane as the rasterizer would render it (alpha-scaled normal/distance, planar depth) and
/// its photo, point-sampled at pixel centres (RGB whose grey value is the texture).
struct View {
  Camera camera;
  ImageF image;
  splat::ForwardOutput maps;
};

View render_plane(const Camera& cam, const Plane& pl, float alpha = 0.9f) {
  const int w = cam.intrinsics.width, h = cam.intrinsics.height;
  View v{cam, ImageF(w, h, 3), {}};
  v.maps.normal = ImageF(w, h, 3);
  v.maps.distance = ImageF(w, h, 1);
  v.maps.depth = ImageF(w, h, 1);
  v.maps.alpha = ImageF(w, h, 1, alpha);
  Vec3 n_c = cam.cam_from_world.R * pl.normal;
  double d_c = -n_c.dot(cam.cam_from_world * pl.point);
  if (d_c < 0) n_c = -n_c, d_c = -d_c;  // face the camera: d = −n·p > 0
  const Mat3 K_inv = cam.intrinsics.K().inverse();
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Vec3 r = K_inv * Vec3(x + 0.5, y + 0.5, 1);
      const double z = -d_c / n_c.dot(r);
      const Vec3 X = cam.cam_from_world.inverse() * (z * r);
      const double g = texture(pl, X);
      v.image.at(x, y, 0) = static_cast<float>(g + 0.05);
      v.image.at(x, y, 1) = static_cast<float>(g - 0.02);
      v.image.at(x, y, 2) = static_cast<float>(g - 0.05 * 0.299 / 0.114 + 0.02 * 0.587 / 0.114);
      for (int c = 0; c < 3; ++c) v.maps.normal.at(x, y, c) = static_cast<float>(alpha * n_c[c]);
      v.maps.distance.at(x, y) = static_cast<float>(alpha * d_c);
      v.maps.depth.at(x, y) = static_cast<float>(z);
    }
  return v;
}

/// A tilted plane seen by a reference and a neighbour camera (both posed, baseline ~0.35).
struct Scene {
  Plane plane{Vec3(0.1, -0.05, 3.0), Vec3(0.25, -0.15, -1.0).normalized()};
  View ref, nb;
};

Scene make_scene(int w, int h, double f) {
  Scene s;
  const Vec3 target(0.1, -0.05, 3.0);
  s.ref = render_plane(make_camera(w, h, f, Vec3(0.05, 0.02, 0.2), target), s.plane);
  s.nb = render_plane(make_camera(w, h, f, Vec3(0.38, -0.12, 0.3), target), s.plane);
  return s;
}

Result<MultiViewLoss> photometric(const Scene& s, const splat::ForwardOutput& ref_maps,
                                  const MultiViewOptions& o, const ImageU8* ref_mask = nullptr,
                                  const ImageU8* nb_mask = nullptr,
                                  const ImageF* nb_depth = nullptr, std::uint64_t seed = 7) {
  Rng rng(seed);
  return multiview_photometric_loss({s.ref.camera, s.ref.image, ref_mask}, ref_maps,
                                    {s.nb.camera, s.nb.image, nb_mask},
                                    nb_depth ? *nb_depth : s.nb.maps.depth, rng, o);
}

/// The continuous coordinates at which a patch point lands, as the loss computes them.
Vec2 warp(const Mat3& H, double u, double v) {
  const Vec3 p = H * Vec3(u, v, 1);
  return {p.x() / p.z(), p.y() / p.z()};
}

/// True when any bilinear tap of any warped patch point of centre (x, y) lies in `mask`.
bool patch_touches(const Scene& s, const splat::ForwardOutput& m, const ImageU8& mask, int x, int y,
                   int half) {
  const Vec3 N(m.normal.at(x, y, 0), m.normal.at(x, y, 1), m.normal.at(x, y, 2));
  const Mat3 H = plane_homography(s.ref.camera, s.nb.camera, N, m.distance.at(x, y));
  for (int dy = -half; dy <= half; ++dy)
    for (int dx = -half; dx <= half; ++dx) {
      const Vec2 p = warp(H, x + 0.5 + dx, y + 0.5 + dy);
      const int x0 = std::min(static_cast<int>(p.x() - 0.5), mask.width() - 2);
      const int y0 = std::min(static_cast<int>(p.y() - 0.5), mask.height() - 2);
      if (mask.at(x0, y0) || mask.at(x0 + 1, y0) || mask.at(x0, y0 + 1) || mask.at(x0 + 1, y0 + 1))
        return true;
    }
  return false;
}

/// The 64×48 scene's neighbour depth with something in front of the plane: 30 % shorter over
/// x 18..39, y 12..35.
ImageF occluded_neighbour_depth(const Scene& s) {
  ImageF depth = s.nb.maps.depth;
  for (int y = 12; y < 36; ++y)
    for (int x = 18; x < 40; ++x) depth.at(x, y) *= 0.7f;
  return depth;
}

/// The sparse gradients as full maps (normal: 3 channels, distance: 1).
struct GradientMaps {
  ImageF normal, distance;
};
GradientMaps gradient_maps(const MultiViewLoss& r, int w, int h) {
  GradientMaps g{ImageF(w, h, 3), ImageF(w, h, 1)};
  REQUIRE(r.add_gradients(g.normal, g.distance).has_value());
  return g;
}

MultiViewOptions all_samples() {
  MultiViewOptions o;
  o.max_ncc_loss = 2;  // keep every sample: no threshold crossings in the checks below
  o.sample_share = 1;  // and every candidate: no subset drawn
  o.patch_step = 1;    // the dense patch unless a check sets its step
  o.threads = 2;
  return o;
}

}  // namespace

TEST_CASE("train/multiview: the plane homography maps pixels like the plane's 3D points") {
  const Scene s = make_scene(64, 48, 60);
  const Camera& r = s.ref.camera;
  const Camera& n = s.nb.camera;
  // The plane in the reference frame, with an arbitrary positive scale (alpha cancels).
  Vec3 n_c = r.cam_from_world.R * s.plane.normal;
  double d_c = -n_c.dot(r.cam_from_world * s.plane.point);
  if (d_c < 0) n_c = -n_c, d_c = -d_c;
  const Mat3 H = plane_homography(r, n, 0.37 * n_c, 0.37 * d_c);
  const Mat3 K_inv = r.intrinsics.K().inverse();
  double worst = 0;
  for (double v = 0.5; v < 48; v += 3.7)
    for (double u = 0.5; u < 64; u += 4.3) {
      const Vec3 ray = K_inv * Vec3(u, v, 1);
      const Vec3 X_cam = (-d_c / n_c.dot(ray)) * ray;
      const Vec3 X_world = r.cam_from_world.inverse() * X_cam;
      const Vec3 expected = n.project(X_world);
      worst = std::max(worst, (warp(H, u, v) - expected.head<2>()).norm());
    }
  MESSAGE("largest |H p - project(X)| = " << worst << " px");
  CHECK(worst < 1e-4);
}

TEST_CASE("train/multiview: NCC is ~1 at the true plane and the loss is smallest there") {
  const Scene s = make_scene(96, 72, 90);
  const MultiViewOptions o = all_samples();
  const auto truth = photometric(s, s.ref.maps, o).value();
  REQUIRE(truth.counts.used > 1000);
  CHECK(truth.counts.occluded == 0);
  MESSAGE("loss at the true plane " << truth.value << " over " << truth.counts.used << " samples");
  CHECK(truth.value < 2e-3);  // mean w (1 − NCC): NCC ≈ 1, e ≈ 0
  // Wrong planes: D scaled (depth error) or the normal tilted; the reference depth (which only
  // enters the weights and the occlusion test) stays true.
  const auto scaled = [&](double k, const Vec3& tilt) {
    splat::ForwardOutput m = s.ref.maps;
    for (std::size_t i = 0; i < m.distance.pixel_count(); ++i) {
      m.distance.data()[i] *= static_cast<float>(k);
      for (int c = 0; c < 3; ++c) m.normal.data()[3 * i + c] += static_cast<float>(0.9 * tilt[c]);
    }
    return photometric(s, m, o).value().value;
  };
  double prev = truth.value;
  for (double k : {1.02, 1.05, 1.1}) {
    const double up = scaled(k, Vec3::Zero()), down = scaled(1 / k, Vec3::Zero());
    MESSAGE("D x " << k << ": " << up << ", D / " << k << ": " << down);
    CHECK(up > prev);
    CHECK(down > truth.value);
    prev = up;
  }
  CHECK(scaled(1, Vec3(0.08, 0, 0)) > 5 * truth.value);
  CHECK(scaled(1, Vec3(0, 0.08, 0)) > 5 * truth.value);
  // The gradient points back to the truth: descent lowers D that is too large and raises D that
  // is too small at (nearly) every used centre.
  for (const float k : {1.05f, 1 / 1.05f}) {
    splat::ForwardOutput m = s.ref.maps;
    for (float& d : m.distance.data()) d *= k;
    const auto r = photometric(s, m, o).value();
    std::size_t agree = 0;
    REQUIRE(r.grad_distance.size() == r.used_centres.size());
    for (const float gd : r.grad_distance) agree += (gd > 0) == (k > 1);
    CHECK(agree > 0.95 * static_cast<double>(r.counts.used));
  }
}

TEST_CASE("train/multiview: photometric gradient matches central differences in N and D") {
  const Scene s = make_scene(64, 48, 60);
  // The double path: central differences of a float loss cannot resolve 1e-5 (the float path is
  // checked against this one in the next test). The dense patch and the sparse one (step 2).
  int patch_step = 1;
  SUBCASE("dense patch") {
    patch_step = 1;
  }
  SUBCASE("sparse patch, step 2") {
    patch_step = 2;
  }
  MultiViewOptions o = all_samples();
  o.double_precision = true;
  o.patch_step = patch_step;
  // Wrong geometry so that the loss and its gradient are not at their minimum.
  splat::ForwardOutput m = s.ref.maps;
  for (std::size_t i = 0; i < m.distance.pixel_count(); ++i) {
    m.distance.data()[i] *= 1.04f;
    m.normal.data()[3 * i] += 0.03f;
  }
  const auto base = photometric(s, m, o).value();
  REQUIRE(base.counts.used > 500);
  const std::size_t used = base.counts.used;
  const GradientMaps grads = gradient_maps(base, 64, 48);
  double worst = 0;
  int checked = 0;
  for (std::size_t k = 0; k < 10; ++k) {
    const int idx = base.used_centres[k * (used - 1) / 9];
    const int x = idx % 64, y = idx / 64;
    for (int c = 0; c < 4; ++c) {
      float& v = c < 3 ? m.normal.at(x, y, c) : m.distance.at(x, y);
      const float v0 = v;
      const double step = 1e-5 * std::max(1.0, std::abs(static_cast<double>(v0)));
      const float vp = static_cast<float>(v0 + step), vm = static_cast<float>(v0 - step);
      v = vp;
      const auto lp = photometric(s, m, o).value();
      v = vm;
      const auto lm = photometric(s, m, o).value();
      v = v0;
      REQUIRE(lp.counts.used == used);
      REQUIRE(lm.counts.used == used);
      // The step the float map really took, in double.
      const double fd = (lp.value - lm.value) / (static_cast<double>(vp) - vm);
      const double an = c < 3 ? grads.normal.at(x, y, c) : grads.distance.at(x, y);
      const double rel = std::abs(fd - an) / std::max({std::abs(fd), std::abs(an), 1e-9});
      worst = std::max(worst, rel);
      ++checked;
      CHECK_MESSAGE(rel < 1e-5, "pixel " << x << "," << y << " param " << c << " fd " << fd
                                         << " analytic " << an);
    }
  }
  MESSAGE("photometric gradient: worst relative error " << worst << " over " << checked
                                                        << " entries");
  // Pixels that are not used centres get no gradient.
  std::vector<std::uint8_t> is_used(64 * 48, 0);
  for (int i : base.used_centres) is_used[static_cast<std::size_t>(i)] = 1;
  for (std::size_t i = 0; i < is_used.size(); ++i)
    if (!is_used[i]) REQUIRE(grads.distance.data()[i] == 0.f);
}

TEST_CASE("train/multiview: the float path matches the double path") {
  const Scene s = make_scene(160, 120, 150);
  // Wrong geometry (the loss away from its minimum, every NCC below 1) and both masks, so that
  // every status occurs; the default thresholds.
  splat::ForwardOutput m = s.ref.maps;
  for (std::size_t i = 0; i < m.distance.pixel_count(); ++i) {
    m.distance.data()[i] *= 1.03f;
    m.normal.data()[3 * i + 1] -= 0.02f;
  }
  ImageU8 ref_mask(160, 120, 1, 0), nb_mask(160, 120, 1, 0);
  for (int y = 40; y < 70; ++y)
    for (int x = 30; x < 60; ++x) ref_mask.at(x, y) = 1, nb_mask.at(x + 60, y + 10) = 1;
  MultiViewOptions o;
  o.sample_share = 1;  // every candidate
  o.threads = 2;
  SUBCASE("dense patch") {
    o.patch_step = 1;
  }
  SUBCASE("sparse patch, step 2") {
    o.patch_step = 2;
  }
  const auto f = photometric(s, m, o, &ref_mask, &nb_mask).value();
  o.double_precision = true;
  const auto d = photometric(s, m, o, &ref_mask, &nb_mask).value();
  REQUIRE(d.counts.used > 5000);
  CHECK(d.counts.masked > 100);
  CHECK(d.counts.outside > 100);
  // The same decisions (the float warp could in principle move a point across an image edge or a
  // mask tap; on this scene none does), the same mean within float rounding.
  CHECK(f.counts.sampled == d.counts.sampled);
  CHECK(f.counts.outside == d.counts.outside);
  CHECK(f.counts.masked == d.counts.masked);
  CHECK(f.counts.low_variance == d.counts.low_variance);
  CHECK(f.counts.poor_match == d.counts.poor_match);
  REQUIRE(f.used_centres == d.used_centres);
  CHECK(std::abs(f.value - d.value) <= 1e-5 * d.value);
  // Per entry, relative to the largest entry of its map (an entry near 0 has no relative error
  // to speak of).
  const auto worst = [](const ImageF& a, const ImageF& b) {
    double peak = 0, err = 0;
    for (std::size_t i = 0; i < b.data().size(); ++i) {
      peak = std::max(peak, std::abs(static_cast<double>(b.data()[i])));
      err = std::max(err, std::abs(static_cast<double>(a.data()[i]) - b.data()[i]));
    }
    return err / peak;
  };
  const GradientMaps fg = gradient_maps(f, 160, 120), dg = gradient_maps(d, 160, 120);
  const double en = worst(fg.normal, dg.normal);
  const double ed = worst(fg.distance, dg.distance);
  CHECK(en < 1e-4);
  CHECK(ed < 1e-4);
  MESSAGE("float vs double: " << f.counts.used << " used, loss " << f.value << " vs " << d.value
                              << ", gradient error / peak " << en << " (N), " << ed << " (D)");
}

TEST_CASE("train/multiview: the loss equals a brute-force NCC over the patch's points") {
  // Independent of the kernel: each used centre's patch points (dense, or every other pixel over
  // the same 11×11 footprint: offsets ±1, ±3, ±5), warped with the centre's plane homography,
  // the neighbour's grey value bilinearly at each, NCC of the two point sets, weighted by
  // 1 / (1 + e) with e from reprojection_error_map; mean over the used centres.
  const Scene s = make_scene(64, 48, 60);
  MultiViewOptions o = all_samples();
  o.double_precision = true;
  std::vector<int> offsets;
  SUBCASE("dense patch") {
    o.patch_step = 1;
    for (int k = -5; k <= 5; ++k) offsets.push_back(k);
  }
  SUBCASE("sparse patch, step 2") {
    o.patch_step = 2;
    offsets = {-5, -3, -1, 1, 3, 5};
  }
  SUBCASE("sparse patch, step 3") {
    o.patch_step = 3;
    offsets = {-5, -2, 1, 4};
  }
  splat::ForwardOutput m = s.ref.maps;
  for (std::size_t i = 0; i < m.distance.pixel_count(); ++i) m.distance.data()[i] *= 1.03f;
  const auto r = photometric(s, m, o).value();
  REQUIRE(r.counts.used > 300);
  const ImageF e =
      reprojection_error_map(s.ref.camera, m.depth, s.nb.camera, s.nb.maps.depth).value();
  const auto grey = [](const ImageF& img, int x, int y) {
    return 0.299 * img.at(x, y, 0) + 0.587 * img.at(x, y, 1) + 0.114 * img.at(x, y, 2);
  };
  double sum = 0;
  for (const int idx : r.used_centres) {
    const int x = idx % 64, y = idx / 64;
    const Vec3 N(m.normal.at(x, y, 0), m.normal.at(x, y, 1), m.normal.at(x, y, 2));
    const Mat3 H = plane_homography(s.ref.camera, s.nb.camera, N, m.distance.at(x, y));
    std::vector<double> a, b;
    for (const int dy : offsets)
      for (const int dx : offsets) {
        a.push_back(grey(s.ref.image, x + dx, y + dy));
        const Vec2 p = warp(H, x + 0.5 + dx, y + 0.5 + dy);
        const double u = p.x() - 0.5, v = p.y() - 0.5;
        const int x0 = std::min(static_cast<int>(std::floor(u)), 62);
        const int y0 = std::min(static_cast<int>(std::floor(v)), 46);
        const double fx = u - x0, fy = v - y0;
        b.push_back(
            (1 - fy) * ((1 - fx) * grey(s.nb.image, x0, y0) + fx * grey(s.nb.image, x0 + 1, y0)) +
            fy * ((1 - fx) * grey(s.nb.image, x0, y0 + 1) + fx * grey(s.nb.image, x0 + 1, y0 + 1)));
      }
    const double n = static_cast<double>(a.size());
    double ma = 0, mb = 0;
    for (std::size_t k = 0; k < a.size(); ++k) ma += a[k] / n, mb += b[k] / n;
    double saa = 0, sbb = 0, sab = 0;
    for (std::size_t k = 0; k < a.size(); ++k) {
      saa += (a[k] - ma) * (a[k] - ma);
      sbb += (b[k] - mb) * (b[k] - mb);
      sab += (a[k] - ma) * (b[k] - mb);
    }
    sum += (1 - sab / std::sqrt(saa * sbb)) / (1 + e.at(x, y));
  }
  const double expected = sum / static_cast<double>(r.used_centres.size());
  MESSAGE("step " << o.patch_step << ": " << r.counts.used << " used, loss " << r.value
                  << ", brute force " << expected);
  CHECK(std::abs(r.value - expected) <= 1e-7 * expected);
}

TEST_CASE("train/multiview: masked reference and neighbour pixels are never used") {
  const Scene s = make_scene(64, 48, 60);
  const MultiViewOptions o = all_samples();
  const int half = o.patch_size / 2;
  const auto plain = photometric(s, s.ref.maps, o).value();

  // Reference mask: a block; no used centre's patch may cover it.
  ImageU8 ref_mask(64, 48, 1, 0);
  for (int y = 15; y < 30; ++y)
    for (int x = 20; x < 34; ++x) ref_mask.at(x, y) = 255;
  const auto rm = photometric(s, s.ref.maps, o, &ref_mask).value();
  std::size_t expected = 0;
  for (int i : plain.used_centres) {
    const int x = i % 64, y = i / 64;
    expected += !(x + half >= 20 && x - half < 34 && y + half >= 15 && y - half < 30);
  }
  CHECK(rm.counts.used == expected);
  CHECK(rm.counts.used < plain.counts.used);
  for (int i : rm.used_centres) {
    const int x = i % 64, y = i / 64;
    CHECK_FALSE((x + half >= 20 && x - half < 34 && y + half >= 15 && y - half < 30));
  }
  const GradientMaps rg = gradient_maps(rm, 64, 48);
  for (int y = 15; y < 30; ++y)
    for (int x = 20; x < 34; ++x) REQUIRE(rg.distance.at(x, y) == 0.f);

  // Neighbour mask: samples whose warped patch reads a masked pixel drop out, the others stay.
  ImageU8 nb_mask(64, 48, 1, 0);
  for (int y = 10; y < 20; ++y)
    for (int x = 30; x < 40; ++x) nb_mask.at(x, y) = 255;
  const auto nm = photometric(s, s.ref.maps, o, nullptr, &nb_mask).value();
  std::vector<int> kept;
  for (int i : plain.used_centres)
    if (!patch_touches(s, s.ref.maps, nb_mask, i % 64, i / 64, half)) kept.push_back(i);
  CHECK(nm.used_centres == kept);
  CHECK(nm.counts.masked == plain.counts.used - kept.size());
  CHECK(nm.counts.masked > 50);
  MESSAGE("used: " << plain.counts.used << " unmasked, " << rm.counts.used
                   << " with the reference mask, " << nm.counts.used << " with the neighbour mask");
}

TEST_CASE("train/multiview: an occluder in the neighbour depth excludes samples via e") {
  const Scene s = make_scene(64, 48, 60);
  MultiViewOptions o = all_samples();
  const ImageF depth = occluded_neighbour_depth(s);
  const auto plain = photometric(s, s.ref.maps, o).value();
  const auto occ = photometric(s, s.ref.maps, o, nullptr, nullptr, &depth).value();
  CHECK(plain.counts.occluded == 0);
  CHECK(occ.counts.occluded > 200);
  CHECK(occ.counts.used + occ.counts.occluded == plain.counts.used);
  // No used centre projects (with the true reference depth) into the occluder.
  for (int i : occ.used_centres) {
    const int x = i % 64, y = i / 64;
    const double z = s.ref.maps.depth.at(x, y);
    const Vec3 X = s.ref.camera.cam_from_world.inverse() *
                   (z * (s.ref.camera.intrinsics.K().inverse() * Vec3(x + 0.5, y + 0.5, 1)));
    const Vec3 p = s.nb.camera.project(X);
    CHECK_FALSE((p.x() > 19 && p.x() < 39 && p.y() > 13 && p.y() < 35));
  }
  // The same samples come back when the threshold allows any error.
  o.max_reprojection_error_px = 1e9;
  const auto loose = photometric(s, s.ref.maps, o, nullptr, nullptr, &depth).value();
  CHECK(loose.counts.occluded == 0);
  CHECK(loose.counts.used == plain.counts.used);
}

TEST_CASE("train/multiview: sampling is seeded and results do not depend on the thread count") {
  const Scene s = make_scene(160, 120, 150);
  MultiViewOptions o;
  o.max_samples = 5000;
  o.sample_share = 1;
  splat::ForwardOutput m = s.ref.maps;
  for (std::size_t i = 0; i < m.distance.pixel_count(); ++i) m.distance.data()[i] *= 1.03f;
  o.threads = 1;
  const auto a = photometric(s, m, o).value();
  o.threads = 2;
  const auto b = photometric(s, m, o).value();
  const auto c = photometric(s, m, o, nullptr, nullptr, nullptr, 8).value();
  REQUIRE(a.counts.reference_valid > 5000);
  CHECK(a.counts.sampled == 5000);
  // The draw reprojects only as many valid pixels as it needs for 5,000 candidates.
  CHECK(a.counts.candidates >= 5000);
  CHECK(a.counts.examined < a.counts.reference_valid);
  CHECK(a.counts.examined == a.counts.unprojectable + a.counts.occluded + a.counts.candidates);
  CHECK(a.counts.used > 4000);
  CHECK(a.value == b.value);  // bit-exact
  CHECK(a.used_centres == b.used_centres);
  CHECK(a.grad_normal == b.grad_normal);
  CHECK(a.grad_distance == b.grad_distance);
  CHECK(a.used_centres != c.used_centres);  // another seed draws other pixels
  // Without replacement: all drawn centres distinct.
  CHECK(std::set<int>(a.used_centres.begin(), a.used_centres.end()).size() == a.counts.used);
  // The pixel share caps the draw where it is below max_samples: ⌈0.1 · 160 · 120⌉ = 1,920.
  o.sample_share = 0.1;
  const auto shared = photometric(s, m, o).value();
  CHECK(shared.counts.reference_valid == a.counts.reference_valid);
  CHECK(shared.counts.sampled == 1920);
  o.sample_share = 0.5;  // 9,600 > max_samples: the count cap decides
  CHECK(photometric(s, m, o).value().counts.sampled == 5000);

  const auto ga = multiview_geometric_loss(s.ref.camera, m, nullptr, s.nb.camera, s.nb.maps.depth,
                                           {.threads = 1})
                      .value();
  const auto gb = multiview_geometric_loss(s.ref.camera, m, nullptr, s.nb.camera, s.nb.maps.depth,
                                           {.threads = 2})
                      .value();
  CHECK(ga.value == gb.value);
  CHECK(ga.grad_reference_depth == gb.grad_reference_depth);
  CHECK(ga.grad_neighbour_depth == gb.grad_neighbour_depth);
}

TEST_CASE("train/multiview: the draw is a uniform subset of the candidates") {
  // An occluder in the neighbour makes a block of valid pixels non-candidates, so a draw that
  // took valid pixels, or the first candidates in memory order, would show here.
  const Scene s = make_scene(64, 48, 60);
  MultiViewOptions o = all_samples();
  const ImageF depth = occluded_neighbour_depth(s);
  const auto all = photometric(s, s.ref.maps, o, nullptr, nullptr, &depth).value();
  REQUIRE(all.counts.examined == all.counts.reference_valid);  // at most cap: every one tested
  REQUIRE(all.counts.occluded > 200);
  // A drawn candidate is used or not by its own pixel alone, so a draw's used centres are a
  // subset of `all`'s, each drawn with probability cap / candidates.
  const std::size_t n = all.counts.candidates;
  std::vector<int> hits(64 * 48, 0);
  std::vector<std::uint8_t> candidate(64 * 48, 0);
  for (int i : all.used_centres) candidate[static_cast<std::size_t>(i)] = 1;
  o.max_samples = n / 4;
  const int draws = 400;
  for (int seed = 1; seed <= draws; ++seed) {
    const auto r =
        photometric(s, s.ref.maps, o, nullptr, nullptr, &depth, static_cast<std::uint64_t>(seed))
            .value();
    REQUIRE(r.counts.sampled == n / 4);
    REQUIRE(r.counts.examined < r.counts.reference_valid);
    for (int i : r.used_centres) {
      REQUIRE(candidate[static_cast<std::size_t>(i)]);
      ++hits[static_cast<std::size_t>(i)];
    }
  }
  // Every candidate is drawn with probability p = (n / 4) / n ≈ 1/4: the hit rate of each
  // quadrant of the image (hundreds of candidates each, 100 expected hits per candidate) within
  // 4 % of p, and no candidate far from it (binomial(400, 1/4): mean 100, sd 8.7).
  const double p = static_cast<double>(n / 4) / static_cast<double>(n);
  double worst_quadrant = 0;
  int lo = draws, hi = 0;
  for (int q = 0; q < 4; ++q) {
    double sum = 0, count = 0;
    for (int y = (q / 2) * 24; y < (q / 2 + 1) * 24; ++y)
      for (int x = (q % 2) * 32; x < (q % 2 + 1) * 32; ++x) {
        const std::size_t i = static_cast<std::size_t>(y) * 64 + x;
        if (!candidate[i]) continue;
        sum += hits[i], ++count;
        lo = std::min(lo, hits[i]), hi = std::max(hi, hits[i]);
      }
    REQUIRE(count > 100);
    const double rate = sum / count / draws;
    worst_quadrant = std::max(worst_quadrant, std::abs(rate - p) / p);
  }
  CHECK(worst_quadrant < 0.04);
  CHECK(lo > 50);
  CHECK(hi < 150);
  MESSAGE("uniform draw: " << n << " candidates, quadrant rates within " << 100 * worst_quadrant
                           << " % of p, hits per candidate " << lo << ".." << hi
                           << " (expected 100)");
}

TEST_CASE("train/multiview: geometric loss gradient matches central differences") {
  const Scene s = make_scene(64, 48, 60);
  // A neighbour depth that disagrees a little with the truth, so that e ≈ 0.05–0.3 px.
  ImageF nb_depth = s.nb.maps.depth;
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x)
      nb_depth.at(x, y) *= static_cast<float>(1 + 0.008 * std::sin(0.21 * x + 0.13 * y));
  splat::ForwardOutput m = s.ref.maps;
  const MultiViewOptions o{.threads = 2};
  const auto run = [&]() {
    return multiview_geometric_loss(s.ref.camera, m, nullptr, s.nb.camera, nb_depth, o).value();
  };
  const auto base = run();
  REQUIRE(base.used > 1500);
  const double n = static_cast<double>(base.used);
  MESSAGE("geometric loss " << base.value << " over " << base.used << " pixels");
  CHECK(base.value > 0);
  // The analytic gradient holds w = exp(−e) constant; the finite difference of the returned value
  // does not. For the reference depth one term moves: d(w e)/dZ = (1 − e) w de/dZ.
  double worst_ref = 0;
  for (int k = 0; k < 12; ++k) {
    const int x = 5 + (k * 37) % 54, y = 4 + (k * 23) % 40;
    float& v = m.depth.at(x, y);
    const float v0 = v;
    const float vp = v0 * (1 + 1e-4f), vm = v0 * (1 - 1e-4f);
    v = vp;
    const double lp = run().value;
    v = vm;
    const double lm = run().value;
    v = v0;
    const double e = base.error.at(x, y);
    const double fd = (lp - lm) / (static_cast<double>(vp) - vm) / (1 - e);
    const double an = base.grad_reference_depth.at(x, y);
    const double rel = std::abs(fd - an) / std::max({std::abs(fd), std::abs(an), 1e-12});
    worst_ref = std::max(worst_ref, rel);
    CHECK_MESSAGE(rel < 1e-5, "ref pixel " << x << "," << y << " fd " << fd << " an " << an);
  }
  // For a neighbour depth tap several reference pixels move; rebuild the frozen-weight loss
  // Σ w_i e_i / n from the returned error maps.
  double worst_nb = 0;
  for (int k = 0; k < 12; ++k) {
    const int x = 8 + (k * 29) % 48, y = 6 + (k * 17) % 36;
    float& v = nb_depth.at(x, y);
    const float v0 = v;
    const float vp = v0 * (1 + 2e-4f), vm = v0 * (1 - 2e-4f);
    v = vp;
    const auto lp = run();
    v = vm;
    const auto lm = run();
    v = v0;
    REQUIRE(lp.used == base.used);
    REQUIRE(lm.used == base.used);
    double diff = 0;
    for (std::size_t i = 0; i < base.error.pixel_count(); ++i) {
      const double e0 = base.error.data()[i];
      diff += std::exp(-e0) * (static_cast<double>(lp.error.data()[i]) - lm.error.data()[i]);
    }
    const double fd = diff / n / (static_cast<double>(vp) - vm);
    const double an = base.grad_neighbour_depth.at(x, y);
    const double rel = std::abs(fd - an) / std::max({std::abs(fd), std::abs(an), 1e-12});
    worst_nb = std::max(worst_nb, rel);
    CHECK_MESSAGE(rel < 1e-4, "nb pixel " << x << "," << y << " fd " << fd << " an " << an);
  }
  MESSAGE("geometric gradient: worst relative error " << worst_ref << " (reference depth), "
                                                      << worst_nb << " (neighbour depth)");
}

TEST_CASE("train/multiview: inputs are validated") {
  const Scene s = make_scene(32, 24, 30);
  Rng rng(1);
  MultiViewOptions o;
  o.patch_size = 10;
  CHECK(multiview_photometric_loss({s.ref.camera, s.ref.image}, s.ref.maps,
                                   {s.nb.camera, s.nb.image}, s.nb.maps.depth, rng, o)
            .error()
            .code() == ErrorCode::kInvalidArgument);
  for (const int step : {0, -1, 11, 12}) {
    MultiViewOptions bad;
    bad.patch_step = step;  // 1..patch_size − 1
    CHECK(bad.validate().error().code() == ErrorCode::kInvalidArgument);
  }
  for (const double share : {0.0, -0.1, 1.5, std::nan("")}) {
    MultiViewOptions bad;
    bad.sample_share = share;
    CHECK(bad.validate().error().code() == ErrorCode::kInvalidArgument);
  }
  const ImageF small(10, 10, 1);
  CHECK(multiview_photometric_loss({s.ref.camera, s.ref.image}, s.ref.maps,
                                   {s.nb.camera, s.nb.image}, small, rng)
            .error()
            .code() == ErrorCode::kInconsistent);
  const ImageU8 bad_mask(5, 5, 1);
  CHECK(multiview_photometric_loss({s.ref.camera, s.ref.image, &bad_mask}, s.ref.maps,
                                   {s.nb.camera, s.nb.image}, s.nb.maps.depth, rng)
            .error()
            .code() == ErrorCode::kInconsistent);
}

TEST_CASE("train/multiview: timing of 102400 11x11 samples at 400x300") {
  const Scene s = make_scene(400, 300, 380);
  MultiViewOptions o;
  o.sample_share = 1;  // PGSR's 102,400 (the default share draws 25,600 at this size)
  o.threads = 2;
  SUBCASE("dense patch") {
    o.patch_step = 1;
  }
  SUBCASE("sparse patch, step 2") {
    o.patch_step = 2;
  }
  double best_ms = 1e30;
  MultiViewCounts counts;
  double value = 0;
  for (int rep = 0; rep < 3; ++rep) {  // best of 3: the machine may be shared
    Rng rng(3);
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = multiview_photometric_loss({s.ref.camera, s.ref.image}, s.ref.maps,
                                              {s.nb.camera, s.nb.image}, s.nb.maps.depth, rng, o)
                       .value();
    best_ms = std::min(
        best_ms,
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    counts = r.counts;
    value = r.value;
  }
  CHECK(counts.sampled == 102400);
  MESSAGE("photometric loss, patch step "
          << o.patch_step << ": " << best_ms << " ms (best of 3) for " << counts.sampled
          << " samples (" << counts.used << " used, loss " << std::setprecision(17) << value
          << "), 2 threads");
}
