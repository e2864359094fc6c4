// Real-data import: DTU scan24 (NeuS/IDR cameras_sphere.npz, 49 views, 800x600, object masks).
#include <doctest/doctest.h>

#include <cmath>

#include "fixtures.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/io/source.h"
#include "mvgsr/tools/import.h"
#include "test_util.h"

using namespace mvgsr;
namespace fs = std::filesystem;

TEST_CASE(
    "tools/import: DTU scan24 imports with cameras facing the origin and masks on the projected "
    "centre") {
  const auto dtu = test::dtu_scan24();
  if (!fs::exists(dtu / "cameras_sphere.npz")) {
    MESSAGE("DTU scan24 not found at " << dtu.string() << "; skipped");
    return;
  }
  test::ScratchDir dir("dtu");
  tools::ImportOptions o;
  o.input = dtu;
  o.run_dir = dir / "run";
  o.downscale = 2;
  tools::ToolContext ctx{.tool = "test", .progress_style = ProgressOptions::Style::kSilent};
  const auto s = tools::run_import(o, ctx);
  REQUIRE_MESSAGE(s, s.error().what());
  CHECK(s->kind == "neus");
  CHECK(s->views == 49);
  CHECK(s->train == 43);
  CHECK(s->test == 6);
  CHECK(s->width == 400);
  CHECK(s->height == 300);

  const auto scene = tools::load_scene(RunDir(o.run_dir)).value();
  CHECK(scene.normalization.method == "neus_scale_mat");
  const auto arrays = read_npz(dtu / "cameras_sphere.npz").value();
  double max_angle = 0, max_centroid_err = 0, sum_centroid_err = 0, max_reproj = 0;
  int centre_outside_bbox = 0;
  for (std::size_t i = 0; i < scene.views.size(); ++i) {
    const auto& v = scene.views[i];
    CHECK(v.split == (i % 8 == 7 ? Split::kTest : Split::kTrain));
    // Faces the origin of the normalised frame.
    const Vec3 c = v.camera.center_in_world();
    const double cosang = v.camera.view_dir_in_world().dot(-c.normalized());
    max_angle = std::max(max_angle, std::acos(std::min(1.0, cosang)) * 180 / M_PI);
    // Same projection as P · scale_mat (for 1600x1200, pixel centres at integers) in mvgsr's
    // convention (pixel centres at +0.5), scaled to 400x300: x_ours = (x_P + 0.5) / 4.
    Mat4 world = Mat4::Identity(), scale = Mat4::Identity();
    for (int k = 0; k < 16; ++k) {
      world(k / 4, k % 4) =
          arrays.at("world_mat_" + std::to_string(i)).data[static_cast<std::size_t>(k)];
      scale(k / 4, k % 4) =
          arrays.at("scale_mat_" + std::to_string(i)).data[static_cast<std::size_t>(k)];
    }
    const Mat4 P = world * scale;
    for (const Vec3& p : {Vec3(0, 0, 0), Vec3(0.3, -0.2, 0.1), Vec3(-0.5, 0.4, -0.3)}) {
      const Vec4 h = P * p.homogeneous();
      const Vec2 ref = (Vec2(h.x() / h.z(), h.y() / h.z()) + Vec2(0.5, 0.5)) * 0.25;
      const Vec3 ours = v.camera.project(p);
      max_reproj = std::max(max_reproj, (ours.head<2>() - ref).norm());
    }
    // Object-mask centroid vs the projected scene centre.
    REQUIRE(v.has_object_mask);
    const auto mask = read_mask(RunDir(o.run_dir).scene().mask(MaskKind::kObject, v.name)).value();
    double sx = 0, sy = 0, n = 0;
    int x0 = mask.width(), y0 = mask.height(), x1 = 0, y1 = 0;
    for (int y = 0; y < mask.height(); ++y)
      for (int x = 0; x < mask.width(); ++x)
        if (mask.at(x, y)) {
          sx += x + 0.5;
          sy += y + 0.5;
          n += 1;
          x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x + 1),
          y1 = std::max(y1, y + 1);
        }
    REQUIRE(n > 0);
    const Vec3 centre = v.camera.project(Vec3::Zero());
    const double err = std::hypot(sx / n - centre.x(), sy / n - centre.y());
    max_centroid_err = std::max(max_centroid_err, err);
    sum_centroid_err += err;
    centre_outside_bbox += centre.x() < x0 || centre.x() > x1 || centre.y() < y0 || centre.y() > y1;
  }
  const double mean_centroid_err = sum_centroid_err / static_cast<double>(scene.views.size());
  MESSAGE("max angle view-dir vs origin "
          << max_angle << " deg, mask-centroid error mean " << mean_centroid_err << " max "
          << max_centroid_err << " px (400x300), max reprojection vs P*scale_mat " << max_reproj
          << " px");
  CHECK(max_angle < 20.0);
  // The house is not symmetric about the centre of its bounding sphere, so its mask centroid sits
  // off the projected centre by up to ~12 % of the width; the centre must still fall on the object.
  CHECK(mean_centroid_err < 35.0);
  CHECK(max_centroid_err < 60.0);
  CHECK(centre_outside_bbox == 0);
  // The pinhole model drops the calibration's tiny skew (|K01| ≈ 1e-4·fx): sub-1e-3 px.
  CHECK(max_reproj < 1e-3);
  CHECK(scene.normalization.camera_radius > 1.0);  // cameras are outside the unit object sphere
  // Neighbours: every training view has some, all within 60 degrees.
  const auto nbrs = load_neighbors(RunDir(o.run_dir), scene).value();
  for (std::size_t i = 0; i < nbrs.size(); ++i) {
    CHECK(!nbrs[i].empty());
    CHECK(nbrs[i].size() <= 8);
    for (const auto j : nbrs[i]) {
      CHECK(scene.view(j).split == Split::kTrain);
      CHECK(scene.view(j).camera.view_dir_in_world().dot(
                scene.views[i].camera.view_dir_in_world()) >= std::cos(M_PI / 3) - 1e-12);
    }
  }
}

