// Import from each input kind, and the same scene through COLMAP and transforms.json agrees.
#include <doctest/doctest.h>

#include <opencv2/imgcodecs.hpp>

#include "fixtures.h"
#include "mvgsr/core/fs.h"
#include "mvgsr/tools/import.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {
tools::ToolContext quiet_ctx() {
  return {.tool = "test", .progress_style = ProgressOptions::Style::kSilent};
}

void check_same_cameras(const Scene& a, const Scene& b, double tol) {
  REQUIRE(a.views.size() == b.views.size());
  for (std::size_t i = 0; i < a.views.size(); ++i) {
    const auto& ca = a.views[i].camera;
    const auto& cb = b.views[i].camera;
    CHECK(a.views[i].name == b.views[i].name);
    CHECK((ca.cam_from_world.R - cb.cam_from_world.R).norm() < tol);
    CHECK((ca.cam_from_world.t - cb.cam_from_world.t).norm() < tol);
    CHECK(ca.intrinsics.fx == doctest::Approx(cb.intrinsics.fx).epsilon(1e-9));
    CHECK(ca.intrinsics.cx == doctest::Approx(cb.intrinsics.cx).epsilon(1e-9));
  }
}
}  // namespace

TEST_CASE("tools/import: COLMAP txt and bin give the same normalised scene, points included") {
  test::ScratchDir dir("imp_colmap");
  test::make_colmap_dataset(dir / "txt", 6, false);
  test::make_colmap_dataset(dir / "bin", 6, true);
  tools::ImportOptions o;
  o.input = dir / "txt";
  o.run_dir = dir / "run_txt";
  REQUIRE(tools::run_import(o, quiet_ctx()));
  o.input = dir / "bin";
  o.run_dir = dir / "run_bin";
  const auto s = tools::run_import(o, quiet_ctx());
  REQUIRE_MESSAGE(s, s.error().what());
  CHECK(s->kind == "colmap");
  CHECK(s->points == 1);
  const auto a = tools::load_scene(RunDir(dir / "run_txt")).value();
  const auto b = tools::load_scene(RunDir(dir / "run_bin")).value();
  check_same_cameras(a, b, 1e-12);
  // Normalisation: camera centres inside the unit sphere, the farthest at 1/1.1.
  double max_r = 0;
  for (const auto& v : a.views) max_r = std::max(max_r, v.camera.center_in_world().norm());
  CHECK(max_r == doctest::Approx(1 / 1.1).epsilon(1e-9));
  // The sparse point moved with the cameras: its projection is unchanged.
  const auto src = read_colmap_model(dir / "txt" / "sparse" / "0").value();
  const Camera src_cam{pinhole_intrinsics(src.cameras[0]), src.images[0].cam_from_world()};
  const Vec3 before = src_cam.project(src.points[0].xyz);
  const Vec3 after = a.views[0].camera.project(a.points[0].position);
  CHECK((before.head<2>() - after.head<2>()).norm() < 1e-5);  // points3D.ply stores float32
  CHECK(fs::exists(RunDir(dir / "run_txt").manifest("scene")));
}

TEST_CASE("tools/import: transforms.json written from a scene imports to the same cameras") {
  test::ScratchDir dir("imp_tf");
  test::make_colmap_dataset(dir / "data", 5, false);
  tools::ImportOptions o;
  o.input = dir / "data";
  o.run_dir = dir / "run";
  REQUIRE(tools::run_import(o, quiet_ctx()));
  const auto scene = tools::load_scene(RunDir(dir / "run")).value();
  // The run dir's images + a transforms.json next to them form a nerfstudio dataset.
  REQUIRE(write_transforms_json(dir / "run" / "scene" / "transforms.json", scene.views, "images"));
  tools::ImportOptions o2;
  o2.input = dir / "run" / "scene" / "transforms.json";
  o2.run_dir = dir / "run2";
  const auto s = tools::run_import(o2, quiet_ctx());
  REQUIRE_MESSAGE(s, s.error().what());
  CHECK(s->kind == "transforms");
  const auto again = tools::load_scene(RunDir(dir / "run2")).value();
  // Re-normalising an already normalised scene is the identity up to rounding.
  check_same_cameras(scene, again, 1e-9);
  // A field of the wrong type or an impossible size: an error naming the file, the frame and
  // the key (a string "k1" threw from inside nlohmann; w = 1e12 converted to int, undefined).
  const fs::path tf = dir / "run" / "scene" / "transforms.json";
  const Json good = read_json(tf).value();
  const auto refused = [&](const char* name, auto&& edit) {
    Json j = good;
    edit(j);
    const fs::path bad = dir / "run" / "scene" / name;
    REQUIRE(write_json(bad, j));
    tools::ImportOptions ob;
    ob.input = bad;
    ob.run_dir = dir / (std::string("bad_") + name);
    const auto r = tools::run_import(ob, quiet_ctx());
    REQUIRE_FALSE(r);
    CHECK_FALSE(fs::exists(ob.run_dir));
    return r.error().what();
  };
  const std::string k1 = refused("k1.json", [](Json& j) { j["frames"][1]["k1"] = "0.1"; });
  CHECK(k1.find("k1.json: frames[1]: \"k1\" must be a number") != std::string::npos);
  const std::string w = refused("w.json", [](Json& j) { j["frames"][0]["w"] = 1e12; });
  CHECK(w.find("w.json: frames[0]: \"w\"") != std::string::npos);
  CHECK(w.find("is not an image size") != std::string::npos);
}

