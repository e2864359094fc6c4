// mvgsr-view: the GL splat path against the CPU rasterizer, golden images through surfaceless EGL
// (label gl), the headless CLI, a window smoke test under xvfb-run, and the watch-mode readers.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <numbers>
#include <thread>

#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/tools/render_eval.h"
#include "mvgsr/view/egl_context.h"
#include "mvgsr/view/gl.h"
#include "mvgsr/view/renderer.h"
#include "mvgsr/view/session.h"
#include "splat/scenes.h"
#include "test_util.h"

namespace mvgsr {
namespace {

using namespace mvgsr::view;
namespace fs = std::filesystem;

/// 1500 flat Gaussians spread over the view at depths 2–4, SH degree 2, some near-transparent.
GaussianSet view_scene(const Camera& cam) {
  Rng rng(20261212);
  GaussianSet g;
  g.sh_degree = 2;
  const auto& k = cam.intrinsics;
  for (int i = 0; i < 1500; ++i) {
    test::GaussianSpec s;
    s.p_cam = test::cam_point(cam, rng.uniform(-10, k.width + 10), rng.uniform(-10, k.height + 10),
                              rng.uniform(2.0, 4.0));
    s.log_scale = test::distinct_log_scales(rng, -3.6, -2.4, 0.1);
    s.rotation = test::random_rotation(rng);
    s.opacity = rng.uniform(0.05, 0.95);
    test::add_gaussian(g, cam, s, rng);
  }
  return g;
}

double psnr(const ImageF& a, const ImageF& b) {
  double se = 0;
  for (std::size_t i = 0; i < a.data().size(); ++i) {
    const double d = a.data()[i] - b.data()[i];
    se += d * d;
  }
  const double mse = se / static_cast<double>(a.data().size());
  return mse > 0 ? 10 * std::log10(1.0 / mse) : 200.0;
}

/// Fraction of pixels that differ from the background by more than 0.02, and the std dev.
std::pair<double, double> coverage_and_spread(const ImageF& img, const Eigen::Vector3f& bg) {
  std::size_t covered = 0;
  double sum = 0, sum2 = 0;
  for (std::size_t p = 0; p < img.pixel_count(); ++p) {
    float d = 0;
    for (int c = 0; c < 3; ++c) {
      const float v = img.data()[3 * p + c];
      d = std::max(d, std::abs(v - bg[c]));
      sum += v;
      sum2 += static_cast<double>(v) * v;
    }
    covered += d > 0.02f;
  }
  const double n = 3.0 * static_cast<double>(img.pixel_count());
  return {static_cast<double>(covered) / static_cast<double>(img.pixel_count()),
          std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)))};
}

ImageF quantise(const ImageF& img) {
  ImageF q = img;
  for (float& v : q.data()) v = std::round(std::clamp(v, 0.f, 1.f) * 255.f) / 255.f;
  return q;
}

/// Golden comparison (8-bit PNGs in tests/view/golden): mean |diff| ≤ 1/255 and ≥ 99.5 % of the
/// pixel channels within 8/255. MVGSR_UPDATE_GOLDEN=1 rewrites the goldens. On failure the
/// actual image and a 10× diff are written to <build>/test_output/view/.
void check_golden(const std::string& name, const ImageF& actual) {
  const fs::path golden = test::source_dir() / "tests" / "view" / "golden" / (name + ".png");
  const ImageF q = quantise(actual);
  if (std::getenv("MVGSR_UPDATE_GOLDEN") != nullptr) {
    REQUIRE(write_image(golden, q));
    MESSAGE("updated " << golden.string());
    return;
  }
  auto g = read_image(golden);
  REQUIRE_MESSAGE(g, "missing golden " << golden.string() << " (MVGSR_UPDATE_GOLDEN=1 writes it)");
  REQUIRE(g->rgb.width() == q.width());
  REQUIRE(g->rgb.height() == q.height());
  double sum = 0;
  std::size_t within = 0;
  ImageF diff(q.width(), q.height(), 3);
  for (std::size_t i = 0; i < q.data().size(); ++i) {
    const double d = std::abs(q.data()[i] - g->rgb.data()[i]);
    sum += d;
    within += d <= 8.0 / 255.0 + 1e-6;
    diff.data()[i] = static_cast<float>(std::min(1.0, 10 * d));
  }
  const double mean = sum / static_cast<double>(q.data().size());
  const double frac = static_cast<double>(within) / static_cast<double>(q.data().size());
  const bool pass = mean <= 1.0 / 255.0 && frac >= 0.995;
  if (!pass) {
    const fs::path out = fs::path(MVGSR_BINARY_DIR) / "test_output" / "view";
    (void)write_image(out / (name + "_actual.png"), q);
    (void)write_image(out / (name + "_diff.png"), diff);
    MESSAGE("golden " << name << " differs: actual and diff in " << out.string());
  }
  CHECK_MESSAGE(pass, name << ": mean |diff| " << mean * 255 << "/255 (≤ 1), within 8/255 "
                           << frac * 100 << " % (≥ 99.5)");
}