TEST_CASE("tools/import: the split is configurable") {
  const auto dtu = test::dtu_scan24();
  if (!fs::exists(dtu / "cameras_sphere.npz")) return;
  test::ScratchDir dir("dtu_split");
  tools::ImportOptions o;
  o.input = dtu;
  o.run_dir = dir / "run";
  o.downscale = 8;
  o.split.test_every = 5;
  o.split.test_offset = 0;
  const auto s =
      tools::run_import(o, {.tool = "test", .progress_style = ProgressOptions::Style::kSilent});
  REQUIRE_MESSAGE(s, s.error().what());
  CHECK(s->test == 10);  // views 0, 5, ..., 45
  CHECK(s->train == 39);
}

TEST_CASE("tools/import: NeuS cameras move to mvgsr's pixel-centre convention") {
  // NeuS casts the ray of pixel (i, j) through K⁻¹(i, j, 1): pixel centres at integers. mvgsr's
  // rasterizer samples pixel (i, j) at (i + 0.5, j + 0.5). So a point that P maps to x lands at
  // x + 0.5 in the import, and at (x + 0.5) / s after a downscale by s (area averaging).
  for (const int downscale : {1, 2}) {
    CAPTURE(downscale);
    test::ScratchDir dir("neus_centre");
    test::make_neus_dataset(dir / "data", 3, 3, 32, 24);
    tools::ImportOptions o;
    o.input = dir / "data";
    o.run_dir = dir / "run";
    o.downscale = downscale;
    const auto s =
        tools::run_import(o, {.tool = "test", .progress_style = ProgressOptions::Style::kSilent});
    REQUIRE_MESSAGE(s, s.error().what());
    const auto scene = tools::load_scene(RunDir(o.run_dir)).value();
    REQUIRE(scene.views.size() == 3);
    for (int i = 0; i < 3; ++i) {
      const Camera neus = test::circle_camera(i, 3, 32, 24);  // what the npz holds, K·[R|t]
      const Camera& ours = scene.views[static_cast<std::size_t>(i)].camera;
      // The import normalises the frame; map the test point into it.
      const Vec3 p_world(0.2, -0.1, 0.3);
      const Vec3 p = scene.normalization.normalized_from_world * p_world;
      const Vec2 x = neus.project(p_world).head<2>();
      const Vec2 expect = (x + Vec2(0.5, 0.5)) / downscale;
      CHECK((ours.project(p).head<2>() - expect).norm() < 1e-9);
    }
  }
}
