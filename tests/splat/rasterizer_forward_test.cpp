// Forward pass of the CPU rasterizer: analytic single-Gaussian values, planar depth, culling, and
// agreement with the brute-force double-precision reference renderer.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include "mvgsr/splat/cpu_rasterizer.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/splat/reference.h"
#include "splat/scenes.h"

using namespace mvgsr;
using namespace mvgsr::splat;
using namespace mvgsr::test;

namespace {

/// Camera at the world origin looking down +z (so camera space = world space).
Camera axis_camera(int w, int h, double f, double cx, double cy) {
  Camera cam;
  cam.intrinsics = {w, h, f, f, cx, cy};
  return cam;
}

GaussianSet single(const Vec3& mean, const Vec3& log_scale, const Eigen::Quaterniond& q,
                   double opacity, const Vec3& color) {
  GaussianSet g;
  g.sh_degree = 0;
  g.resize(1);
  for (int k = 0; k < 3; ++k) {
    g.means[k] = static_cast<float>(mean[k]);
    g.log_scales[k] = static_cast<float>(log_scale[k]);
    g.sh[k] = static_cast<float>((color[k] - 0.5) / kShC0);
  }
  g.quats = {static_cast<float>(q.w()), static_cast<float>(q.x()), static_cast<float>(q.y()),
             static_cast<float>(q.z())};
  g.opacity_logits[0] = static_cast<float>(std::log(opacity / (1 - opacity)));
  return g;
}

struct MapDiff {
  double max_abs = 0;
  int over = 0;  // entries above the tolerance
};

MapDiff compare(const ImageF& a, const std::vector<double>& ref, double tol, double rel = 0) {
  MapDiff d;
  REQUIRE(a.data().size() == ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const double e = std::abs(a.data()[i] - ref[i]);
    d.max_abs = std::max(d.max_abs, e);
    if (e > tol + rel * std::abs(ref[i])) ++d.over;
  }
  return d;
}

}  // namespace

TEST_CASE("splat/rasterizer: isotropic Gaussian matches the EWA formula with 0.3 px dilation") {
  // Centre on a pixel centre; σ = 0.05 at z = 2 with f = 40 → 1 px, so Σ2d = (1 + 0.3) I.
  const Camera cam = axis_camera(41, 33, 40.0, 20.5, 16.5);
  const GaussianSet g = single(Vec3(0, 0, 2), Vec3::Constant(std::log(0.05)),
                               Eigen::Quaterniond::Identity(), 0.8, Vec3(0.9, 0.4, 0.1));
  auto rast = make_rasterizer(Backend::kCpu).value();
  const ForwardOutput out = rast->forward(g, cam, RenderOptions{}).value();
  const double var = 1.0 + kDilation;
  for (const auto& [dx, dy] : {std::pair{0, 0}, {1, 0}, {0, 2}, {2, 2}, {3, 1}}) {
    const double r2 = dx * dx + dy * dy;
    const double expected = r2 > 9 * var ? 0.0 : 0.8 * std::exp(-0.5 * r2 / var);
    CAPTURE(dx);
    CAPTURE(dy);
    CHECK(out.alpha.at(20 + dx, 16 + dy) == doctest::Approx(expected).epsilon(1e-5));
    CHECK(out.rgb.at(20 + dx, 16 + dy, 0) == doctest::Approx(0.9 * expected).epsilon(1e-5));
    // Expected depth and distance are unnormalised blends: z·α and d·α (the normal faces −z).
    CHECK(out.expected_depth.at(20 + dx, 16 + dy) == doctest::Approx(2.0 * expected).epsilon(1e-5));
  }
  // Outside the 3σ ellipse: nothing (4 px > 3·sqrt(1.3) = 3.42 px).
  CHECK(out.alpha.at(24, 16) == 0.0f);
  CHECK(out.alpha.at(20, 12) == 0.0f);
  // 3DGS's radius: λ1 = mid + sqrt(max(0.1, mid² − det)) = 1.3 + sqrt(0.1) here.
  CHECK(out.radius[0] == static_cast<float>(std::ceil(3 * std::sqrt(var + std::sqrt(0.1)))));
  CHECK(out.visible[0] == 1);
  CHECK(out.max_weight[0] == doctest::Approx(0.8).epsilon(1e-5));
  CHECK(out.counters.visible == 1);
}

