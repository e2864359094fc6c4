// Backward pass of the CPU rasterizer against central finite differences of the double-precision
// reference renderer, for every parameter group and every output map, on small scenes with the
// hard cases (tile borders, near plane and frustum clamp, tiny/huge/flat scales, nearly
// transparent Gaussians, a background colour, an active SH degree below the model's).
//
// Discontinuities (the 1/255 skip, the 0.99 clamp, the T < 1e-4 stop, the 3σ cut-off, normal
// flips, colour clamps) are handled by replaying the reference's decisions at the unperturbed
// point (ReferenceTrace): the finite differences then measure the gradient of the smooth piece the
// analytic backward differentiates, so the tolerances can be tight. A second check without replay
// uses a loose cosine criterion to show the frozen decisions hide nothing.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <string>

#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/splat/reference.h"
#include "splat/scenes.h"

using namespace mvgsr;
using namespace mvgsr::splat;
using namespace mvgsr::test;

namespace {

enum MapId { kRgb, kAlpha, kNormal, kDistance, kDepth, kExpectedDepth, kMapCount };
constexpr const char* kMapNames[kMapCount] = {"rgb",      "alpha", "normal",
                                              "distance", "depth", "expected_depth"};
enum GroupId { kMeans, kLogScales, kQuats, kLogits, kSh, kGroupCount };
constexpr const char* kGroupNames[kGroupCount] = {"means", "log_scales", "quats", "opacity_logits",
                                                  "sh"};

struct Weights {
  std::array<ImageF, kMapCount> maps;
};

Weights random_map_weights(int w, int h, std::uint64_t seed) {
  Weights wt;
  const int ch[kMapCount] = {3, 1, 3, 1, 1, 1};
  for (int m = 0; m < kMapCount; ++m) wt.maps[m] = random_weights(w, h, ch[m], seed + 17 * m);
  // Depth-like maps have values ~3; scale their weights so every map matters similarly.
  return wt;
}

double dot(const ImageF& w, const std::vector<double>& v) {
  double s = 0;
  for (std::size_t i = 0; i < v.size(); ++i) s += w.data()[i] * v[i];
  return s;
}

std::array<double, kMapCount> losses(const ReferenceImage& img, const Weights& w) {
  return {dot(w.maps[kRgb], img.rgb),       dot(w.maps[kAlpha], img.alpha),
          dot(w.maps[kNormal], img.normal), dot(w.maps[kDistance], img.distance),
          dot(w.maps[kDepth], img.depth),   dot(w.maps[kExpectedDepth], img.expected_depth)};
}

MapGradients map_gradients(const Weights& w, int only /* −1 = all */) {
  MapGradients g;
  if (only < 0 || only == kRgb) g.rgb = w.maps[kRgb];
  if (only < 0 || only == kAlpha) g.alpha = w.maps[kAlpha];
  if (only < 0 || only == kNormal) g.normal = w.maps[kNormal];
  if (only < 0 || only == kDistance) g.distance = w.maps[kDistance];
  if (only < 0 || only == kDepth) g.depth = w.maps[kDepth];
  if (only < 0 || only == kExpectedDepth) g.expected_depth = w.maps[kExpectedDepth];
  return g;
}

std::vector<double>& group_of(ReferenceGaussians& g, int group) {
  switch (group) {
    case kMeans:
      return g.means;
    case kLogScales:
      return g.log_scales;
    case kQuats:
      return g.quats;
    case kLogits:
      return g.opacity_logits;
    default:
      return g.sh;
  }
}

const std::vector<float>& group_of(const GaussianGradients& g, int group) {
  switch (group) {
    case kMeans:
      return g.means;
    case kLogScales:
      return g.log_scales;
    case kQuats:
      return g.quats;
    case kLogits:
      return g.opacity_logits;
    default:
      return g.sh;
  }
}

int group_width(int group, int K) {
  const int w[kGroupCount] = {3, 3, 4, 1, 3 * K};
  return w[group];
}

struct Comparison {
  double rel = 0;  // ‖a − f‖ / ‖f‖
  double cosine = 1;
  double worst_gaussian = 0;  // max over Gaussians with a significant gradient of ‖a_g − f_g‖/‖f_g‖
  double f_norm = 0, a_norm = 0;
};

Comparison compare(const std::vector<double>& a, const std::vector<double>& f, int width) {
  Comparison c;
  double diff = 0, dotp = 0;
  for (std::size_t i = 0; i < f.size(); ++i) {
    diff += (a[i] - f[i]) * (a[i] - f[i]);
    dotp += a[i] * f[i];
    c.f_norm += f[i] * f[i];
    c.a_norm += a[i] * a[i];
  }
  c.f_norm = std::sqrt(c.f_norm);
  c.a_norm = std::sqrt(c.a_norm);
  c.rel = c.f_norm > 0 ? std::sqrt(diff) / c.f_norm : std::sqrt(diff);
  c.cosine = c.f_norm > 0 && c.a_norm > 0 ? dotp / (c.f_norm * c.a_norm) : (c.a_norm == 0 ? 1 : 0);
  // Per Gaussian, for those carrying at least 1 % of the largest per-Gaussian gradient.
  std::vector<double> fg, dg;
  for (std::size_t i = 0; i < f.size(); i += width) {
    double fn = 0, dn = 0;
    for (int k = 0; k < width; ++k) {
      fn += f[i + k] * f[i + k];
      dn += (a[i + k] - f[i + k]) * (a[i + k] - f[i + k]);
    }
    fg.push_back(std::sqrt(fn));
    dg.push_back(std::sqrt(dn));
  }
  const double fmax = fg.empty() ? 0 : *std::max_element(fg.begin(), fg.end());
  for (std::size_t i = 0; i < fg.size(); ++i)
    if (fg[i] > 0.01 * fmax) c.worst_gaussian = std::max(c.worst_gaussian, dg[i] / fg[i]);
  return c;
}

struct GradScene {
  std::string name;
  Camera camera;
  GaussianSet gaussians;
  RenderOptions options;
};

/// Tolerances (float analytic vs double central differences, step 1e-5, of the replayed
/// reference). Measured with the AVX-512 kernel: group errors ≤ 2.0e-5, per-Gaussian ≤ 5.6e-5
/// (float accumulation over pixels, T recovered by division, the 1.6e-7 exp2). The bounds leave
/// 10–20× room for other ISAs; a structural mistake (a missing term, a wrong sign, an unflipped
/// normal, the clamp ignored) gives errors of 1e-2..1.
constexpr double kMaxGroupError = 2e-4;     // ‖a − f‖ / ‖f‖ per (map, parameter group)
constexpr double kMinCosine = 0.99999;      // per (map, parameter group)
constexpr double kMaxGaussianError = 1e-3;  // per Gaussian carrying ≥ 1 % of the largest gradient

/// Runs the full check on one scene.
void check_scene(const GradScene& s) {
  const int W = s.camera.intrinsics.width, H = s.camera.intrinsics.height;
  const GaussianSet& g = s.gaussians;
  const int K = g.coeffs();
  const Weights w = random_map_weights(W, H, 1000 + g.size());

  auto rast = make_rasterizer(Backend::kCpu).value();
  const ForwardOutput fwd = rast->forward(g, s.camera, s.options).value();
  std::array<GaussianGradients, kMapCount> analytic;
  for (int m = 0; m < kMapCount; ++m) REQUIRE(rast->backward(map_gradients(w, m), analytic[m]));
  GaussianGradients all;
  REQUIRE(rast->backward(map_gradients(w, -1), all));

  ReferenceGaussians ref = ReferenceGaussians::from(g);
  ReferenceTrace trace;
  const ReferenceImage base = render_reference(ref, s.camera, s.options, &trace).value();
  (void)base;
  const double h = 1e-5;
  const auto fd_of = [&](std::vector<double>& param, std::size_t j) {
    const double keep = param[j];
    param[j] = keep + h;
    const auto lp = losses(render_reference(ref, s.camera, s.options, nullptr, &trace).value(), w);
    param[j] = keep - h;
    const auto lm = losses(render_reference(ref, s.camera, s.options, nullptr, &trace).value(), w);
    param[j] = keep;
    std::array<double, kMapCount> d;
    for (int m = 0; m < kMapCount; ++m) d[m] = (lp[m] - lm[m]) / (2 * h);
    return d;
  };

  for (int grp = 0; grp < kGroupCount; ++grp) {
    std::vector<double>& param = group_of(ref, grp);
    std::array<std::vector<double>, kMapCount> fd;
    for (auto& v : fd) v.resize(param.size());
    for (std::size_t j = 0; j < param.size(); ++j) {
      const auto d = fd_of(param, j);
      for (int m = 0; m < kMapCount; ++m) fd[m][j] = d[m];
    }
    for (int m = 0; m < kMapCount; ++m) {
      const std::vector<float>& af = group_of(analytic[m], grp);
      const std::vector<double> a(af.begin(), af.end());
      const Comparison c = compare(a, fd[m], group_width(grp, K));
      const std::string what = s.name + " " + kMapNames[m] + "/" + kGroupNames[grp];
      CAPTURE(what);
      CAPTURE(c.f_norm);
      CAPTURE(c.a_norm);
      CAPTURE(c.rel);
      CAPTURE(c.cosine);
      CAPTURE(c.worst_gaussian);
      // Geometry maps and alpha do not depend on SH: both sides must be (numerically) zero.
      const bool independent = grp == kSh && m != kRgb;
      if (independent) {
        CHECK(c.f_norm < 1e-9);
        CHECK(c.a_norm == 0.0);
        continue;
      }
      REQUIRE(c.f_norm > 1e-6);  // the scene exercises this pair
      CHECK(c.rel <= kMaxGroupError);
      CHECK(c.cosine >= kMinCosine);
      CHECK(c.worst_gaussian <= kMaxGaussianError);
      MESSAGE(what << ": rel " << c.rel << " worst Gaussian " << c.worst_gaussian);
    }
  }

  // SH coefficients above the active degree get exactly zero.
  const int active = s.options.sh_degree < 0 ? g.sh_degree : s.options.sh_degree;
  for (std::size_t i = 0; i < g.size(); ++i)
    for (int k = sh_coeff_count(active); k < K; ++k)
      for (int c = 0; c < 3; ++c) CHECK(all.sh[(i * K + k) * 3 + c] == 0.0f);

  // Densification statistics: ∂L/∂(u, v) and Σ_p |∂L_p/∂(u, v)| by finite differences of the
  // projected-mean offsets, per pixel for the absolute variant.
  ref.mean2d_offsets.assign(2 * g.size(), 0.0);
  std::vector<double> fd2(2 * g.size()), fd2_abs(2 * g.size());
  std::vector<double> pix_p, pix_m;
  const auto per_pixel = [&](const ReferenceImage& img, std::vector<double>& out) {
    out.assign(static_cast<std::size_t>(W) * H, 0.0);
    for (int p = 0; p < W * H; ++p) {
      double l = 0;
      for (int c = 0; c < 3; ++c) {
        l += w.maps[kRgb].data()[3 * p + c] * img.rgb[3 * p + c];
        l += w.maps[kNormal].data()[3 * p + c] * img.normal[3 * p + c];
      }
      l += w.maps[kAlpha].data()[p] * img.alpha[p] + w.maps[kDistance].data()[p] * img.distance[p] +
           w.maps[kDepth].data()[p] * img.depth[p] +
           w.maps[kExpectedDepth].data()[p] * img.expected_depth[p];
      out[p] = l;
    }
  };
  for (std::size_t j = 0; j < 2 * g.size(); ++j) {
    ref.mean2d_offsets[j] = h;
    per_pixel(render_reference(ref, s.camera, s.options, nullptr, &trace).value(), pix_p);
    ref.mean2d_offsets[j] = -h;
    per_pixel(render_reference(ref, s.camera, s.options, nullptr, &trace).value(), pix_m);
    ref.mean2d_offsets[j] = 0;
    double sum = 0, sum_abs = 0;
    for (std::size_t p = 0; p < pix_p.size(); ++p) {
      const double d = (pix_p[p] - pix_m[p]) / (2 * h);
      sum += d;
      sum_abs += std::abs(d);
    }
    fd2[j] = sum;
    fd2_abs[j] = sum_abs;
  }
  const Comparison c2 = compare(std::vector<double>(all.mean2d.begin(), all.mean2d.end()), fd2, 2);
  const Comparison c2a =
      compare(std::vector<double>(all.mean2d_abs.begin(), all.mean2d_abs.end()), fd2_abs, 2);
  CAPTURE(s.name);
  CAPTURE(c2.rel);
  CAPTURE(c2a.rel);
  CAPTURE(c2.worst_gaussian);
  CAPTURE(c2a.worst_gaussian);
  CHECK(c2.rel <= kMaxGroupError);
  CHECK(c2a.rel <= kMaxGroupError);
  CHECK(c2.worst_gaussian <= kMaxGaussianError);
  CHECK(c2a.worst_gaussian <= kMaxGaussianError);
  MESSAGE(s.name << " mean2d: rel " << c2.rel << ", abs variant rel " << c2a.rel);
  for (std::size_t i = 0; i < g.size(); ++i) {
    CHECK(all.mean2d_abs[2 * i] >= std::abs(all.mean2d[2 * i]) - 1e-6f);
    if (fwd.visible[i] == 0) CHECK(all.mean2d_abs[2 * i] == 0.0f);
  }
}

constexpr int kW = 40, kH = 36;  // 3×3 tiles, the last column/row partial

GradScene general_scene() {
  GradScene s{"general", test_camera(kW, kH), random_scene(test_camera(kW, kH), 18, 101), {}};
  s.options.background = Eigen::Vector3f(0.2f, 0.5f, 0.8f);
  return s;
}

GradScene tile_border_scene() {
  GradScene s{"tile-borders", test_camera(kW, kH), {}, {}};
  s.gaussians.sh_degree = 3;
  Rng rng(202);
  for (int i = 0; i < 16; ++i) {
    const double u = 16.0 * (1 + i % 2) + rng.uniform(-0.4, 0.4);
    const double v = (i < 8 ? 16.0 : rng.uniform(2, 34)) + rng.uniform(-0.4, 0.4);
    const double z = rng.uniform(2.0, 3.5);
    const double base = std::log(rng.uniform(1.5, 5.0) * z / s.camera.intrinsics.fx);
    add_gaussian(
        s.gaussians, s.camera,
        {cam_point(s.camera, u, v, z), distinct_log_scales(rng, base - 0.2, base + 0.2, 0.1),
         random_rotation(rng), rng.uniform(0.4, 0.9)},
        rng);
  }
  return s;
}

GradScene near_and_clamp_scene() {
  GradScene s{"near-plane-and-clamp", test_camera(kW, kH), {}, {}};
  s.gaussians.sh_degree = 3;
  Rng rng(303);
  const double f = s.camera.intrinsics.fx;
  for (int i = 0; i < 8; ++i) {  // just in front of the near plane (0.2), extending behind it
    const double z = rng.uniform(0.25, 0.45);
    add_gaussian(s.gaussians, s.camera,
                 {cam_point(s.camera, rng.uniform(4, 36), rng.uniform(4, 32), z),
                  distinct_log_scales(rng, std::log(2.0 * z / f), std::log(5.0 * z / f), 0.1),
                  random_rotation(rng), rng.uniform(0.3, 0.8)},
                 rng);
  }
  for (int i = 0; i < 6; ++i) {  // mean outside the widened frustum (J clamped), reaching inside
    const double z = rng.uniform(2.0, 3.0);
    const double u = i % 2 ? -0.5 * kW : 1.5 * kW;
    const double v = i < 3 ? rng.uniform(0, kH) : (i % 2 ? -0.4 * kH : 1.4 * kH);
    add_gaussian(s.gaussians, s.camera,
                 {cam_point(s.camera, u, v, z),
                  distinct_log_scales(rng, std::log(20.0 * z / f), std::log(28.0 * z / f), 0.3),
                  random_rotation(rng), rng.uniform(0.3, 0.7)},
                 rng);
  }
  for (int i = 0; i < 3; ++i)  // behind the near plane / the camera: culled, zero gradient
    add_gaussian(s.gaussians, s.camera,
                 {cam_point(s.camera, 20, 18, i == 0 ? 0.15 : -1.0 - i), Vec3(-2.0, -2.3, -4.0),
                  random_rotation(rng), 0.8},
                 rng);
  add_gaussian(s.gaussians, s.camera,
               {cam_point(s.camera, 18, 15, 3.0), distinct_log_scales(rng, -3.0, -2.5, 0.1),
                random_rotation(rng), 0.6},
               rng);
  return s;
}

GradScene degenerate_scene() {
  GradScene s{"tiny-huge-flat", test_camera(kW, kH), {}, {}};
  s.gaussians.sh_degree = 3;
  Rng rng(404);
  for (int i = 0; i < 6; ++i)  // tiny: the 0.3 px² dilation dominates the footprint
    add_gaussian(
        s.gaussians, s.camera,
        {cam_point(s.camera, rng.uniform(3, 37), rng.uniform(3, 33), rng.uniform(1.5, 3)),
         distinct_log_scales(rng, -9.0, -8.0, 0.1), random_rotation(rng), rng.uniform(0.5, 0.9)},
        rng);
  for (int i = 0; i < 3; ++i)  // huge: covers the whole image, low opacity so others show
    add_gaussian(
        s.gaussians, s.camera,
        {cam_point(s.camera, rng.uniform(5, 35), rng.uniform(5, 31), rng.uniform(4, 6)),
         distinct_log_scales(rng, 0.5, 1.2, 0.3), random_rotation(rng), rng.uniform(0.05, 0.2)},
        rng);
  for (int i = 0; i < 6; ++i)  // extremely flat (normal scale ×1e-5)
    add_gaussian(
        s.gaussians, s.camera,
        {cam_point(s.camera, rng.uniform(3, 37), rng.uniform(3, 33), rng.uniform(1.5, 3.5)),
         distinct_log_scales(rng, -3.2, -2.6, 1e-5), random_rotation(rng), rng.uniform(0.5, 0.95)},
        rng);
  s.options.sh_degree = 2;  // active degree below the model's
  return s;
}

GradScene transparent_scene() {
  GradScene s{"nearly-transparent",
              test_camera(kW, kH),
              random_scene(test_camera(kW, kH), 16, 505, 3, 0.006, 0.04),
              {}};
  s.options.background = Eigen::Vector3f(1.0f, 0.3f, 0.0f);
  return s;
}

GradScene opaque_stack_scene() {
  // Dense opaque layers: pixels hit the 0.99 clamp and stop at T < 1e-4.
  GradScene s{"opaque-stack", test_camera(kW, kH), {}, {}};
  s.gaussians.sh_degree = 1;
  Rng rng(606);
  for (int i = 0; i < 18; ++i) {
    const double z = 2.0 + 0.1 * i + rng.uniform(0, 0.05);
    add_gaussian(s.gaussians, s.camera,
                 {cam_point(s.camera, rng.uniform(12, 28), rng.uniform(10, 26), z),
                  distinct_log_scales(rng, std::log(6.0 * z / s.camera.intrinsics.fx),
                                      std::log(9.0 * z / s.camera.intrinsics.fx), 0.1),
                  random_rotation(rng), rng.uniform(0.995, 0.999)},
                 rng);
  }
  return s;
}

}  // namespace

