#pragma once
/// Camera geometry. Convention (docs/conventions.md): OpenCV camera frame, x right, y down,
/// z forward; pixel centres at integer + 0.5 in continuous image coordinates, i.e. the pixel (0,0)
/// covers [0,1)², and K maps camera rays to these continuous coordinates (COLMAP's convention).
/// Transforms are named `b_from_a`; points `p_in_a`.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "mvgsr/core/result.h"

namespace mvgsr {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Vec4 = Eigen::Vector4d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Mat34 = Eigen::Matrix<double, 3, 4>;

/// Pinhole intrinsics of one image size.
struct Intrinsics {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;

  [[nodiscard]] Mat3 K() const {
    Mat3 k;
    k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    return k;
  }
  /// Intrinsics for the image resized to (w, h): scales f and c by w/width and h/height.
  [[nodiscard]] Intrinsics resized(int w, int h) const;
  /// Checks positive size and focal lengths, finite values.
  [[nodiscard]] Result<void> validate() const;
};

/// A rigid transform b_from_a: p_in_b = R * p_in_a + t.
struct Rigid3 {
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();

  [[nodiscard]] Vec3 operator*(const Vec3& p) const { return R * p + t; }
  [[nodiscard]] Rigid3 operator*(const Rigid3& o) const { return {R * o.R, R * o.t + t}; }
  [[nodiscard]] Rigid3 inverse() const { return {R.transpose(), -R.transpose() * t}; }
  [[nodiscard]] Mat34 matrix() const {
    Mat34 m;
    m << R, t;
    return m;
  }
  [[nodiscard]] Eigen::Quaterniond rotation_quat() const {
    return Eigen::Quaterniond(R).normalized();
  }
  static Rigid3 from_quat(const Eigen::Quaterniond& q, const Vec3& t) {
    return {q.normalized().toRotationMatrix(), t};
  }
};

/// A similarity b_from_a: p_in_b = scale * R * p_in_a + t.
struct Sim3 {
  double scale = 1.0;
  Mat3 R = Mat3::Identity();
  Vec3 t = Vec3::Zero();
  [[nodiscard]] Vec3 operator*(const Vec3& p) const { return scale * (R * p) + t; }
  [[nodiscard]] Sim3 inverse() const {
    return {1.0 / scale, R.transpose(), -(R.transpose() * t) / scale};
  }
  [[nodiscard]] Mat4 matrix() const;
};

/// A posed pinhole camera.
struct Camera {
  Intrinsics intrinsics;
  Rigid3 cam_from_world;

  [[nodiscard]] Vec3 center_in_world() const {
    return -cam_from_world.R.transpose() * cam_from_world.t;
  }
  /// Unit viewing direction (camera +z) in world.
  [[nodiscard]] Vec3 view_dir_in_world() const { return cam_from_world.R.row(2).transpose(); }
  /// Projects a world point; returns pixel coordinates and depth (z in camera).
  [[nodiscard]] Vec3 project(const Vec3& p_in_world) const;
  /// Ray direction in world (unnormalised, z_cam = 1) through continuous pixel coordinates (u, v).
  [[nodiscard]] Vec3 ray_in_world(double u, double v) const;
  /// Camera seen in a frame where p_new = sim * p_old (scale changes t, not R).
  [[nodiscard]] Camera transformed(const Sim3& new_from_old) const;
};

/// A look-at camera: centre `eye`, looking at `target`, with `up` roughly world up (y-down
/// image rows follow -up).
[[nodiscard]] Rigid3 look_at(const Vec3& eye, const Vec3& target, const Vec3& up);

/// Decomposes P = K [R | t] (3×4, any scale) into intrinsics and a pose with positive fx, fy.
/// Errors: kParse when P is singular or not finite.
[[nodiscard]] Result<Camera> decompose_projection(const Mat34& P, int width, int height);

/// True when every coefficient is finite.
template <typename Derived>
bool all_finite(const Eigen::MatrixBase<Derived>& m) {
  return m.allFinite();
}

}  // namespace mvgsr
