#include <cmath>
#include <optional>
#include <string>
#include <utility>

#include "mvgsr/core/json.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/source.h"

namespace mvgsr {

namespace {

/// OpenGL (x right, y up, z back) camera axes to OpenCV (x right, y down, z forward).
const Mat4& gl_to_cv() {
  static const Mat4 m = Vec4(1, -1, -1, 1).asDiagonal();
  return m;
}

struct FrameIntrinsics {
  std::optional<double> fl_x, fl_y, cx, cy, angle_x, angle_y;
  std::optional<int> w, h;
  Distortion dist;
};

/// The intrinsics keys present in `j` (the file's top level or one frame); a present key must be
/// a number, and a size a whole count in 1..2^20 (read as a double: converting an out-of-range
/// float to int is undefined).
Result<void> read_intrinsics(const Json& j, FrameIntrinsics& k, const std::string& ctx) {
  const auto number = [&](const char* key) -> Result<std::optional<double>> {
    if (!j.is_object() || !j.contains(key) || j[key].is_null()) return std::optional<double>();
    if (!j[key].is_number())
      return fail(ErrorCode::kParse, ctx + ": \"" + key + "\" must be a number");
    return std::optional<double>(j[key].get<double>());
  };
  for (const auto& [key, out] :
       {std::pair{"fl_x", &k.fl_x}, std::pair{"fl_y", &k.fl_y}, std::pair{"cx", &k.cx},
        std::pair{"cy", &k.cy}, std::pair{"camera_angle_x", &k.angle_x},
        std::pair{"camera_angle_y", &k.angle_y}})
    if (const auto v = MVGSR_TRY(number(key))) *out = *v;
  for (const auto& [key, out] : {std::pair{"w", &k.w}, std::pair{"h", &k.h}})
    if (const auto v = MVGSR_TRY(number(key))) {
      if (!(*v >= 1 && *v <= (1 << 20) && *v == std::floor(*v)))
        return fail(ErrorCode::kParse,
                    ctx + ": \"" + key + "\" = " + std::to_string(*v) + " is not an image size");
      *out = static_cast<int>(*v);
    }
  for (const auto& [key, out] : {std::pair{"k1", &k.dist.k1}, std::pair{"k2", &k.dist.k2},
                                 std::pair{"p1", &k.dist.p1}, std::pair{"p2", &k.dist.p2}})
    if (const auto v = MVGSR_TRY(number(key))) *out = *v;
  return ok();
}

Result<void> read_frames(const std::filesystem::path& file, SourceScene& scene,
                         const std::string& prefix) {
  const std::string src = file.string();
  const Json j = MVGSR_TRY(read_json(file));
  FrameIntrinsics global;
  MVGSR_TRY_VOID(read_intrinsics(j, global, src));
  const auto frames = MVGSR_TRY(json_get<Json>(j, "frames", src));
  if (!frames.is_array() || frames.empty())
    return fail(ErrorCode::kParse, src + ": \"frames\" must be a non-empty array");
  const auto base = file.parent_path();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const auto& f = frames[i];
    const std::string ctx = src + ": frames[" + std::to_string(i) + "]";
    const auto rel = MVGSR_TRY(json_get<std::string>(f, "file_path", ctx));
    std::filesystem::path img = base / rel;
    std::error_code ec;
    if (!std::filesystem::exists(img, ec)) {
      if (auto found = find_image_file(img.parent_path(), img.filename().string())) img = *found;
    }
    if (!std::filesystem::exists(img, ec))
      return fail(ErrorCode::kNotFound, ctx + ": image " + img.string() + " does not exist");
    const auto tm =
        MVGSR_TRY(json_get<std::vector<std::vector<double>>>(f, "transform_matrix", ctx));
    if (tm.size() < 3 || tm[0].size() != 4 || tm[1].size() != 4 || tm[2].size() != 4)
      return fail(ErrorCode::kParse, ctx + ": transform_matrix must be 4x4");
    Mat4 c2w = Mat4::Identity();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 4; ++c)
        c2w(r, c) = tm[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)];
    if (!c2w.allFinite())
      return fail(ErrorCode::kParse, ctx + ": transform_matrix contains NaN or infinity");
    const Mat4 c2w_cv = c2w * gl_to_cv();
    Mat3 R_wc = c2w_cv.topLeftCorner<3, 3>();
    const double det = R_wc.determinant();
    if (std::abs(det) < 1e-9)
      return fail(ErrorCode::kParse, ctx + ": transform_matrix rotation is singular");
    // Remove any scale in the rotation block (some exporters store scaled axes).
    Eigen::JacobiSVD<Mat3> svd(R_wc, Eigen::ComputeFullU | Eigen::ComputeFullV);
    R_wc = svd.matrixU() * svd.matrixV().transpose();
    if (R_wc.determinant() < 0)
      return fail(ErrorCode::kParse, ctx + ": transform_matrix is a reflection");
    const Rigid3 world_from_cam{R_wc, c2w_cv.topRightCorner<3, 1>()};

