// Thread-count independence and workspace reuse: renders and gradients must be bit-identical.
#include <doctest/doctest.h>

#include <cmath>

#include "mvgsr/splat/cpu_rasterizer.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/splat/surface_gaussians.h"
#include "splat/scenes.h"

using namespace mvgsr;
using namespace mvgsr::splat;
using namespace mvgsr::test;

namespace {

MapGradients all_map_gradients(int w, int h, std::uint64_t seed) {
  MapGradients g;
  g.rgb = random_weights(w, h, 3, seed);
  g.alpha = random_weights(w, h, 1, seed + 1);
  g.normal = random_weights(w, h, 3, seed + 2);
  g.distance = random_weights(w, h, 1, seed + 3);
  g.depth = random_weights(w, h, 1, seed + 4);
  g.expected_depth = random_weights(w, h, 1, seed + 5);
  return g;
}

void check_same_maps(const ForwardOutput& a, const ForwardOutput& b) {
  CHECK(a.rgb == b.rgb);
  CHECK(a.alpha == b.alpha);
  CHECK(a.normal == b.normal);
  CHECK(a.distance == b.distance);
  CHECK(a.depth == b.depth);
  CHECK(a.expected_depth == b.expected_depth);
}

void check_same(const ForwardOutput& a, const ForwardOutput& b) {
  check_same_maps(a, b);
  CHECK(a.radius == b.radius);
  CHECK(a.visible == b.visible);
  CHECK(a.max_weight == b.max_weight);
  CHECK(a.counters.evaluations == b.counters.evaluations);
  CHECK(a.counters.tile_pairs == b.counters.tile_pairs);
}

/// Every gradient but the densification statistic mean2d_abs.
void check_same_parameter_gradients(const GaussianGradients& a, const GaussianGradients& b) {
  CHECK(a.means == b.means);
  CHECK(a.log_scales == b.log_scales);
  CHECK(a.quats == b.quats);
  CHECK(a.opacity_logits == b.opacity_logits);
  CHECK(a.sh == b.sh);
  CHECK(a.mean2d == b.mean2d);
}

void check_same(const GaussianGradients& a, const GaussianGradients& b) {
  check_same_parameter_gradients(a, b);
  CHECK(a.mean2d_abs == b.mean2d_abs);
}

/// A surface-like scene: flat Gaussians on a bumpy sheet and a box, seen obliquely.
GaussianSet surface_scene(std::size_t count) {
  TriangleMesh mesh;
  const int n = 40;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const float x = -1.5f + 3.0f * i / n, y = -1.5f + 3.0f * j / n;
      mesh.vertices.emplace_back(x, y, 0.15f * std::sin(3 * x) * std::cos(2 * y));
      mesh.colors.emplace_back(0.5f + 0.4f * std::sin(5 * x), 0.5f, 0.5f + 0.4f * std::cos(4 * y));
    }
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i;
      mesh.faces.emplace_back(a, a + 1, a + n + 2);
      mesh.faces.emplace_back(a, a + n + 2, a + n + 1);
    }
  SurfaceGaussianOptions o;
  o.count = count;
  o.seed = 4;
  return sample_surface_gaussians(mesh, o).value();
}

/// Appends every Gaussian of `extra` (SH degree 3, as `g`) to `g`.
void append_gaussians(GaussianSet& g, const GaussianSet& extra) {
  for (std::size_t i = 0; i < extra.size(); ++i) {
    const std::size_t j = g.size();
    g.resize(j + 1);
    std::copy_n(&extra.means[3 * i], 3, &g.means[3 * j]);
    std::copy_n(&extra.log_scales[3 * i], 3, &g.log_scales[3 * j]);
    std::copy_n(&extra.quats[4 * i], 4, &g.quats[4 * j]);
    g.opacity_logits[j] = extra.opacity_logits[i];
    std::copy_n(&extra.sh[48 * i], 48, &g.sh[48 * j]);
  }
}

Camera oblique_camera(int w, int h) {
  Camera cam;
  cam.intrinsics = {w, h, 0.9 * w, 0.9 * w, 0.5 * w, 0.5 * h};
  cam.cam_from_world = look_at(Vec3(0.3, -2.6, 1.6), Vec3(0, 0, 0), Vec3(0, 0, 1));
  return cam;
}

}  // namespace

