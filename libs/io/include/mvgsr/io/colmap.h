#pragma once
/// COLMAP sparse models (`cameras`, `images`, `points3D` as `.bin` or `.txt`), read and written
/// byte-for-byte as COLMAP 3.8 does, plus the camera-model helpers the scene loader needs
/// (pinhole intrinsics, undistortion to a pinhole camera).
///
/// The model is plain data in file order. Values are kept exactly as stored (quaternions are not
/// renormalised on read), so bin → txt → bin reproduces the original bytes. Every error message
/// starts with the path of the file at fault and, for text files, the line number.
///
/// Pixel convention: COLMAP and mvgsr (geometry/camera.h) both put the centre of pixel (0,0) at
/// (0.5, 0.5), so COLMAP's principal point is used unchanged in `Intrinsics`.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/core/strong_id.h"
#include "mvgsr/geometry/camera.h"

namespace mvgsr {

/// The COLMAP camera models mvgsr handles; values are COLMAP's model ids. COLMAP's other models
/// (OPENCV_FISHEYE = 5, FULL_OPENCV = 6, FOV = 7, SIMPLE_RADIAL_FISHEYE = 8, RADIAL_FISHEYE = 9,
/// THIN_PRISM_FISHEYE = 10) are rejected with kUnsupported.
enum class ColmapCameraModel : int {
  kSimplePinhole = 0,  ///< f, cx, cy
  kPinhole = 1,        ///< fx, fy, cx, cy
  kSimpleRadial = 2,   ///< f, cx, cy, k
  kRadial = 3,         ///< f, cx, cy, k1, k2
  kOpenCV = 4,         ///< fx, fy, cx, cy, k1, k2, p1, p2
};

/// COLMAP's "no 3D point" marker: -1 in text files, UINT64_MAX (int64 −1) in binary files.
inline constexpr Point3DId kInvalidPoint3DId{std::numeric_limits<std::uint64_t>::max()};

struct ColmapCamera {
  CameraId id;
  ColmapCameraModel model = ColmapCameraModel::kPinhole;
  int width = 0;               ///< pixels, > 0
  int height = 0;              ///< pixels, > 0
  std::vector<double> params;  ///< exactly colmap_param_count(model) values, in COLMAP's order

  bool operator==(const ColmapCamera&) const = default;
};

/// One registered image. The pose is world-to-camera (`cam_from_world`), as COLMAP stores it.
/// (The 32-byte aligned quaternion comes first only to avoid padding.)
struct ColmapImage {
  /// Rotation of cam_from_world as stored (QW QX QY QZ), not renormalised; non-zero norm.
  Eigen::Quaterniond cam_from_world_rotation = Eigen::Quaterniond::Identity();
  Vec3 cam_from_world_translation = Vec3::Zero();
  ImageId id;
  CameraId camera_id;
  std::string name;            ///< relative image path, may contain '/'
  std::vector<Vec2> points2d;  ///< keypoints in pixels (pixel (0,0) centre at (0.5, 0.5))
  /// Same length as points2d; kInvalidPoint3DId where the keypoint has no 3D point.
  std::vector<Point3DId> point3d_ids;

  /// The pose as a rigid transform (quaternion normalised).
  [[nodiscard]] Rigid3 cam_from_world() const {
    return Rigid3::from_quat(cam_from_world_rotation, cam_from_world_translation);
  }
  /// Exact comparison of every field (quaternion coefficient by coefficient).
  bool operator==(const ColmapImage& other) const;
};

struct ColmapTrackElement {
  ImageId image_id;
  std::uint32_t point2d_idx = 0;  ///< index into that image's points2d
  bool operator==(const ColmapTrackElement&) const = default;
};

struct ColmapPoint3D {
  Point3DId id;
  Vec3 xyz = Vec3::Zero();  ///< position in world
  std::array<std::uint8_t, 3> rgb{};
  double error = 0.0;  ///< mean reprojection error in pixels, as stored
  std::vector<ColmapTrackElement> track;

  bool operator==(const ColmapPoint3D& other) const;
};

/// A sparse model in file order (COLMAP itself writes in hash-map order, neither sorted by id nor
/// in its input's order).
struct ColmapModel {
  std::vector<ColmapCamera> cameras;
  std::vector<ColmapImage> images;
  std::vector<ColmapPoint3D> points;