struct GlFixture {
  EglContext context;
  SceneRenderer renderer;
  RenderTarget target;
};

GlFixture make_gl(int w, int h) {
  auto ctx = EglContext::create();
  REQUIRE_MESSAGE(ctx, (ctx ? "" : ctx.error().what()));
  auto r = SceneRenderer::create();
  REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
  auto t = RenderTarget::create(w, h);
  REQUIRE_MESSAGE(t, (t ? "" : t.error().what()));
  return {std::move(*ctx), std::move(*r), std::move(*t)};
}

ImageF render_to_image(GlFixture& gl, const Camera& cam, const FrameSettings& fs) {
  gl.target.bind();
  const auto st = gl.renderer.render(cam, fs);
  REQUIRE_MESSAGE(st, (st ? "" : st.error().what()));
  return gl.target.read(3);
}

/// Tags with a deterministic pattern: counts 0..5, every 7th near a camera, a box selection off.
GaussianTags pattern_tags(std::size_t n) {
  GaussianTags t;
  t.reset(n);
  for (std::size_t i = 0; i < n; ++i) {
    t.values[4 * i] = static_cast<float>(i % 6);
    t.values[4 * i + 1] = i % 7 == 0 ? 1.f : 0.f;
  }
  return t;
}

TEST_CASE("view: GL splats match the CPU rasterizer in every mode (EGL)") {
  const Camera cam = test::test_camera(160, 120);
  const auto model = std::make_shared<const GaussianSet>(view_scene(cam));
  GlFixture gl = make_gl(160, 120);
  gl.renderer.set_model(model);
  gl.renderer.set_tags(pattern_tags(model->size()));
  MESSAGE("GL: " << gl_renderer_string() << ", " << gl_version_string());
  for (int m = 0; m < kRenderModeCount; ++m) {
    FrameSettings fs;
    fs.mode.mode = static_cast<RenderMode>(m);
    std::tie(fs.mode.depth_near, fs.mode.depth_far) = depth_range(*model, cam);
    std::tie(fs.mode.size_lo, fs.mode.size_hi) = size_range(*model);
    fs.background = {0.1f, 0.2f, 0.3f};
    fs.path = RenderPath::kGl;
    const ImageF a = render_to_image(gl, cam, fs);
    fs.path = RenderPath::kCpu;
    const ImageF b = render_to_image(gl, cam, fs);
    const double p = psnr(a, b);
    const auto [cover, spread] = coverage_and_spread(a, fs.background);
    INFO("mode " << to_string(fs.mode.mode) << ": PSNR " << p << " dB, coverage " << cover);
    // Only blending-order ties and the CPU path's T < 1e-4 stop differ.
    CHECK(p >= 45.0);
    CHECK(cover > 0.5);
    CHECK(spread > 0.02);
  }
}

TEST_CASE("view: per-Gaussian mode colours agree between GLSL and C++ (separate splats, EGL)") {
  // Well-separated, nearly opaque splats: each pixel shows one Gaussian's colour, so a colour rule
  // that differs for a single Gaussian shows up in the maximum difference (a PSNR would hide it).
  const Camera cam = test::test_camera(128, 96);
  Rng rng(7);
  GaussianSet g;
  g.sh_degree = 3;
  for (int gy = 0; gy < 6; ++gy)
    for (int gx = 0; gx < 8; ++gx) {
      test::GaussianSpec s;
      s.p_cam = test::cam_point(cam, 8 + 16 * gx, 8 + 16 * gy, rng.uniform(2.0, 4.0));
      s.log_scale = test::distinct_log_scales(rng, -3.7, -3.5, 0.2);
      s.rotation = test::random_rotation(rng);
      s.opacity = 0.97;
      test::add_gaussian(g, cam, s, rng, 0.4);  // strong view dependence, some negative colours
    }
  const auto model = std::make_shared<const GaussianSet>(g);
  GlFixture gl = make_gl(128, 96);
  gl.renderer.set_model(model);
  GaussianTags tags = pattern_tags(model->size());
  for (std::size_t i = 0; i < tags.size(); i += 3) tags.values[4 * i + 2] = 1.f;  // selected
  gl.renderer.set_tags(tags);
  for (int m = 0; m < kRenderModeCount; ++m) {
    FrameSettings fs;
    fs.mode.mode = static_cast<RenderMode>(m);
    std::tie(fs.mode.depth_near, fs.mode.depth_far) = depth_range(*model, cam);
    std::tie(fs.mode.size_lo, fs.mode.size_hi) = size_range(*model);
    fs.mode.contribution_cap = 4;
    fs.path = RenderPath::kGl;
    const ImageF a = render_to_image(gl, cam, fs);
    fs.path = RenderPath::kCpu;
    const ImageF b = render_to_image(gl, cam, fs);
    float worst = 0;
    for (std::size_t i = 0; i < a.data().size(); ++i)
      worst = std::max(worst, std::abs(a.data()[i] - b.data()[i]));
    INFO("mode " << to_string(fs.mode.mode) << ": max |GL - CPU| " << worst);
    CHECK(worst <= 2.f / 255.f);
  }
}