TEST_CASE(
    "splat/rasterizer: planar depth is the ray-plane intersection and normals face the camera") {
  // A tilted plane n·p = d tiled with flat Gaussians lying in it; the camera looks at its back side
  // for half the Gaussians' stored orientation (their normals are flipped to face the camera).
  const Camera cam = axis_camera(64, 48, 50.0, 32.3, 23.8);
  const Vec3 n = Vec3(0.3, -0.2, -1.0).normalized();  // towards the camera
  const double d = 2.5;  // plane: −n·p = d ⇒ points p = −d n + tangent
  const Eigen::Quaterniond q = Eigen::Quaterniond::FromTwoVectors(Vec3::UnitZ(), n);
  GaussianSet g;
  g.sh_degree = 0;
  Rng rng(3);
  for (int iy = -12; iy <= 12; ++iy)
    for (int ix = -14; ix <= 14; ++ix) {
      const Vec3 t1 = q * Vec3::UnitX(), t2 = q * Vec3::UnitY();
      const Vec3 p = -d * n + 0.12 * ix * t1 + 0.12 * iy * t2;
      // Normal axis is z of the Gaussian frame; flip half of them (the renderer must face them).
      const Eigen::Quaterniond qi =
          (ix + iy) % 2 == 0 ? q : q * Eigen::AngleAxisd(M_PI, Vec3::UnitX());
      GaussianSet one = single(p, Vec3(std::log(0.08), std::log(0.07), std::log(0.001)), qi, 0.9,
                               Vec3(0.5, 0.5, 0.5));
      const std::size_t i = g.size();
      g.resize(i + 1);
      std::copy(one.means.begin(), one.means.end(), g.means.begin() + 3 * i);
      std::copy(one.log_scales.begin(), one.log_scales.end(), g.log_scales.begin() + 3 * i);
      std::copy(one.quats.begin(), one.quats.end(), g.quats.begin() + 4 * i);
      g.opacity_logits[i] = one.opacity_logits[0];
      std::copy(one.sh.begin(), one.sh.end(), g.sh.begin() + 3 * i);
    }
  auto rast = make_rasterizer(Backend::kCpu).value();
  const ForwardOutput out = rast->forward(g, cam, RenderOptions{}).value();
  int checked = 0;
  for (int y = 8; y < 40; ++y)
    for (int x = 8; x < 56; ++x) {
      const float a = out.alpha.at(x, y);
      if (a < 0.5f) continue;
      const Vec3 ray((x + 0.5 - 32.3) / 50.0, (y + 0.5 - 23.8) / 50.0, 1.0);
      const double z = d / -n.dot(ray);  // −n·(z ray) = d
      CHECK(out.depth.at(x, y) == doctest::Approx(z).epsilon(1e-4));
      const Vec3 nm(out.normal.at(x, y, 0), out.normal.at(x, y, 1), out.normal.at(x, y, 2));
      CHECK((nm / a - n).norm() < 1e-4);
      CHECK(out.distance.at(x, y) / a == doctest::Approx(d).epsilon(1e-4));
      ++checked;
    }
  CHECK(checked > 1000);
}