TEST_CASE("splat/rasterizer: renders and gradients are bit-identical for 1 2 and 3 threads") {
  const int W = 200, H = 150;
  const Camera cam = oblique_camera(W, H);
  GaussianSet g = surface_scene(20000);
  // Add random clutter in front (overlapping depth order across tiles).
  append_gaussians(g, random_scene(cam, 400, 8));
  const MapGradients mg = all_map_gradients(W, H, 31);
  RenderOptions opt;
  opt.background = Eigen::Vector3f(0.1f, 0.1f, 0.2f);
  ForwardOutput out[3];
  GaussianGradients grads[3];
  for (int t = 0; t < 3; ++t) {
    auto rast = make_rasterizer(Backend::kCpu).value();
    opt.threads = t + 1;
    REQUIRE(rast->forward(g, cam, opt, out[t]));
    REQUIRE(rast->backward(mg, grads[t]));
  }
  CHECK(out[0].counters.visible > 15000);
  CHECK(out[0].alpha.at(W / 2, H / 2) > 0.9f);  // the surface covers the centre
  for (int t = 1; t < 3; ++t) {
    CAPTURE(t + 1);
    check_same(out[0], out[t]);
    check_same(grads[0], grads[t]);
  }
}

TEST_CASE("splat/rasterizer: a reused rasterizer gives the same bits as a fresh one") {
  const Camera big_cam = oblique_camera(160, 120);
  const GaussianSet big = surface_scene(8000);
  const Camera small_cam = test_camera(45, 37);
  const GaussianSet small = random_scene(small_cam, 120, 21, 1);
  const MapGradients mg = all_map_gradients(45, 37, 5);
  auto fresh = make_rasterizer(Backend::kCpu).value();
  ForwardOutput expected;
  GaussianGradients expected_grads;
  REQUIRE(fresh->forward(small, small_cam, RenderOptions{}, expected));
  REQUIRE(fresh->backward(mg, expected_grads));

  auto reused = make_rasterizer(Backend::kCpu).value();
  ForwardOutput out;
  GaussianGradients grads;
  REQUIRE(reused->forward(big, big_cam, RenderOptions{}, out));
  REQUIRE(reused->backward(all_map_gradients(160, 120, 9), grads));
  for (int rep = 0; rep < 2; ++rep) {
    REQUIRE(reused->forward(small, small_cam, RenderOptions{}, out));
    REQUIRE(reused->backward(mg, grads));
    check_same(expected, out);
    check_same(expected_grads, grads);
  }
}

TEST_CASE("splat/surface_gaussians: flat Gaussians tangent to the mesh") {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 1}, {2, 0, 1}, {2, 2, 1}, {0, 2, 1}};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  SurfaceGaussianOptions o;
  o.count = 500;
  o.sh_degree = 2;
  const GaussianSet g = sample_surface_gaussians(mesh, o).value();
  REQUIRE(g.size() == 500);
  CHECK(g.sh_degree == 2);
  for (std::size_t i = 0; i < g.size(); ++i) {
    CHECK(g.means[3 * i + 2] == doctest::Approx(1.0f));
    CHECK(g.means[3 * i] >= 0.0f);
    CHECK(g.means[3 * i] <= 2.0f);
    // Smallest scale is the third, along the normal (world z).
    CHECK(g.log_scales[3 * i + 2] < g.log_scales[3 * i]);
    const Eigen::Quaternionf q(g.quats[4 * i], g.quats[4 * i + 1], g.quats[4 * i + 2],
                               g.quats[4 * i + 3]);
    CHECK(std::abs((q.normalized() * Eigen::Vector3f::UnitZ()).z()) ==
          doctest::Approx(1.0f).epsilon(1e-5));
    const float o_i = 1.0f / (1.0f + std::exp(-g.opacity_logits[i]));
    CHECK(o_i >= 0.3f - 1e-5f);
    CHECK(o_i <= 0.999f + 1e-5f);
  }
  CHECK(sample_surface_gaussians(mesh, o).value() == g);  // a pure function of the inputs
  o.count = 0;
  CHECK(!sample_surface_gaussians(mesh, o));
  CHECK(!sample_surface_gaussians(TriangleMesh{}, SurfaceGaussianOptions{}));
}