  bool operator==(const ColmapModel&) const = default;
};

// --- camera models --------------------------------------------------------------------------

/// Number of parameters of a model (3, 4, 4, 5, 8).
[[nodiscard]] int colmap_param_count(ColmapCameraModel model);
/// COLMAP's name of a model ("SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV").
[[nodiscard]] std::string_view colmap_model_name(ColmapCameraModel model);
/// Errors: kUnsupported for COLMAP models mvgsr does not handle ("FOV") and unknown names.
[[nodiscard]] Result<ColmapCameraModel> colmap_model_from_name(std::string_view name);
/// Errors: kUnsupported for ids other than 0..4 (naming the COLMAP model where it has one).
[[nodiscard]] Result<ColmapCameraModel> colmap_model_from_id(int id);

/// Pinhole part of a camera: fx, fy, cx, cy (SIMPLE_* models use f for both focal lengths);
/// distortion is ignored. Requires a camera with the right parameter count (aborts otherwise).
[[nodiscard]] Intrinsics pinhole_intrinsics(const ColmapCamera& camera);
/// True when the camera has no distortion: a pinhole model, or a distortion model whose
/// coefficients are all exactly zero.
[[nodiscard]] bool is_pinhole(const ColmapCamera& camera);

/// Checks one camera: positive size, parameter count matching the model, finite parameters.
/// Errors: kParse, naming the camera id.
[[nodiscard]] Result<void> validate_colmap_camera(const ColmapCamera& camera);

/// Checks a whole model: valid cameras; unique camera, image and point ids; every image's camera
/// exists; finite poses with a non-zero quaternion; points2d and point3d_ids of equal length;
/// every referenced 3D point exists; every track element names an existing image and keypoint.
/// Errors: kParse (bad values), kInconsistent (references, duplicate ids).
[[nodiscard]] Result<void> validate_colmap_model(const ColmapModel& model);

// --- files ----------------------------------------------------------------------------------

/// Reads `dir/{cameras,images,points3D}.bin` when all three exist, else the `.txt` files (COLMAP's
/// own rule). Errors: kNotFound (no model / a missing file, named), kParse (malformed or
/// truncated content), kUnsupported (camera model), kInconsistent (references between files).
[[nodiscard]] Result<ColmapModel> read_colmap_model(const std::filesystem::path& dir);
/// Reads the text model. Errors as read_colmap_model, with "path line N: …" messages.
[[nodiscard]] Result<ColmapModel> read_colmap_model_txt(const std::filesystem::path& dir);
/// Reads the binary model. Truncation: "path: truncated: expected N more bytes at offset X".
[[nodiscard]] Result<ColmapModel> read_colmap_model_bin(const std::filesystem::path& dir);

/// Writes the text model as COLMAP 3.8 does (same header comments, numbers as %.17g, so values
/// round-trip exactly), in model order, each file atomically; creates `dir`.
/// Errors: kInvalidArgument for a model that fails validate_colmap_model or whose image names
/// cannot be stored in a text line (empty, newline, leading/trailing whitespace); kIo.
[[nodiscard]] Result<void> write_colmap_model_txt(const std::filesystem::path& dir,
                                                  const ColmapModel& model);
/// Writes the binary model (little-endian, COLMAP 3.8 layout), in model order, atomically.
/// Errors: kInvalidArgument (invalid model, image name containing '\0'), kIo.
[[nodiscard]] Result<void> write_colmap_model_bin(const std::filesystem::path& dir,
                                                  const ColmapModel& model);

// --- undistortion ---------------------------------------------------------------------------

/// Resamples an image of a distorted camera (SIMPLE_RADIAL, RADIAL, OPENCV) into the pinhole
/// camera with the same fx, fy, cx, cy and size (bilinear; pixels whose source lies outside the
/// image become 0). Pinhole cameras are returned unchanged. Unlike COLMAP's undistorter the
/// camera matrix is not re-fitted, so a strongly distorted border may be cropped or left black.
/// The image may have 1 to 4 channels. Errors: kInvalidArgument (image size differs from the
/// camera's, bad channel count, invalid camera), kInternal (OpenCV failure).
[[nodiscard]] Result<std::pair<ImageF, Intrinsics>> undistort_to_pinhole(
    const ImageF& image, const ColmapCamera& camera);
/// The same mapping for a 1-channel mask with nearest-neighbour sampling (values stay 0/255;
/// outside the source image: 0). Errors as undistort_to_pinhole.
[[nodiscard]] Result<ImageU8> undistort_mask(const ImageU8& mask, const ColmapCamera& camera);

}  // namespace mvgsr