    FrameIntrinsics k = global;
    MVGSR_TRY_VOID(read_intrinsics(f, k, ctx));
    int w = k.w.value_or(0), h = k.h.value_or(0);
    if (w <= 0 || h <= 0) {  // Blender files omit the size: take it from the image
      const auto im = MVGSR_TRY_CTX(read_image(img), ctx);
      w = im.rgb.width();
      h = im.rgb.height();
    }
    Intrinsics K{w, h, 0, 0, k.cx.value_or(w / 2.0), k.cy.value_or(h / 2.0)};
    if (k.fl_x)
      K.fx = *k.fl_x;
    else if (k.angle_x)
      K.fx = 0.5 * w / std::tan(0.5 * *k.angle_x);
    else
      return fail(ErrorCode::kParse, ctx + ": no focal length (fl_x or camera_angle_x)");
    if (k.fl_y)
      K.fy = *k.fl_y;
    else if (k.angle_y)
      K.fy = 0.5 * h / std::tan(0.5 * *k.angle_y);
    else
      K.fy = K.fx;
    MVGSR_TRY_VOID_CTX(K.validate(), ctx);

    SourceView v;
    v.name = prefix + img.stem().string();
    v.image_path = img;
    v.camera = {K, world_from_cam.inverse()};
    v.distortion = k.dist;
    if (f.contains("mask_path") && f["mask_path"].is_string())
      v.object_mask_path = base / f["mask_path"].get<std::string>();
    scene.views.push_back(std::move(v));
  }
  return ok();
}

}  // namespace

Result<SourceScene> read_transforms_source(const std::filesystem::path& path) {
  SourceScene scene;
  scene.kind = "transforms";
  scene.path = path;
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    if (std::filesystem::exists(path / "transforms.json", ec)) {
      MVGSR_TRY_VOID(read_frames(path / "transforms.json", scene, ""));
    } else if (std::filesystem::exists(path / "transforms_train.json", ec)) {
      // Blender synthetic layout: train and test files; names are prefixed to stay unique.
      for (const char* split : {"train", "test"}) {
        const auto f = path / (std::string("transforms_") + split + ".json");
        if (std::filesystem::exists(f, ec))
          MVGSR_TRY_VOID(read_frames(f, scene, std::string(split) + "_"));
      }
    } else {
      return fail(ErrorCode::kNotFound,
                  path.string() + ": no transforms.json or transforms_train.json");
    }
  } else {
    MVGSR_TRY_VOID(read_frames(path, scene, ""));
  }
  return scene;
}

Result<void> write_transforms_json(const std::filesystem::path& path, std::span<const View> views,
                                   const std::string& images_rel) {
  Json frames = Json::array();
  for (const auto& v : views) {
    const Rigid3 world_from_cam = v.camera.cam_from_world.inverse();
    Mat4 c2w = Mat4::Identity();
    c2w.topLeftCorner<3, 3>() = world_from_cam.R;
    c2w.topRightCorner<3, 1>() = world_from_cam.t;
    const Mat4 c2w_gl = c2w * gl_to_cv();  // the flip is its own inverse
    Json tm = Json::array();
    for (int r = 0; r < 4; ++r)
      tm.push_back({c2w_gl(r, 0), c2w_gl(r, 1), c2w_gl(r, 2), c2w_gl(r, 3)});
    const auto& k = v.camera.intrinsics;
    frames.push_back({{"file_path", images_rel + "/" + v.name + ".png"},
                      {"transform_matrix", tm},
                      {"fl_x", k.fx},
                      {"fl_y", k.fy},
                      {"cx", k.cx},
                      {"cy", k.cy},
                      {"w", k.width},
                      {"h", k.height}});
  }
  return write_json(path, Json{{"camera_model", "OPENCV"}, {"frames", frames}});
}

}  // namespace mvgsr