TEST_CASE(
    "splat/rasterizer: the SH degree changes colour only: geometry and its gradients keep "
    "their bits") {
  // The trainer renders L_mv's neighbour view at SH degree 0: only its planar depth is used, and
  // only a depth gradient flows back. That is exact only if the degree touches nothing else.
  const int W = 120, H = 90;
  const Camera cam = oblique_camera(W, H);
  GaussianSet g = surface_scene(4000);
  g.sh_degree = 3;
  g.sh.resize(g.size() * 48, 0.0f);
  Rng rng(77);
  for (float& c : g.sh) c = static_cast<float>(rng.uniform(-0.4, 0.4));
  MapGradients geometry_only = all_map_gradients(W, H, 5);
  geometry_only.rgb = ImageF();
  RenderOptions opt;
  opt.background = Eigen::Vector3f(0.2f, 0.1f, 0.3f);
  opt.threads = 2;
  ForwardOutput out[2];
  GaussianGradients grads[2];
  for (int k = 0; k < 2; ++k) {
    auto rast = make_rasterizer(Backend::kCpu).value();
    opt.sh_degree = k == 0 ? -1 : 0;
    REQUIRE(rast->forward(g, cam, opt, out[k]));
    REQUIRE(rast->backward(geometry_only, grads[k]));
  }
  CHECK(out[0].counters.visible > 3000);
  CHECK_FALSE(out[0].rgb == out[1].rgb);  // the colours do differ
  CHECK(out[0].alpha == out[1].alpha);
  CHECK(out[0].normal == out[1].normal);
  CHECK(out[0].distance == out[1].distance);
  CHECK(out[0].depth == out[1].depth);
  CHECK(out[0].expected_depth == out[1].expected_depth);
  CHECK(out[0].visible == out[1].visible);
  CHECK(out[0].max_weight == out[1].max_weight);
  CHECK(grads[0].means == grads[1].means);
  CHECK(grads[0].log_scales == grads[1].log_scales);
  CHECK(grads[0].quats == grads[1].quats);
  CHECK(grads[0].opacity_logits == grads[1].opacity_logits);
  CHECK(grads[0].mean2d == grads[1].mean2d);
  CHECK(grads[0].mean2d_abs == grads[1].mean2d_abs);
}

TEST_CASE(
    "splat/rasterizer: a model in Morton order renders the same bits, and batches off the image "
    "get exact zeros") {
  // Zoomed in on the sheet's centre: most of it is off the image, so in Morton order whole
  // 16-Gaussian batches are (the forward skips their colour, the backward their chain rule).
  const int W = 96, H = 72;
  Camera cam = oblique_camera(W, H);
  cam.intrinsics.fx = cam.intrinsics.fy = 3.0 * W;
  const GaussianSet stored = surface_scene(6000);
  const std::vector<std::uint32_t> order = morton_order(stored);
  GaussianSet sorted = stored;
  permute_gaussians(sorted, order);
  const MapGradients mg = all_map_gradients(W, H, 77);
  ForwardOutput a, b;
  GaussianGradients ga, gb;
  auto rast = make_rasterizer(Backend::kCpu).value();
  REQUIRE(rast->forward(stored, cam, RenderOptions{}, a));
  REQUIRE(rast->backward(mg, ga));
  REQUIRE(rast->forward(sorted, cam, RenderOptions{}, b));
  REQUIRE(rast->backward(mg, gb));
  check_same_maps(a, b);
  const std::size_t n = stored.size();
  std::size_t empty_batches = 0, mixed_batches = 0, visible = 0;
  for (std::size_t i0 = 0; i0 < n; i0 += 16) {
    int on = 0;
    for (std::size_t i = i0; i < std::min(n, i0 + 16); ++i) on += b.visible[i];
    empty_batches += on == 0;
    mixed_batches += on > 0 && on < 16;
  }
  MESSAGE("sorted: " << empty_batches << " of " << (n + 15) / 16 << " batches off the image, "
                     << mixed_batches << " partly");
  CHECK(empty_batches > n / 16 / 4);
  CHECK(mixed_batches > 0);
  const std::size_t k3 = static_cast<std::size_t>(stored.coeffs()) * 3;
  std::size_t mismatches = 0;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = order[k];
    visible += a.visible[i];
    bool same = a.visible[i] == b.visible[k] && a.radius[i] == b.radius[k] &&
                a.max_weight[i] == b.max_weight[k] && ga.opacity_logits[i] == gb.opacity_logits[k];
    for (int c = 0; c < 3; ++c)
      same = same && ga.means[3 * i + c] == gb.means[3 * k + c] &&
             ga.log_scales[3 * i + c] == gb.log_scales[3 * k + c];
    for (int c = 0; c < 4; ++c) same = same && ga.quats[4 * i + c] == gb.quats[4 * k + c];
    for (int c = 0; c < 2; ++c)
      same = same && ga.mean2d[2 * i + c] == gb.mean2d[2 * k + c] &&
             ga.mean2d_abs[2 * i + c] == gb.mean2d_abs[2 * k + c];
    for (std::size_t c = 0; c < k3; ++c) same = same && ga.sh[k3 * i + c] == gb.sh[k3 * k + c];
    if (!a.visible[i]) same = same && ga.means[3 * i] == 0 && ga.sh[k3 * i] == 0;
    mismatches += !same;
  }
  CHECK(visible > 100);
  CHECK(visible < n / 2);
  CHECK(mismatches == 0);
}