TEST_CASE("view: the GL path equals the independent reference renderer (EGL)") {
  const Camera cam = test::test_camera(96, 72);
  const auto model = std::make_shared<const GaussianSet>(view_scene(cam));
  GlFixture gl = make_gl(96, 72);
  gl.renderer.set_model(model);
  FrameSettings fs;
  fs.path = RenderPath::kGl;
  const ImageF a = render_to_image(gl, cam, fs);
  const auto ref =
      splat::render_reference(splat::ReferenceGaussians::from(*model), cam, splat::RenderOptions{});
  REQUIRE(ref);
  ImageF b(ref->width, ref->height, 3);
  for (std::size_t i = 0; i < b.data().size(); ++i) b.data()[i] = static_cast<float>(ref->rgb[i]);
  CHECK(psnr(a, b) >= 45.0);
}

TEST_CASE("view: golden images (EGL; MVGSR_UPDATE_GOLDEN=1 rewrites them)") {
  const Camera cam = test::test_camera(160, 120);
  const auto model = std::make_shared<const GaussianSet>(view_scene(cam));
  GlFixture gl = make_gl(160, 120);
  gl.renderer.set_model(model);
  GaussianTags tags = pattern_tags(model->size());
  gl.renderer.set_tags(tags);
  FrameSettings fs;
  fs.path = RenderPath::kGl;
  check_golden("gl_rgb", render_to_image(gl, cam, fs));
  fs.mode.mode = RenderMode::kNormal;
  check_golden("gl_normal", render_to_image(gl, cam, fs));
  fs.mode.mode = RenderMode::kContribution;
  check_golden("gl_contribution", render_to_image(gl, cam, fs));
  // Meshes and lines with depth testing: a quad behind half of the splats and a box.
  TriangleMesh quad;
  for (const auto& [u, v] :
       std::vector<std::pair<double, double>>{{20, 20}, {140, 20}, {140, 100}, {20, 100}})
    quad.vertices.push_back(test::world_of(cam, test::cam_point(cam, u, v, 3.0)).cast<float>());
  quad.faces = {{0, 1, 2}, {0, 2, 3}};
  gl.renderer.set_mesh(quad);
  std::vector<LineVertex> lines;
  append_box_lines(test::world_of(cam, {-0.5, -0.4, 2.5}).cast<float>(),
                   test::world_of(cam, {0.5, 0.4, 3.5}).cast<float>(), {1, 1, 0}, lines);
  gl.renderer.set_lines(lines);
  fs.mode.mode = RenderMode::kRgb;
  fs.show_mesh = true;
  check_golden("gl_mesh_lines", render_to_image(gl, cam, fs));
  fs.path = RenderPath::kCpu;
  fs.show_mesh = false;
  fs.show_lines = false;
  check_golden("cpu_rgb", render_to_image(gl, cam, fs));
}

