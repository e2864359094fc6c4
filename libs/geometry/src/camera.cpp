#include "mvgsr/geometry/camera.h"

#include <cmath>
#include <string>

namespace mvgsr {

Intrinsics Intrinsics::resized(int w, int h) const {
  const double sx = static_cast<double>(w) / width;
  const double sy = static_cast<double>(h) / height;
  return {w, h, fx * sx, fy * sy, cx * sx, cy * sy};
}

Result<void> Intrinsics::validate() const {
  if (width <= 0 || height <= 0)
    return fail(ErrorCode::kParse, "image size " + std::to_string(width) + "x" +
                                       std::to_string(height) + " is not positive");
  if (!(std::isfinite(fx) && std::isfinite(fy) && std::isfinite(cx) && std::isfinite(cy)))
    return fail(ErrorCode::kParse, "intrinsics contain NaN or infinity");
  if (fx <= 0 || fy <= 0) return fail(ErrorCode::kParse, "focal length must be positive");
  return ok();
}

Mat4 Sim3::matrix() const {
  Mat4 m = Mat4::Identity();
  m.topLeftCorner<3, 3>() = scale * R;
  m.topRightCorner<3, 1>() = t;
  return m;
}

Vec3 Camera::project(const Vec3& p_in_world) const {
  const Vec3 p = cam_from_world * p_in_world;
  const auto& k = intrinsics;
  return {k.fx * p.x() / p.z() + k.cx, k.fy * p.y() / p.z() + k.cy, p.z()};
}

Vec3 Camera::ray_in_world(double u, double v) const {
  const auto& k = intrinsics;
  const Vec3 d_cam((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
  return cam_from_world.R.transpose() * d_cam;
}

Camera Camera::transformed(const Sim3& new_from_old) const {
  // p_cam = R p_old + t, p_old = (R_s^T (p_new - t_s)) / s
  // => p_cam = (R R_s^T / s)(p_new - t_s) + t; scale the camera frame by s to keep R orthonormal:
  // p_cam' = s p_cam = R R_s^T p_new + (s t - R R_s^T t_s).
  Camera out = *this;
  const Mat3 R_new = cam_from_world.R * new_from_old.R.transpose();
  out.cam_from_world.R = R_new;
  out.cam_from_world.t = new_from_old.scale * cam_from_world.t - R_new * new_from_old.t;
  return out;
}

Rigid3 look_at(const Vec3& eye, const Vec3& target, const Vec3& up) {
  const Vec3 z = (target - eye).normalized();
  Vec3 x = z.cross(up);  // with y = z × x this makes image rows (y) run along −up
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  const Vec3 y = z.cross(x);
  Mat3 R;  // rows are the camera axes in world
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return {R, -R * eye};
}

Result<Camera> decompose_projection(const Mat34& P, int width, int height) {
  if (!P.allFinite()) return fail(ErrorCode::kParse, "projection matrix contains NaN or infinity");
  const Mat3 M = P.leftCols<3>();
  if (std::abs(M.determinant()) < 1e-12)
    return fail(ErrorCode::kParse, "projection matrix is singular");
  // RQ decomposition of M = K R via QR of the row-reversed transpose.
  Mat3 flip;
  flip << 0, 0, 1, 0, 1, 0, 1, 0, 0;
  const Mat3 A = (flip * M).transpose();
  Eigen::HouseholderQR<Mat3> qr(A);
  Mat3 Q = qr.householderQ();
  Mat3 Rm = qr.matrixQR().triangularView<Eigen::Upper>();
  Mat3 K = flip * Rm.transpose() * flip;
  Mat3 R = flip * Q.transpose();
  // Make the diagonal of K positive.
  for (int i = 0; i < 3; ++i) {
    if (K(i, i) < 0) {
      K.col(i) *= -1;
      R.row(i) *= -1;
    }
  }
  // P = λ K0 [R0 | t0]; here K = |λ| K0, so K⁻¹ p4 = sign(λ) t0 and the sign is fixed below.
  Vec3 t = K.inverse() * P.col(3);
  K /= K(2, 2);
  if (R.determinant() < 0) {  // P had negative overall scale
    R = -R;
    t = -t;
  }
  Camera cam;
  cam.intrinsics = {width, height, K(0, 0), K(1, 1), K(0, 2), K(1, 2)};
  cam.cam_from_world = {R, t};
  MVGSR_TRY_VOID(cam.intrinsics.validate());
  return cam;
}

}  // namespace mvgsr
