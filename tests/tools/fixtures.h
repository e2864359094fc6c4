#pragma once
// Tiny datasets written on the fly for the tool tests: COLMAP (txt/bin) and NeuS layouts.

#include <string>

#include "mvgsr/core/random.h"
#include "mvgsr/io/colmap.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/npz.h"
#include "test_util.h"

namespace mvgsr::test {

inline ImageF random_image(int w, int h, std::uint64_t seed) {
  Rng rng(seed);
  ImageF img(w, h, 3);
  for (auto& v : img.data()) v = static_cast<float>(rng.uniform());
  return img;
}

/// Cameras on a circle looking at the origin.
inline Camera circle_camera(int i, int n, int w, int h) {
  const double a = 2 * M_PI * i / n;
  const Vec3 eye(3 * std::cos(a), 3 * std::sin(a), 1.0);
  return {{w, h, 0.9 * w, 0.9 * w, w / 2.0, h / 2.0}, look_at(eye, Vec3::Zero(), Vec3(0, 0, 1))};
}

/// `dir/images/NNN.png` + `dir/sparse/0/*.txt|bin`.
inline void make_colmap_dataset(const fs::path& dir, int n = 4, bool binary = false, int w = 32,
                                int h = 24) {
  ColmapModel model;
  model.cameras.push_back(
      {CameraId(1), ColmapCameraModel::kPinhole, w, h, {0.9 * w, 0.9 * w, w / 2.0, h / 2.0}});
  for (int i = 0; i < n; ++i) {
    const auto cam = circle_camera(i, n, w, h);
    ColmapImage im;
    im.id = ImageId(static_cast<std::uint32_t>(i + 1));
    im.cam_from_world_rotation = Eigen::Quaterniond(cam.cam_from_world.R);
    im.cam_from_world_translation = cam.cam_from_world.t;
    im.camera_id = CameraId(1);
    char name[16];
    std::snprintf(name, sizeof name, "%03d.png", i);
    im.name = name;
    model.images.push_back(im);
    REQUIRE(write_image(dir / "images" / name, random_image(w, h, static_cast<std::uint64_t>(i))));
  }
  ColmapPoint3D p;
  p.id = Point3DId(1);
  p.xyz = Vec3(0.1, 0.2, 0.3);
  p.rgb = {10, 20, 30};
  model.points.push_back(p);
  const auto sparse = dir / "sparse" / "0";
  const auto written =
      binary ? write_colmap_model_bin(sparse, model) : write_colmap_model_txt(sparse, model);
  REQUIRE(written.has_value());
}

/// `dir/image/NNNNNN.png`, `dir/mask/NNN.png`, `dir/cameras_sphere.npz` (n cameras unless
/// overridden).
inline void make_neus_dataset(const fs::path& dir, int n_images = 3, int n_cameras = 3, int w = 32,
                              int h = 24) {
  std::vector<NpzEntry> entries;
  for (int i = 0; i < n_cameras; ++i) {
    const auto cam = circle_camera(i, n_cameras, w, h);
    Mat4 world = Mat4::Identity();
    world.topRows<3>() = cam.intrinsics.K() * cam.cam_from_world.matrix();
    std::vector<double> wm(world.data(), world.data() + 16), sm(16, 0.0);
    Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>>(wm.data()) = world;
    sm[0] = sm[5] = sm[10] = sm[15] = 1.0;
    entries.push_back({"world_mat_" + std::to_string(i),
                       encode_npy(wm, std::vector<std::size_t>{4, 4}, NpyDtype::kFloat64)});
    entries.push_back({"scale_mat_" + std::to_string(i),
                       encode_npy(sm, std::vector<std::size_t>{4, 4}, NpyDtype::kFloat64)});
  }
  REQUIRE(write_npz(dir / "cameras_sphere.npz", entries, false));
  for (int i = 0; i < n_images; ++i) {
    char name[16], mname[16];
    std::snprintf(name, sizeof name, "%06d.png", i);
    std::snprintf(mname, sizeof mname, "%03d.png", i);
    REQUIRE(write_image(dir / "image" / name, random_image(w, h, static_cast<std::uint64_t>(i))));
    ImageU8 m(w, h, 1);
    for (int y = h / 4; y < 3 * h / 4; ++y)
      for (int x = w / 4; x < 3 * w / 4; ++x) m.at(x, y) = 255;
    REQUIRE(write_mask(dir / "mask" / mname, m));
  }
}

}  // namespace mvgsr::test