TEST_CASE("splat/rasterizer: culls behind the near plane and outside the frustum") {
  const Camera cam = axis_camera(48, 32, 40.0, 24, 16);
  GaussianSet g;
  g.sh_degree = 0;
  const auto add = [&](const Vec3& p, double s) {
    const GaussianSet one = single(p, Vec3(std::log(s), std::log(s * 0.9), std::log(s * 0.5)),
                                   Eigen::Quaterniond::Identity(), 0.9, Vec3(1, 1, 1));
    const std::size_t i = g.size();
    g.resize(i + 1);
    std::copy(one.means.begin(), one.means.end(), g.means.begin() + 3 * i);
    std::copy(one.log_scales.begin(), one.log_scales.end(), g.log_scales.begin() + 3 * i);
    std::copy(one.quats.begin(), one.quats.end(), g.quats.begin() + 4 * i);
    g.opacity_logits[i] = one.opacity_logits[0];
    std::copy(one.sh.begin(), one.sh.end(), g.sh.begin() + 3 * i);
  };
  add(Vec3(0, 0, 0.15), 0.05);     // behind the near plane (0.2)
  add(Vec3(0, 0, -1.0), 0.05);     // behind the camera
  add(Vec3(5, 0, 2.0), 0.05);      // far right, outside the image
  add(Vec3(0, -4, 2.0), 0.05);     // far above
  add(Vec3(0.2, 0.1, 2.0), 0.05);  // visible
  auto rast = make_rasterizer(Backend::kCpu).value();
  RenderOptions opt;
  opt.background = Eigen::Vector3f(0.1f, 0.2f, 0.3f);
  const ForwardOutput out = rast->forward(g, cam, opt).value();
  for (int i = 0; i < 4; ++i) {
    CAPTURE(i);
    CHECK(out.visible[i] == 0);
    CHECK(out.radius[i] == 0.0f);
    CHECK(out.max_weight[i] == 0.0f);
  }
  CHECK(out.visible[4] == 1);
  CHECK(out.counters.visible == 1);
  // Background shows where nothing is drawn.
  CHECK(out.rgb.at(0, 0, 0) == doctest::Approx(0.1));
  CHECK(out.rgb.at(0, 0, 2) == doctest::Approx(0.3));
  CHECK(out.alpha.at(0, 0) == 0.0f);
  CHECK(out.depth.at(0, 0) == 0.0f);
  // A larger near plane culls the visible one too.
  opt.near_plane = 2.5f;
  const ForwardOutput far = rast->forward(g, cam, opt).value();
  CHECK(far.visible[4] == 0);
  CHECK(far.alpha.at(24 + 4, 16 + 2) == 0.0f);
}

TEST_CASE("splat/rasterizer: forward matches the brute-force reference renderer") {
  // 300 Gaussians at 70×50 (5×4 tiles, partial edge tiles): random footprints, some at tile
  // borders, some near the near plane, tiny/huge scales, nearly transparent ones.
  const Camera cam = test_camera(70, 50);
  GaussianSet g = random_scene(cam, 220, 11);
  Rng rng(12);
  for (int i = 0; i < 20; ++i)  // on tile borders
    add_gaussian(g, cam,
                 {cam_point(cam, 16.0 * rng.uniform_int(1, 4), 16.0 * rng.uniform_int(1, 3),
                            rng.uniform(2, 3)),
                  distinct_log_scales(rng, -3.5, -2.5, 0.1), random_rotation(rng), 0.7},
                 rng);
  for (int i = 0; i < 20; ++i)  // close to the near plane, partly behind it
    add_gaussian(g, cam,
                 {cam_point(cam, rng.uniform(0, 70), rng.uniform(0, 50), rng.uniform(0.21, 0.4)),
                  distinct_log_scales(rng, -3.5, -2.0, 0.2), random_rotation(rng), 0.6},
                 rng);
  for (int i = 0; i < 15; ++i)  // tiny and huge
    add_gaussian(g, cam,
                 {cam_point(cam, rng.uniform(0, 70), rng.uniform(0, 50), rng.uniform(2, 5)),
                  distinct_log_scales(rng, i % 2 ? -9.0 : 0.5, i % 2 ? -8.0 : 1.5, 0.05),
                  random_rotation(rng), i % 2 ? 0.9 : 0.15},
                 rng);
  for (int i = 0; i < 25; ++i)  // nearly transparent
    add_gaussian(
        g, cam,
        {cam_point(cam, rng.uniform(0, 70), rng.uniform(0, 50), rng.uniform(1.5, 4)),
         distinct_log_scales(rng, -3.0, -2.0, 0.1), random_rotation(rng), rng.uniform(0.004, 0.03)},
        rng);
  for (int i = 0; i < 6; ++i)  // culled: behind the near plane or the camera, or off-image
    add_gaussian(
        g, cam,
        {cam_point(cam, i < 3 ? 35.0 : -300.0, 25, i < 2 ? 0.1 + 0.05 * i : (i < 3 ? -1.0 : 2.0)),
         distinct_log_scales(rng, -3.0, -2.0, 0.1), random_rotation(rng), 0.8},
        rng);
  RenderOptions opt;
  opt.background = Eigen::Vector3f(0.3f, 0.6f, 0.1f);
  opt.threads = 2;
  auto rast = make_rasterizer(Backend::kCpu).value();
  const ForwardOutput out = rast->forward(g, cam, opt).value();
  const ReferenceImage ref = render_reference(ReferenceGaussians::from(g), cam, opt).value();
  // Tolerances: float vs double accumulation over ≤ ~60 blended Gaussians and the fast exp2
  // (1.6e-7 relative) give errors near 1e-6; 2e-5 leaves room but catches any real mistake
  // (a wrong pixel centre, dilation or order shifts values by ≥ 1e-3). No entry may exceed it
  // (the fixed seed keeps every pair away from the α = 1/255 and 3σ thresholds).
  const MapDiff rgb = compare(out.rgb, ref.rgb, 2e-5);
  const MapDiff alpha = compare(out.alpha, ref.alpha, 2e-5);
  const MapDiff normal = compare(out.normal, ref.normal, 2e-5);
  const MapDiff dist = compare(out.distance, ref.distance, 2e-5, 1e-5);
  const MapDiff ez = compare(out.expected_depth, ref.expected_depth, 2e-5, 1e-5);
  const MapDiff depth = compare(out.depth, ref.depth, 1e-5, 2e-5);
  MESSAGE("max |Δ| rgb " << rgb.max_abs << " alpha " << alpha.max_abs << " normal "
                         << normal.max_abs << " distance " << dist.max_abs << " exp.depth "
                         << ez.max_abs << " depth " << depth.max_abs);
  CHECK(rgb.over == 0);
  CHECK(alpha.over == 0);
  CHECK(normal.over == 0);
  CHECK(dist.over == 0);
  CHECK(ez.over == 0);
  CHECK(depth.over == 0);
  int radius_mismatch = 0, visible_mismatch = 0;
  double max_w = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    visible_mismatch += out.visible[i] != ref.visible[i];
    radius_mismatch += out.radius[i] != static_cast<float>(ref.radius[i]);
    max_w = std::max(max_w, std::abs(out.max_weight[i] - ref.max_weight[i]));
  }
  CHECK(visible_mismatch == 0);
  CHECK(radius_mismatch == 0);
  CHECK(max_w < 2e-5);
  // The scene exercises what it should.
  int culled = 0;
  for (std::size_t i = 0; i < g.size(); ++i) culled += out.visible[i] == 0;
  CHECK(culled >= 6);
  CHECK(out.counters.evaluations > 0);
  CHECK(out.counters.traversed >= out.counters.evaluations);
}

