#include <algorithm>
#include <cmath>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/io/source.h"

namespace mvgsr {

namespace {

Result<Mat4> mat4_from(const NpyArray& a, const std::string& what) {
  if (a.data.size() != 16 && a.data.size() != 12)
    return fail(ErrorCode::kParse, what + " must be a 4x4 (or 3x4) matrix");
  Mat4 m = Mat4::Identity();
  const int rows = static_cast<int>(a.data.size() / 4);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = a.data[static_cast<std::size_t>(r * 4 + c)];
  if (!m.allFinite()) return fail(ErrorCode::kParse, what + " contains NaN or infinity");
  return m;
}

/// Image files in `dir` sorted by name (png/jpg).
std::vector<std::filesystem::path> list_images(const std::filesystem::path& dir) {
  std::vector<std::filesystem::path> out;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string ext = lower_extension(e.path());
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".jpeg"))
      out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

Result<SourceScene> read_neus_source(const std::filesystem::path& dir,
                                     const NeusReadOptions& options) {
  const auto npz_path = dir / "cameras_sphere.npz";
  const auto arrays = MVGSR_TRY(read_npz(npz_path));
  const auto image_dir = dir / "image";
  std::error_code ec;
  if (!std::filesystem::is_directory(image_dir, ec))
    return fail(ErrorCode::kNotFound, image_dir.string() + ": image folder does not exist");
  const auto images = list_images(image_dir);
  if (images.empty()) return fail(ErrorCode::kNotFound, image_dir.string() + ": no images");
  std::size_t cams = 0;
  while (arrays.count("world_mat_" + std::to_string(cams))) ++cams;
  if (cams != images.size())
    return fail(ErrorCode::kInconsistent, npz_path.string() + ": has " + std::to_string(cams) +
                                              " cameras (world_mat_i) but " + image_dir.string() +
                                              " has " + std::to_string(images.size()) + " images");
  const auto mask_dir = dir / "mask";
  const auto masks = std::filesystem::is_directory(mask_dir, ec)
                         ? list_images(mask_dir)
                         : std::vector<std::filesystem::path>{};
  if (!masks.empty() && masks.size() != images.size())
    return fail(ErrorCode::kInconsistent, mask_dir.string() + ": has " +
                                              std::to_string(masks.size()) + " masks for " +
                                              std::to_string(images.size()) + " images");

  SourceScene scene;
  scene.kind = "neus";
  scene.path = dir;
  Mat4 scale0 = Mat4::Identity();
  int calib_w = options.calib_width, calib_h = options.calib_height;
  for (std::size_t i = 0; i < cams; ++i) {
    const std::string idx = std::to_string(i);
    const Mat4 world = MVGSR_TRY_CTX(mat4_from(arrays.at("world_mat_" + idx), "world_mat_" + idx),
                                     npz_path.string());
    Mat4 scale = Mat4::Identity();
    if (const auto it = arrays.find("scale_mat_" + idx); it != arrays.end())
      scale = MVGSR_TRY_CTX(mat4_from(it->second, "scale_mat_" + idx), npz_path.string());
    if (i == 0) scale0 = scale;
    const Mat34 P = (world * scale).topRows<3>();
    // The calibration size: decompose once with a placeholder size, then infer it.
    auto cam = MVGSR_TRY_CTX(decompose_projection(P, 1, 1), npz_path.string() + ": camera " + idx);
    // IDR/NeuS (and DTU's calibration) put the centre of pixel (0, 0) at (0, 0): NeuS casts its
    // rays through integer pixel coordinates. mvgsr, like COLMAP, puts it at (0.5, 0.5), so the
    // principal point moves by half a pixel of the calibration size (before any resize, which
    // then scales the corner-based coordinates exactly).
    cam.intrinsics.cx += 0.5;
    cam.intrinsics.cy += 0.5;
    SourceView v;
    v.name = images[i].stem().string();
    v.image_path = images[i];
    if (!masks.empty()) v.object_mask_path = masks[i];
    if (calib_w <= 0 || calib_h <= 0) {
      // Infer from the first image: pick s in {1,2,4,8} minimising |cx/s - w/2|; all views of a
      // NeuS scene share one calibration size (import checks every image against it).
      const auto img = MVGSR_TRY_CTX(read_image(images[i]), "reading the image size");
      const int w = img.rgb.width(), h = img.rgb.height();
      int best = 1;
      for (int s : {1, 2, 4, 8})
        if (std::abs(cam.intrinsics.cx / s - w / 2.0) <
            std::abs(cam.intrinsics.cx / best - w / 2.0))
          best = s;
      calib_w = w * best;
      calib_h = h * best;
    }
    cam.intrinsics.width = calib_w;
    cam.intrinsics.height = calib_h;
    v.camera = cam;
    scene.views.push_back(std::move(v));
  }
  // The normalised frame is the scale_mat frame: p_world = scale_mat * p_norm.
  Normalization n;
  n.method = "neus_scale_mat";
  const double s = scale0(0, 0);
  if (!(s > 0) || std::abs(scale0(1, 1) - s) > 1e-6 * s || std::abs(scale0(2, 2) - s) > 1e-6 * s)
    return fail(ErrorCode::kUnsupported,
                npz_path.string() + ": scale_mat_0 is not a uniform scale + translation");
  const Sim3 world_from_norm{s, Mat3::Identity(), scale0.topRightCorner<3, 1>()};
  n.normalized_from_world = world_from_norm.inverse();
  {
    std::vector<Camera> centres;
    for (const auto& v : scene.views) centres.push_back(v.camera);
    n.camera_radius = camera_extent(centres);
  }
  scene.normalization = n;
  // Cameras are already in the normalised frame; express them in the source ("world") frame so
  // that import applies one normalisation path for every source kind.
  for (auto& v : scene.views) v.camera = v.camera.transformed(world_from_norm);
  return scene;
}

}  // namespace mvgsr
