#include "mvgsr/io/undistort.h"

#include "mvgsr/core/check.h"
#include "mvgsr/io/colmap.h"

namespace mvgsr {

namespace {
/// The OPENCV camera model holds every distortion we support; the remap itself (and its
/// half-pixel convention) lives in colmap.cpp's undistort_to_pinhole.
ColmapCamera as_opencv_camera(const Intrinsics& K, const Distortion& d) {
  return {CameraId(1),
          ColmapCameraModel::kOpenCV,
          K.width,
          K.height,
          {K.fx, K.fy, K.cx, K.cy, d.k1, d.k2, d.p1, d.p2}};
}
}  // namespace

ImageF undistort_image(const ImageF& image, const Intrinsics& K, const Distortion& d) {
  auto r = undistort_to_pinhole(image, as_opencv_camera(K, d));
  MVGSR_CHECK(r.has_value(), "undistort_image: image size must match the intrinsics");
  return std::move(r->first);
}

ImageU8 undistort_mask(const ImageU8& mask, const Intrinsics& K, const Distortion& d) {
  auto r = undistort_mask(mask, as_opencv_camera(K, d));
  MVGSR_CHECK(r.has_value(), "undistort_mask: mask size must match the intrinsics");
  return std::move(*r);
}

}  // namespace mvgsr