TEST_CASE("splat/rasterizer: geometry off renders bit-identical colour and alpha") {
  const Camera cam = test_camera(50, 40);
  const GaussianSet g = random_scene(cam, 150, 5);
  auto rast = make_rasterizer(Backend::kCpu).value();
  RenderOptions opt;
  const ForwardOutput with = rast->forward(g, cam, opt).value();
  opt.geometry = false;
  const ForwardOutput without = rast->forward(g, cam, opt).value();
  CHECK(with.rgb == without.rgb);
  CHECK(with.alpha == without.alpha);
  CHECK(with.max_weight == without.max_weight);
  CHECK(without.normal.empty());
  CHECK(without.depth.empty());
}

TEST_CASE("splat/rasterizer: max_transmittance records the transmittance in front") {
  const Camera cam = test_camera(50, 40);
  const GaussianSet g = random_scene(cam, 150, 5);
  auto rast = make_rasterizer(Backend::kCpu).value();
  RenderOptions opt;
  opt.threads = 2;
  const ForwardOutput weight = rast->forward(g, cam, opt).value();
  opt.max_transmittance = true;
  const ForwardOutput seen = rast->forward(g, cam, opt).value();
  const ReferenceImage ref = render_reference(ReferenceGaussians::from(g), cam, opt).value();
  CHECK(seen.rgb == weight.rgb);  // only the statistic changes
  CHECK(seen.alpha == weight.alpha);
  double max_d = 0;
  int larger = 0, changed = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    max_d = std::max(max_d, std::abs(seen.max_weight[i] - ref.max_weight[i]));
    larger += seen.max_weight[i] + 1e-6f < weight.max_weight[i];  // T ≥ T·α must hold
    changed += seen.max_weight[i] != weight.max_weight[i];
  }
  CHECK(max_d < 2e-5);
  CHECK(larger == 0);
  CHECK(changed > 50);

  // An opaque Gaussian in front hides a small one behind it: the front one is seen with T = 1,
  // the hidden one only through the front's 1 % (α clamps at 0.99): not observed at T > 0.5.
  Rng rng(3);
  GaussianSet pair;
  pair.sh_degree = 0;
  add_gaussian(
      pair, cam,
      {cam_point(cam, 25, 20, 2.0), Vec3(-1.0, -1.1, -4), Eigen::Quaterniond::Identity(), 0.999},
      rng);
  add_gaussian(
      pair, cam,
      {cam_point(cam, 25, 20, 3.0), Vec3(-3.5, -3.6, -5), Eigen::Quaterniond::Identity(), 0.9},
      rng);
  const ForwardOutput p = rast->forward(pair, cam, opt).value();
  CHECK(p.max_weight[0] == 1.0f);
  CHECK(p.max_weight[1] < 0.05f);
  ForwardOutput scratch;
  const std::vector<Camera> cams{cam, cam};
  CHECK(count_observing_views(*rast, pair, cams, RenderOptions{}, 0.5f, scratch).value() ==
        std::vector<std::uint32_t>{2, 0});
  // The blend-weight count sees the hidden one (T·α ≈ 0.009 > 0.001).
  CHECK(count_contributing_views(*rast, pair, cams, RenderOptions{}, 0.001f, scratch).value() ==
        std::vector<std::uint32_t>{2, 2});
  // The largest blend weight over the views: the forward pass's per-view T·α maximum, taken
  // over the views. A camera turned away sees neither Gaussian and leaves the others' maximum;
  // no camera at all gives zeros.
  const ForwardOutput w = rast->forward(pair, cam, RenderOptions{}).value();
  CHECK(w.max_weight[0] > 0.9f);
  CHECK(w.max_weight[1] > 0.001f);
  CHECK(w.max_weight[1] < 0.05f);
  Camera away = cam;
  away.cam_from_world = look_at(cam.center_in_world(),
                                cam.center_in_world() - cam.view_dir_in_world(), Vec3(0, 1, 0));
  const std::vector<Camera> turned{away, cam};
  const auto largest = largest_blend_weights(*rast, pair, turned, RenderOptions{}, scratch).value();
  CHECK(largest == w.max_weight);
  CHECK(largest_blend_weights(*rast, pair, std::vector<Camera>{away}, RenderOptions{}, scratch)
            .value() == std::vector<float>{0.0f, 0.0f});
  CHECK(
      largest_blend_weights(*rast, pair, std::vector<Camera>{}, RenderOptions{}, scratch).value() ==
      std::vector<float>{0.0f, 0.0f});
}