TEST_CASE("tools/import: Blender camera_angle_x files and RGBA alpha masks") {
  test::ScratchDir dir("imp_blender");
  const int w = 20, h = 16;
  Json frames = Json::array();
  for (int i = 0; i < 3; ++i) {
    // RGBA image whose alpha is the object.
    cv::Mat rgba(h, w, CV_8UC4, cv::Scalar(10, 20, 30, 0));
    rgba(cv::Rect(5, 4, 8, 6)).setTo(cv::Scalar(200, 100, 50, 255));
    REQUIRE(cv::imwrite((dir / ("r_" + std::to_string(i) + ".png")).string(), rgba));
    const auto cam = test::circle_camera(i, 3, w, h);
    const Rigid3 c2w = cam.cam_from_world.inverse();
    Mat4 m = Mat4::Identity();
    m.topLeftCorner<3, 3>() = c2w.R * Vec3(1, -1, -1).asDiagonal();
    m.topRightCorner<3, 1>() = c2w.t;
    Json tm = Json::array();
    for (int r = 0; r < 4; ++r) tm.push_back({m(r, 0), m(r, 1), m(r, 2), m(r, 3)});
    frames.push_back({{"file_path", "./r_" + std::to_string(i)}, {"transform_matrix", tm}});
  }
  REQUIRE(write_json(dir / "transforms_train.json",
                     Json{{"camera_angle_x", 2 * std::atan(0.5 / 0.9)}, {"frames", frames}}));
  tools::ImportOptions o;
  o.input = dir.path();
  o.run_dir = dir / "run";
  o.split.test_every = 0;
  const auto s = tools::run_import(o, quiet_ctx());
  REQUIRE_MESSAGE(s, s.error().what());
  const auto scene = tools::load_scene(RunDir(dir / "run")).value();
  REQUIRE(scene.views.size() == 3);
  CHECK(scene.views[0].name == "train_r_0");
  CHECK(scene.views[0].camera.intrinsics.fx == doctest::Approx(0.9 * w));
  CHECK(scene.views[0].has_object_mask);
  const auto mask =
      read_mask(RunDir(dir / "run").scene().mask(MaskKind::kObject, "train_r_0")).value();
  CHECK(mask.at(6, 5) == 255);
  CHECK(mask.at(0, 0) == 0);
  // Cameras still look at the (normalised) origin region: the direction matches the source's.
  const auto src = test::circle_camera(0, 3, w, h);
  CHECK((scene.views[0].camera.cam_from_world.R - src.cam_from_world.R).norm() < 1e-9);
}

TEST_CASE("tools/import: downscaling scales intrinsics and images; distortion is removed") {
  test::ScratchDir dir("imp_down");
  test::make_colmap_dataset(dir / "data", 4, false, 64, 48);
  // Turn the camera into OPENCV with some distortion.
  auto model = read_colmap_model(dir / "data" / "sparse" / "0").value();
  model.cameras[0].model = ColmapCameraModel::kOpenCV;
  model.cameras[0].params = {0.9 * 64, 0.9 * 64, 32, 24, 0.05, -0.01, 0.001, 0.0005};
  REQUIRE(write_colmap_model_txt(dir / "data" / "sparse" / "0", model));
  tools::ImportOptions o;
  o.input = dir / "data";
  o.run_dir = dir / "run";
  o.downscale = 2;
  const auto s = tools::run_import(o, quiet_ctx());
  REQUIRE_MESSAGE(s, s.error().what());
  CHECK(s->width == 32);
  CHECK(s->height == 24);
  const auto scene = tools::load_scene(RunDir(dir / "run")).value();
  CHECK(scene.views[0].camera.intrinsics.fx == doctest::Approx(0.9 * 32));
  CHECK(scene.views[0].camera.intrinsics.cx == doctest::Approx(16));
  const auto img = read_image(RunDir(dir / "run").scene().image(scene.views[0].name)).value();
  CHECK(img.rgb.width() == 32);
}
