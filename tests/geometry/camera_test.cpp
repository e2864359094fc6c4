#include "mvgsr/geometry/camera.h"

#include <doctest/doctest.h>

#include "mvgsr/core/random.h"

using namespace mvgsr;

TEST_CASE("geometry/camera: decompose_projection recovers K, R, t from any scale of P") {
  Rng rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    const Vec3 eye(rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(1, 3));
    const Camera cam{{800, 600, rng.uniform(300, 900), rng.uniform(300, 900), rng.uniform(350, 450),
                      rng.uniform(250, 350)},
                     look_at(eye, Vec3(rng.uniform(-0.2, 0.2), 0, 0), Vec3(0, 0, 1))};
    const double lambda =
        (trial % 2 ? -1 : 1) * rng.uniform(0.01, 100);  // P is defined up to scale and sign
    const Mat34 P = lambda * cam.intrinsics.K() * cam.cam_from_world.matrix();
    const auto got = decompose_projection(P, 800, 600);
    REQUIRE(got);
    CHECK(got->intrinsics.fx == doctest::Approx(cam.intrinsics.fx).epsilon(1e-9));
    CHECK(got->intrinsics.fy == doctest::Approx(cam.intrinsics.fy).epsilon(1e-9));
    CHECK(got->intrinsics.cx == doctest::Approx(cam.intrinsics.cx).epsilon(1e-9));
    CHECK((got->cam_from_world.R - cam.cam_from_world.R).norm() < 1e-9);
    CHECK((got->cam_from_world.t - cam.cam_from_world.t).norm() < 1e-9);
  }
  Mat34 bad = Mat34::Zero();
  CHECK_FALSE(decompose_projection(bad, 1, 1));
  bad(0, 0) = std::nan("");
  CHECK_FALSE(decompose_projection(bad, 1, 1));
}

TEST_CASE("geometry/camera: project and ray_in_world are inverse; similarity keeps projections") {
  const Camera cam{{64, 48, 50, 52, 31, 25}, look_at(Vec3(2, 1, 1), Vec3::Zero(), Vec3(0, 0, 1))};
  const Vec3 p(0.1, -0.2, 0.3);
  const Vec3 uvz = cam.project(p);
  const Vec3 back = cam.center_in_world() + cam.ray_in_world(uvz.x(), uvz.y()) * uvz.z();
  CHECK((back - p).norm() < 1e-12);
  const Sim3 s{2.5, Eigen::AngleAxisd(0.3, Vec3(0, 0, 1)).toRotationMatrix(), Vec3(1, 2, 3)};
  const Camera moved = cam.transformed(s);
  const Vec3 uvz2 = moved.project(s * p);
  CHECK((uvz2.head<2>() - uvz.head<2>()).norm() < 1e-9);
  CHECK(uvz2.z() == doctest::Approx(2.5 * uvz.z()));
  CHECK((s.inverse() * (s * p) - p).norm() < 1e-12);
  // look_at: image rows run along -up, the camera looks at the target.
  CHECK(cam.view_dir_in_world().dot((-cam.center_in_world()).normalized()) == doctest::Approx(1.0));
  CHECK(cam.cam_from_world.R.row(1).dot(Vec3(0, 0, 1)) < 0);
}

TEST_CASE("geometry/intrinsics: resizing scales focal length and principal point") {
  const Intrinsics k{800, 600, 1000, 1010, 401, 299};
  const auto h = k.resized(400, 300);
  CHECK(h.fx == 500);
  CHECK(h.cy == 149.5);
  CHECK(Intrinsics{0, 10, 1, 1, 0, 0}.validate().has_value() == false);
  CHECK(Intrinsics{10, 10, -1, 1, 0, 0}.validate().has_value() == false);
}