TEST_CASE("view: selection tint and crop editing agree between paths and the saved file") {
  test::ScratchDir dir("view-crop");
  const Camera cam = test::test_camera(120, 90);
  GaussianSet g = view_scene(cam);
  const fs::path ply = dir / "model.ply";
  REQUIRE(write_gaussian_ply(ply, g));
  auto session = ViewerSession::open(ply);
  REQUIRE(session);
  const auto [lo, hi] = session->bounds();
  const Eigen::Vector3f mid = 0.5f * (lo + hi);
  const std::size_t inside = session->select_box(lo, mid);
  CHECK(inside > 50);
  CHECK(inside < g.size() - 50);
  GlFixture gl = make_gl(120, 90);
  gl.renderer.set_model(session->model());
  gl.renderer.set_tags(session->tags());
  FrameSettings fs;
  fs.path = RenderPath::kGl;
  const ImageF a = render_to_image(gl, cam, fs);
  fs.path = RenderPath::kCpu;
  const ImageF b = render_to_image(gl, cam, fs);
  CHECK(psnr(a, b) >= 45.0);
  CHECK(session->delete_selection(true) == inside);
  CHECK(session->model()->size() == g.size() - inside);
  REQUIRE(session->save(dir / "edited.ply"));
  auto back = read_gaussian_ply(dir / "edited.ply");
  REQUIRE(back);
  CHECK(back->size() == g.size() - inside);
  CHECK(session->undo());
  CHECK(session->model()->size() == g.size());
}

TEST_CASE("view: mvgsr-view --headless writes screenshots, crops and rejects bad input") {
  test::ScratchDir dir("view-cli");
  const Camera cam = test::test_camera(120, 90);
  const GaussianSet g = view_scene(cam);
  const fs::path ply = dir / "model.ply";
  REQUIRE(write_gaussian_ply(ply, g));
  const std::string bin = (test::bin_dir() / "mvgsr-view").string();
  const fs::path shot = dir / "shot.png";
  CHECK(test::run_command(bin + " " + ply.string() + " --headless --size 200x150 --screenshot " +
                          shot.string() + " -q") == 0);
  auto img = read_image(shot);
  REQUIRE(img);
  CHECK(img->rgb.width() == 200);
  CHECK(coverage_and_spread(img->rgb, Eigen::Vector3f::Zero()).first > 0.05);
  // Crop: keep the inside of a box, compare with a count done here.
  const fs::path cropped = dir / "cropped.ply";
  CHECK(test::run_command(bin + " " + ply.string() +
                          " --headless --crop -10,-10,-10,10,10,0.3 --save " + cropped.string() +
                          " -q") == 0);
  std::size_t expect = 0;
  for (std::size_t i = 0; i < g.size(); ++i) expect += g.means[3 * i + 2] <= 0.3f;
  auto back = read_gaussian_ply(cropped);
  REQUIRE(back);
  CHECK(back->size() == expect);
  // Bad input: non-zero exit, nothing written.
  const fs::path bad = dir / "bad.png";
  CHECK(test::run_command(bin + " " + (dir / "missing.ply").string() + " --headless --screenshot " +
                          bad.string() + " -q 2>/dev/null") != 0);
  CHECK(test::run_command(bin + " " + ply.string() + " --headless --size 0x5 --screenshot " +
                          bad.string() + " -q 2>/dev/null") != 0);
  CHECK(test::run_command(bin + " " + ply.string() + " --headless --view 3 --screenshot " +
                          bad.string() + " -q 2>/dev/null") != 0);
  // A later failure (training view out of range) must not leave the --save file either, and a
  // crop box with min > max is refused.
  const fs::path unsaved = dir / "unsaved.ply";
  CHECK(test::run_command(bin + " " + ply.string() + " --headless --view 3 --screenshot " +
                          bad.string() + " --save " + unsaved.string() + " -q 2>/dev/null") != 0);
  CHECK(test::run_command(bin + " " + ply.string() + " --headless --crop 1,1,1,0,0,0 --save " +
                          unsaved.string() + " -q 2>/dev/null") != 0);
  CHECK(test::run_command(bin + " " + ply.string() + " --headless --save " +
                          (dir / "x.splat").string() + " -q 2>/dev/null") != 0);
  CHECK_FALSE(fs::exists(bad));
  CHECK_FALSE(fs::exists(unsaved));
  CHECK_FALSE(fs::exists(dir / "x.splat"));
}

TEST_CASE("view: the window starts under xvfb-run, renders frames and takes a screenshot") {
  REQUIRE_MESSAGE(test::have_command("xvfb-run"),
                  "xvfb-run missing (scripts/install_deps.sh installs xvfb)");
  test::ScratchDir dir("view-window");
  const Camera cam = test::test_camera(120, 90);
  const fs::path ply = dir / "model.ply";
  REQUIRE(write_gaussian_ply(ply, view_scene(cam)));
  const fs::path shot = dir / "window.png";
  const std::string cmd = "xvfb-run -a -s '-screen 0 1280x1024x24' " +
                          (test::bin_dir() / "mvgsr-view").string() + " " + ply.string() +
                          " --size 640x480 --frames 6 --screenshot " + shot.string() + " -q";
  REQUIRE(test::run_command(cmd) == 0);
  auto img = read_image(shot);
  REQUIRE(img);
  CHECK(img->rgb.width() == 640);
  CHECK(img->rgb.height() == 480);
  const auto [cover, spread] = coverage_and_spread(img->rgb, Eigen::Vector3f::Zero());
  CHECK(cover > 0.05);  // splats and the ImGui panel
  CHECK(spread > 0.02);
}