TEST_CASE("splat/rasterizer: active SH degree and invalid inputs") {
  const Camera cam = test_camera(32, 24);
  GaussianSet g = random_scene(cam, 30, 9, 2);
  auto rast = make_rasterizer(Backend::kCpu).value();
  RenderOptions opt;
  opt.sh_degree = 3;
  auto r = rast->forward(g, cam, opt);
  REQUIRE(!r);
  CHECK(r.error().code() == ErrorCode::kInvalidArgument);
  opt.sh_degree = 0;
  const ForwardOutput deg0 = rast->forward(g, cam, opt).value();
  const ReferenceImage ref0 = render_reference(ReferenceGaussians::from(g), cam, opt).value();
  CHECK(compare(deg0.rgb, ref0.rgb, 2e-5).over == 0);
  opt = {};
  opt.near_plane = 0.0f;
  CHECK(!rast->forward(g, cam, opt));
  opt = {};
  opt.threads = -1;
  CHECK(!rast->forward(g, cam, opt));
  GaussianSet broken = g;
  broken.quats.pop_back();
  auto rb = rast->forward(broken, cam, RenderOptions{});
  REQUIRE(!rb);
  CHECK(rb.error().code() == ErrorCode::kInconsistent);
  Camera bad = cam;
  bad.intrinsics.fx = 0;
  CHECK(!rast->forward(g, bad, RenderOptions{}));
}

