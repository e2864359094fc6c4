#pragma once
// Small generated scenes for the rasterizer tests, built in camera space and moved to world.

#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/random.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/splat/reference.h"

namespace mvgsr::test {

/// An off-centre pinhole camera, rotated and translated so that world ≠ camera frame.
inline Camera test_camera(int width, int height, double focal = 0.0) {
  Camera cam;
  const double f = focal > 0 ? focal : 0.9 * width;
  cam.intrinsics = {width, height, f, f * 1.02, 0.5 * width + 0.7, 0.5 * height - 0.4};
  cam.cam_from_world = look_at(Vec3(0.4, -0.3, -3.0), Vec3(0.05, 0.02, 0.0), Vec3(0.1, -1.0, 0.05));
  return cam;
}

/// World point of a camera-space point.
inline Vec3 world_of(const Camera& cam, const Vec3& p_cam) {
  return cam.cam_from_world.R.transpose() * (p_cam - cam.cam_from_world.t);
}

/// Camera-space point that projects to pixel coordinates (u, v) at depth z.
inline Vec3 cam_point(const Camera& cam, double u, double v, double z) {
  const auto& k = cam.intrinsics;
  return {(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z};
}

struct GaussianSpec {
  Vec3 p_cam;                   // camera-space mean
  Vec3 log_scale;               // three distinct values (the normal axis must be unambiguous)
  Eigen::Quaterniond rotation;  // any rotation
  double opacity;
};

/// Appends a Gaussian with random SH (degree of `g`) around a random base colour.
inline void add_gaussian(GaussianSet& g, const Camera& cam, const GaussianSpec& s, Rng& rng,
                         double sh_sigma = 0.15) {
  const std::size_t i = g.size();
  g.resize(i + 1);
  const Vec3 mu = world_of(cam, s.p_cam);
  for (int k = 0; k < 3; ++k) {
    g.means[3 * i + k] = static_cast<float>(mu[k]);
    g.log_scales[3 * i + k] = static_cast<float>(s.log_scale[k]);
  }
  // Unnormalised quaternion on purpose (length 0.7..1.4).
  const double len = rng.uniform(0.7, 1.4);
  g.quats[4 * i] = static_cast<float>(len * s.rotation.w());
  g.quats[4 * i + 1] = static_cast<float>(len * s.rotation.x());
  g.quats[4 * i + 2] = static_cast<float>(len * s.rotation.y());
  g.quats[4 * i + 3] = static_cast<float>(len * s.rotation.z());
  g.opacity_logits[i] = static_cast<float>(std::log(s.opacity / (1 - s.opacity)));
  const int K = g.coeffs();
  for (int c = 0; c < 3; ++c) {
    g.sh[(i * K) * 3 + c] = static_cast<float>(rng.uniform(-1.2, 1.2));
    for (int k = 1; k < K; ++k)
      g.sh[(i * K + k) * 3 + c] = static_cast<float>(sh_sigma * rng.normal());
  }
}

inline Eigen::Quaterniond random_rotation(Rng& rng) {
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  return q.normalized();
}

/// log-scales (a, b, c) with a random permutation so the smallest axis varies, and ties avoided.
inline Vec3 distinct_log_scales(Rng& rng, double lo, double hi, double flat_ratio) {
  const double a = rng.uniform(lo, hi);
  const double b = a + rng.uniform(0.15, 0.5) * (rng.uniform() < 0.5 ? -1 : 1);
  const double c = std::min(a, b) + std::log(flat_ratio);
  Vec3 s(a, b, c);
  const int perm = static_cast<int>(rng.uniform_int(0, 2));
  std::swap(s[2], s[perm]);
  return s;
}

/// A random scene of `n` Gaussians in front of the camera, footprints of a few pixels.
inline GaussianSet random_scene(const Camera& cam, int n, std::uint64_t seed, int sh_degree = 3,
                                double opacity_lo = 0.35, double opacity_hi = 0.95) {
  Rng rng(seed);
  GaussianSet g;
  g.sh_degree = sh_degree;
  const auto& k = cam.intrinsics;
  for (int i = 0; i < n; ++i) {
    const double z = rng.uniform(1.5, 4.0);
    const Vec3 p = cam_point(cam, rng.uniform(-2, k.width + 2), rng.uniform(-2, k.height + 2), z);
    // Footprint 1..6 px.
    const double px = rng.uniform(1.0, 6.0);
    const double base = std::log(px * z / k.fx);
    add_gaussian(g, cam,
                 {p, distinct_log_scales(rng, base - 0.3, base + 0.3, 0.1), random_rotation(rng),
                  rng.uniform(opacity_lo, opacity_hi)},
                 rng);
  }
  return g;
}

/// Random per-pixel loss weights in [−1, 1] for a map of `channels` channels.
inline ImageF random_weights(int w, int h, int channels, std::uint64_t seed) {
  Rng rng(seed);
  ImageF img(w, h, channels);
  for (float& v : img.data()) v = static_cast<float>(rng.uniform(-1, 1));
  return img;
}

}  // namespace mvgsr::test