TEST_CASE("splat/rasterizer: gradients match finite differences (general scene with background)") {
  check_scene(general_scene());
}

TEST_CASE("splat/rasterizer: gradients match finite differences (Gaussians on tile borders)") {
  check_scene(tile_border_scene());
}

TEST_CASE("splat/rasterizer: gradients match finite differences (near plane and frustum clamp)") {
  check_scene(near_and_clamp_scene());
}

TEST_CASE("splat/rasterizer: gradients match finite differences (tiny huge and flat scales)") {
  check_scene(degenerate_scene());
}

TEST_CASE("splat/rasterizer: gradients match finite differences (nearly transparent)") {
  check_scene(transparent_scene());
}

TEST_CASE(
    "splat/rasterizer: gradients match finite differences (opaque stack with clamp and early "
    "stop)") {
  check_scene(opaque_stack_scene());
}

TEST_CASE("splat/rasterizer: gradients agree with plain finite differences without replay") {
  // Without frozen decisions a perturbation may move a pixel centre across a threshold (3σ
  // cut-off, 1/255 skip) and the loss jumps, so a few parameters disagree arbitrarily. Robust
  // criterion: with step 1e-6, at least 97 % of the parameters of every group agree with the
  // analytic gradient within 1e-3 relative (of max(|f|, 1 % of the group's RMS)).
  const GradScene s = general_scene();
  const Weights w = random_map_weights(kW, kH, 77);
  auto rast = make_rasterizer(Backend::kCpu).value();
  REQUIRE(rast->forward(s.gaussians, s.camera, s.options));
  GaussianGradients all;
  REQUIRE(rast->backward(map_gradients(w, -1), all));
  ReferenceGaussians ref = ReferenceGaussians::from(s.gaussians);
  const double h = 1e-6;
  const auto total = [&] {
    const auto l = losses(render_reference(ref, s.camera, s.options).value(), w);
    double t = 0;
    for (double v : l) t += v;
    return t;
  };
  for (int grp = 0; grp < kGroupCount; ++grp) {
    std::vector<double>& param = group_of(ref, grp);
    std::vector<double> fd(param.size());
    double rms = 0;
    for (std::size_t j = 0; j < param.size(); ++j) {
      const double keep = param[j];
      param[j] = keep + h;
      const double lp = total();
      param[j] = keep - h;
      const double lm = total();
      param[j] = keep;
      fd[j] = (lp - lm) / (2 * h);
      rms += fd[j] * fd[j];
    }
    rms = std::sqrt(rms / static_cast<double>(param.size()));
    const std::vector<float>& a = group_of(all, grp);
    int agree = 0;
    for (std::size_t j = 0; j < param.size(); ++j)
      agree += std::abs(a[j] - fd[j]) <= 1e-3 * std::max(std::abs(fd[j]), 0.01 * rms);
    const double share = static_cast<double>(agree) / static_cast<double>(param.size());
    const std::string what = kGroupNames[grp];
    CAPTURE(what);
    CHECK(share >= 0.97);
    MESSAGE("no replay " << what << ": " << 100 * share << " % of " << param.size()
                         << " parameters agree");
  }
}

TEST_CASE("splat/rasterizer: backward input errors") {
  auto rast = make_rasterizer(Backend::kCpu).value();
  GaussianGradients out;
  auto r = rast->backward(MapGradients{}, out);
  REQUIRE(!r);
  CHECK(r.error().code() == ErrorCode::kInvalidArgument);
  const Camera cam = test_camera(32, 24);
  const GaussianSet g = random_scene(cam, 20, 3);
  RenderOptions opt;
  opt.geometry = false;
  REQUIRE(rast->forward(g, cam, opt));
  MapGradients mg;
  mg.rgb = ImageF(31, 24, 3);
  auto r2 = rast->backward(mg, out);
  REQUIRE(!r2);
  CHECK(r2.error().code() == ErrorCode::kInconsistent);
  mg.rgb = ImageF(32, 24, 3, 1.0f);
  mg.depth = ImageF(32, 24, 1, 1.0f);
  auto r3 = rast->backward(mg, out);
  REQUIRE(!r3);
  CHECK(r3.error().code() == ErrorCode::kInvalidArgument);
  mg.depth = {};
  CHECK(rast->backward(mg, out));
  CHECK(out.size() == g.size());
}
