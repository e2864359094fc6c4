#pragma once
/// Lens undistortion to the pinhole camera with the same K (bilinear for images, nearest for
/// masks), for intrinsics that may have been rescaled; delegates to colmap.h's
/// undistort_to_pinhole (which handles the half-pixel convention). Sizes must match K.

#include "mvgsr/core/image.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/io/source.h"

namespace mvgsr {

[[nodiscard]] ImageF undistort_image(const ImageF& image, const Intrinsics& K, const Distortion& d);
[[nodiscard]] ImageU8 undistort_mask(const ImageU8& mask, const Intrinsics& K, const Distortion& d);

}  // namespace mvgsr
