#include "mvgsr/scene/scene.h"

#include <doctest/doctest.h>

#include <cmath>

using namespace mvgsr;

namespace {
Scene ring_scene(int n, double radius) {
  Scene s;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    View v;
    v.name = std::to_string(i);
    v.camera = {
        {64, 48, 50, 50, 32, 24},
        look_at(Vec3(radius * std::cos(a), radius * std::sin(a), 0), Vec3::Zero(), Vec3(0, 0, 1))};
    s.views.push_back(v);
  }
  return s;
}
}  // namespace

TEST_CASE("scene/split: every 8th view by default, configurable") {
  Scene s = ring_scene(49, 1);
  assign_split(s, {});
  CHECK(s.indices(Split::kTest).size() == 6);
  CHECK(s.indices(Split::kTrain).size() == 43);
  CHECK(s.views[7].split == Split::kTest);
  CHECK(s.views[0].split == Split::kTrain);
  assign_split(s, {.test_every = 8, .test_offset = 0});
  CHECK(s.indices(Split::kTest).size() == 7);
  assign_split(s, {.test_every = 0});
  CHECK(s.indices(Split::kTest).empty());
  CHECK_FALSE(SplitOptions{.test_every = 1}.validate());
  CHECK_FALSE(SplitOptions{.test_every = 4, .test_offset = 4}.validate());
}

TEST_CASE("scene/neighbors: angle and distance limits, sorted by distance, train views only") {
  Scene s = ring_scene(36, 1.0);  // 10 degrees apart on a unit circle
  assign_split(s, {.test_every = 0});
  s.views[1].split = Split::kTest;
  const auto nbrs = select_neighbors(
      s, {.max_neighbors = 8, .max_angle_deg = 35, .min_distance = 0.01, .max_distance = 1.5});
  // View 0: neighbours at ±10, ±20, ±30 degrees, minus the test view 1 → 35, 2, 34, 3, 33.
  REQUIRE(nbrs[0].size() == 5);
  CHECK(nbrs[0][0].value() == 35);
  for (const auto j : nbrs[0]) CHECK(j.value() != 1);
  double last = 0;
  for (const auto j : nbrs[0]) {
    const double d =
        (s.views[0].camera.center_in_world() - s.views[j.value()].camera.center_in_world()).norm();
    CHECK(d >= last - 1e-12);
    last = d;
  }
  const auto close = select_neighbors(
      s, {.max_neighbors = 8, .max_angle_deg = 180, .min_distance = 0.01, .max_distance = 0.2});
  CHECK(close[0].size() == 1);  // only view 35 (0.174 away); 1 is a test view
}

TEST_CASE("scene/normalization: camera centroid to the origin, radius 1/1.1") {
  Scene s = ring_scene(12, 5.0);
  for (auto& v : s.views) v.camera = v.camera.transformed({1.0, Mat3::Identity(), Vec3(10, -3, 2)});
  std::vector<Camera> cams;
  for (const auto& v : s.views) cams.push_back(v.camera);
  const auto n = normalization_from_cameras(cams);
  const Vec3 probe(10.5, -3, 2);  // a world point; its projection must not change
  const Vec3 before = s.views[3].camera.project(probe);
  s.points.push_back({probe, Eigen::Vector3f::Zero()});
  apply_normalization(s, n);
  for (const auto& v : s.views)
    CHECK(v.camera.center_in_world().norm() == doctest::Approx(1 / 1.1));
  const Vec3 after = s.views[3].camera.project(s.points[0].position);
  CHECK((before.head<2>() - after.head<2>()).norm() < 1e-9);
  CHECK(after.z() == doctest::Approx(before.z() * n.normalized_from_world.scale));
}

TEST_CASE("scene/json: scene.json round-trips and rejects bad files with the key named") {
  Scene s = ring_scene(5, 2.0);
  assign_split(s, {.test_every = 2, .test_offset = 0});
  s.views[2].has_object_mask = true;
  const auto j = scene_to_json(s);
  const auto back = scene_from_json(j, "scene.json");
  REQUIRE(back);
  REQUIRE(back->views.size() == 5);
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(back->views[i].camera.cam_from_world.R == s.views[i].camera.cam_from_world.R);
    CHECK(back->views[i].camera.cam_from_world.t == s.views[i].camera.cam_from_world.t);
    CHECK(back->views[i].split == s.views[i].split);
  }
  CHECK(back->views[2].has_object_mask);
  auto broken = j;
  broken["views"][1].erase("fx");
  const auto r = scene_from_json(broken, "scene.json");
  REQUIRE_FALSE(r);
  CHECK(r.error().what().find("views[1]") != std::string::npos);
  CHECK(r.error().what().find("fx") != std::string::npos);
}