TEST_CASE("splat/rasterizer: the tight bounds change no bit, and bin fewer pairs") {
  // Opacities log-uniform over [1e-3, 1] (a trained model has a third of its Gaussians below
  // 0.05): most are binned over fewer tiles and rows with tight_bounds, those below 1/255
  // over none, and every entry only over the tile rows its ellipse reaches; the images,
  // per-Gaussian statistics and gradients must keep every bit.
  const int W = 160, H = 120;
  const Camera cam = oblique_camera(W, H);
  GaussianSet g = surface_scene(12000);
  append_gaussians(g, random_scene(cam, 300, 19));  // opacities set below
  Rng rng(5);
  for (float& logit : g.opacity_logits) {
    const double o = std::pow(10.0, rng.uniform(-3.0, 0.0));
    logit = static_cast<float>(std::log(o / (1.0 - std::min(o, 0.999))));
  }
  // Some exactly at the edges of the bound: 1/255 (a single pixel at most) and e^4.5/255
  // (where the bound meets the 3σ ellipse).
  for (std::size_t i = 0; i < g.size(); i += 97) {
    const double o = i % 2 ? 1.0 / 255.0 : std::exp(4.5) / 255.0;
    g.opacity_logits[i] = static_cast<float>(std::log(o / (1.0 - o)));
  }
  const MapGradients mg = all_map_gradients(W, H, 13);
  for (const bool observe : {false, true}) {
    CAPTURE(observe);
    RenderOptions opt;
    opt.background = Eigen::Vector3f(0.2f, 0.3f, 0.1f);
    opt.threads = 2;
    opt.max_transmittance = observe;
    ForwardOutput out[2];
    GaussianGradients grads[2];
    for (int k = 0; k < 2; ++k) {
      auto rast = make_rasterizer(Backend::kCpu).value();
      opt.tight_bounds = k == 1;
      REQUIRE(rast->forward(g, cam, opt, out[k]));
      REQUIRE(rast->backward(mg, grads[k]));
    }
    MESSAGE("tile pairs " << out[0].counters.tile_pairs << " -> " << out[1].counters.tile_pairs
                          << ", evaluations " << out[0].counters.evaluations << " -> "
                          << out[1].counters.evaluations);
    CHECK(out[1].counters.tile_pairs < out[0].counters.tile_pairs * 3 / 4);
    CHECK(out[1].counters.evaluations < out[0].counters.evaluations * 3 / 4);
    CHECK(out[0].alpha.at(W / 2, H / 2) > 0.5f);
    check_same_maps(out[0], out[1]);
    CHECK(out[0].radius == out[1].radius);
    CHECK(out[0].visible == out[1].visible);
    CHECK(out[0].max_weight == out[1].max_weight);
    check_same(grads[0], grads[1]);
  }
}

TEST_CASE("splat/rasterizer: max_weights and abs_gradients off skip their statistic only") {
  const Camera cam = oblique_camera(96, 72);
  const GaussianSet g = surface_scene(3000);
  const MapGradients mg = all_map_gradients(96, 72, 17);
  auto rast = make_rasterizer(Backend::kCpu).value();
  for (const bool geometry : {true, false}) {
    CAPTURE(geometry);
    RenderOptions opt;
    opt.threads = 2;
    opt.geometry = geometry;
    MapGradients grads_in = mg;
    if (!geometry)
      grads_in.normal = grads_in.distance = grads_in.depth = grads_in.expected_depth = {};
    ForwardOutput full, lean;
    GaussianGradients full_g, lean_g;
    REQUIRE(rast->forward(g, cam, opt, full));
    REQUIRE(rast->backward(grads_in, full_g));
    opt.max_weights = false;
    opt.abs_gradients = false;
    REQUIRE(rast->forward(g, cam, opt, lean));
    REQUIRE(rast->backward(grads_in, lean_g));
    check_same_maps(full, lean);
    CHECK(lean.radius == full.radius);
    CHECK(lean.visible == full.visible);
    CHECK(lean.max_weight.empty());
    check_same_parameter_gradients(lean_g, full_g);
    REQUIRE(lean_g.mean2d_abs.size() == full_g.mean2d_abs.size());
    std::size_t nonzero = 0;
    for (std::size_t i = 0; i < full_g.mean2d_abs.size(); ++i) {
      nonzero += full_g.mean2d_abs[i] != 0;
      CHECK(lean_g.mean2d_abs[i] == 0.0f);
    }
    CHECK(nonzero > 100);  // the full backward does compute them
    // And back: the statistic returns with the option (no state kept from the lean render).
    opt.max_weights = true;
    opt.abs_gradients = true;
    ForwardOutput again;
    GaussianGradients again_g;
    REQUIRE(rast->forward(g, cam, opt, again));
    REQUIRE(rast->backward(grads_in, again_g));
    check_same(full, again);
    check_same(full_g, again_g);
  }
}
