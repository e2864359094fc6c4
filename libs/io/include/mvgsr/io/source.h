#pragma once
/// Input scenes before import: what each reader (COLMAP, NeuS/IDR, transforms.json) found —
/// image files, cameras in the source frame, optional masks and sparse points. `mvgsr-import`
/// turns a SourceScene into the run dir's normalised scene.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/scene/scene.h"

namespace mvgsr {

/// Lens distortion of a source camera, in COLMAP's parameterisation (k1, k2, p1, p2; zeros where
/// a model lacks a term). Images with distortion are undistorted to the pinhole `camera`.
struct Distortion {
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  [[nodiscard]] bool is_zero() const { return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0; }
};

struct SourceView {
  std::string name;  ///< unique stem used in the run dir
  std::filesystem::path image_path;
  Camera camera;  ///< intrinsics for `camera.intrinsics.width/height`
  Distortion distortion;
  std::optional<std::filesystem::path> object_mask_path;
};

struct SourceScene {
  std::string kind;  ///< "colmap", "neus", "transforms"
  std::filesystem::path path;
  std::vector<SourceView> views;
  std::vector<ScenePoint> points;  ///< in the source frame
  /// Set when the source defines its own normalised frame (NeuS scale_mat); otherwise import
  /// normalises from the cameras.
  std::optional<Normalization> normalization;
};

/// COLMAP sparse model (`.bin` or `.txt`) plus its images folder. PINHOLE/SIMPLE_PINHOLE cameras
/// are used as they are; SIMPLE_RADIAL, RADIAL and OPENCV carry their distortion for undistortion.
/// points3D become the sparse points. Views are sorted by image name.
[[nodiscard]] Result<SourceScene> read_colmap_source(const std::filesystem::path& sparse_dir,
                                                     const std::filesystem::path& images_dir);

/// NeuS/IDR folder: `cameras_sphere.npz` (world_mat_i, scale_mat_i), `image/`, optional `mask/`.
/// P·scale_mat is decomposed into K, R, t (cameras in the normalised frame). The calibration's
/// image size is not stored in the npz: it is `calib_width/height` when given, else the image size
/// times the power of two that puts the principal point nearest the image centre (DTU: 2).
struct NeusReadOptions {
  int calib_width = 0;   ///< 0 = infer
  int calib_height = 0;  ///< 0 = infer
};
[[nodiscard]] Result<SourceScene> read_neus_source(const std::filesystem::path& dir,
                                                   const NeusReadOptions& options = {});

/// nerfstudio / Blender `transforms.json` (file or folder containing `transforms.json`, or
/// `transforms_train.json` + `transforms_test.json`): camera_to_world in OpenGL convention,
/// `camera_angle_x` or `fl_x/fl_y/cx/cy/w/h` (global or per frame), k1/k2/p1/p2 distortion,
/// optional per-frame `mask_path`. File paths without extension get `.png` (Blender).
[[nodiscard]] Result<SourceScene> read_transforms_source(const std::filesystem::path& path);

/// Writes a transforms.json (nerfstudio layout, OpenGL camera_to_world, per-frame intrinsics)
/// for `views` whose images are at `<images_rel>/<name>.png` relative to the file.
[[nodiscard]] Result<void> write_transforms_json(const std::filesystem::path& path,
                                                 std::span<const View> views,
                                                 const std::string& images_rel);

}  // namespace mvgsr