TEST_CASE("splat/rasterizer: statistic_ignore leaves masked pixels out of max_weight only") {
  const Camera cam = test_camera(50, 40);
  const GaussianSet g = random_scene(cam, 150, 5);
  auto rast = make_rasterizer(Backend::kCpu).value();
  // A mask over the left half and a ragged block (tiles cut mid-row and mid-column).
  ImageU8 mask(50, 40, 1);
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 50; ++x) mask.at(x, y) = x < 21 || (y > 27 && x > 33 && x < 45) ? 1 : 0;
  for (const bool observe : {false, true}) {
    for (const bool geometry : {false, true}) {
      CAPTURE(observe);
      CAPTURE(geometry);
      RenderOptions opt;
      opt.threads = 2;
      opt.max_transmittance = observe;
      opt.geometry = geometry;
      const ForwardOutput all = rast->forward(g, cam, opt).value();
      opt.statistic_ignore = &mask;
      const ForwardOutput some = rast->forward(g, cam, opt).value();
      const ReferenceImage ref = render_reference(ReferenceGaussians::from(g), cam, opt).value();
      // The images are those of the unmasked render, bit for bit.
      CHECK(some.rgb == all.rgb);
      CHECK(some.alpha == all.alpha);
      if (geometry) CHECK(some.depth == all.depth);
      double max_d = 0;
      int lowered = 0, zeroed = 0, raised = 0;
      for (std::size_t i = 0; i < g.size(); ++i) {
        max_d = std::max(max_d, std::abs(some.max_weight[i] - ref.max_weight[i]));
        raised += some.max_weight[i] > all.max_weight[i];
        lowered += some.max_weight[i] < all.max_weight[i];
        zeroed += some.max_weight[i] == 0 && all.max_weight[i] > 0;
      }
      CHECK(max_d < 2e-5);  // the reference skips the same pixels
      CHECK(raised == 0);   // a maximum over fewer pixels
      CHECK(lowered > 10);
      CHECK(zeroed > 3);  // Gaussians only left of x = 21
    }
  }
  // A Gaussian blending only into masked pixels counts in no view; one outside in both.
  Rng rng(4);
  GaussianSet two;
  two.sh_degree = 0;
  add_gaussian(
      two, cam,
      {cam_point(cam, 8, 20, 2.0), Vec3(-3.0, -3.0, -5), Eigen::Quaterniond::Identity(), 0.9}, rng);
  add_gaussian(
      two, cam,
      {cam_point(cam, 30, 12, 2.0), Vec3(-3.0, -3.0, -5), Eigen::Quaterniond::Identity(), 0.9},
      rng);
  ForwardOutput scratch;
  const std::vector<Camera> cams{cam, cam};
  const std::vector<const ImageU8*> masks{&mask, nullptr}, both{&mask, &mask};
  CHECK(count_contributing_views(*rast, two, cams, RenderOptions{}, 0.5f, scratch).value() ==
        std::vector<std::uint32_t>{2, 2});
  CHECK(count_contributing_views(*rast, two, cams, RenderOptions{}, 0.5f, scratch, masks).value() ==
        std::vector<std::uint32_t>{1, 2});
  CHECK(count_observing_views(*rast, two, cams, RenderOptions{}, 0.5f, scratch, both).value() ==
        std::vector<std::uint32_t>{0, 2});
  const auto largest =
      largest_blend_weights(*rast, two, cams, RenderOptions{}, scratch, both).value();
  CHECK(largest[0] == 0.0f);
  CHECK(largest[1] > 0.5f);
  // Wrong sizes are errors naming the problem.
  const std::vector<const ImageU8*> one{&mask};
  const auto e = count_contributing_views(*rast, two, cams, RenderOptions{}, 0.5f, scratch, one);
  REQUIRE_FALSE(e.has_value());
  CHECK(e.error().message().find("1 ignore masks for 2 cameras") != std::string::npos);
  const ImageU8 small(49, 40, 1);
  RenderOptions bad;
  bad.statistic_ignore = &small;
  const auto f = rast->forward(two, cam, bad);
  REQUIRE_FALSE(f.has_value());
  CHECK(f.error().what().find("49x40x1") != std::string::npos);
  CHECK_FALSE(render_reference(ReferenceGaussians::from(two), cam, bad).has_value());
}