TEST_CASE("view: progress.jsonl is read incrementally, partial lines wait, truncation restarts") {
  test::ScratchDir dir("view-progress");
  const fs::path p = dir / "progress.jsonl";
  ProgressReader reader(p);
  CHECK_FALSE(reader.poll());
  {
    std::ofstream f(p);
    f << R"({"stage":"train","iteration":100,"loss":0.5,"psnr":20,"gaussians":1000,"done":100,"total":300})"
      << "\n"
      << R"({"stage":"train","iteration":200,"loss":0.4,"psnr":21)";
  }
  CHECK(reader.poll());
  CHECK(reader.curves().loss.size() == 1);
  {
    std::ofstream f(p, std::ios::app);
    f << R"(,"gaussians":1100})"
      << "\nnot json\n";
  }
  CHECK(reader.poll());
  REQUIRE(reader.curves().loss.size() == 2);
  CHECK(reader.curves().psnr[1] == doctest::Approx(21));
  CHECK(reader.curves().done == 100);
  CHECK(reader.curves().stage == "train");
  {
    std::ofstream f(p, std::ios::trunc);
    f << R"({"stage":"coarse","iteration":10,"loss":0.9,"psnr":12,"gaussians":10})"
      << "\n";
  }
  CHECK(reader.poll());
  CHECK(reader.curves().loss.size() == 1);
  CHECK(reader.curves().stage == "coarse");
}

TEST_CASE("view: watch follows the newest model of a run") {
  test::ScratchDir dir("view-watch");
  const Camera cam = test::test_camera(64, 48);
  GaussianSet g = view_scene(cam);
  REQUIRE(write_gaussian_ply(dir / "coarse" / "point_cloud.ply", g));
  auto session = ViewerSession::open(dir.path());
  REQUIRE(session);
  CHECK(session->model_path().filename() == "point_cloud.ply");
  CHECK(session->model()->size() == g.size());
  auto again = session->reload_if_changed();
  REQUIRE(again);
  CHECK_FALSE(*again);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  g.resize(100);
  REQUIRE(write_gaussian_ply(dir / "train" / "latest.ply", g));
  const auto reloaded = session->reload_if_changed();
  REQUIRE(reloaded);
  CHECK(*reloaded);
  CHECK(session->model()->size() == 100);
  CHECK(session->model_path().parent_path().filename() == "train");
}

TEST_CASE("view: orbit frame looks at the point the cameras look at; picking and frustums") {
  const Vec3 focus(0.3, -0.2, 0.5);
  std::vector<Camera> cams;
  for (int i = 0; i < 8; ++i) {
    const double a = 2 * std::numbers::pi * i / 8;
    Camera c;
    c.intrinsics = {64, 48, 60, 60, 32, 24};
    c.cam_from_world =
        look_at(focus + Vec3(2 * std::cos(a), 2 * std::sin(a), 1.0), focus, Vec3(0, 0, 1));
    cams.push_back(c);
  }
  const tools::OrbitFrame f = tools::orbit_frame(cams);
  CHECK((f.target - focus).norm() < 1e-6);
  CHECK(f.up.dot(Vec3(0, 0, 1)) > 0.999);
  CHECK(f.height == doctest::Approx(1.0));
  CHECK(f.radius == doctest::Approx(2.0));
  const Rigid3 pose = f.pose(0.0);
  const Camera oc{cams[0].intrinsics, pose};
  const Vec3 proj = oc.project(focus);
  CHECK(proj.x() == doctest::Approx(32.0));
  CHECK(proj.y() == doctest::Approx(24.0));
  // Picking: camera 2's centre seen from camera 6 (opposite side) projects to a pixel; pick it.
  const Vec3 p = cams[6].project(cams[2].center_in_world());
  const auto hit = pick_camera(cams[6], cams, p.x() + 3, p.y() - 2);
  REQUIRE(hit);
  CHECK(*hit == 2);
  CHECK_FALSE(pick_camera(cams[6], cams, -500, -500));
  CHECK(frustum_lines(cams, 0.1f).size() == 8 * 16);
}

}  // namespace
}  // namespace mvgsr
