#include "mvgsr/io/colmap.h"

#include <algorithm>
#include <bit>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstring>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <span>
#include <system_error>
#include <unordered_map>
#include <unordered_set>

#include "mvgsr/core/check.h"
#include "mvgsr/core/fs.h"

namespace mvgsr {

namespace {

constexpr std::string_view kCamerasStem = "cameras";
constexpr std::string_view kImagesStem = "images";
constexpr std::string_view kPointsStem = "points3D";

/// The file names used in error messages of one model (full paths when reading, bare names when
/// validating an in-memory model).
struct FileLabels {
  std::string cameras;
  std::string images;
  std::string points;
};

FileLabels labels_in(const fs::path& dir, std::string_view ext) {
  return {(dir / (std::string(kCamerasStem) + std::string(ext))).string(),
          (dir / (std::string(kImagesStem) + std::string(ext))).string(),
          (dir / (std::string(kPointsStem) + std::string(ext))).string()};
}

std::string image_label(const ColmapImage& image) {
  return "image " + std::to_string(image.id.value()) + " '" + image.name + "'";
}

}  // namespace

// --- model equality ------------------------------------------------------------------------

bool ColmapImage::operator==(const ColmapImage& other) const {
  return id == other.id &&
         cam_from_world_rotation.coeffs() == other.cam_from_world_rotation.coeffs() &&
         cam_from_world_translation == other.cam_from_world_translation &&
         camera_id == other.camera_id && name == other.name && points2d == other.points2d &&
         point3d_ids == other.point3d_ids;
}

bool ColmapPoint3D::operator==(const ColmapPoint3D& other) const {
  return id == other.id && xyz == other.xyz && rgb == other.rgb && error == other.error &&
         track == other.track;
}

// --- camera models -------------------------------------------------------------------------

namespace {

constexpr std::array<ColmapCameraModel, 5> kSupportedModels = {
    ColmapCameraModel::kSimplePinhole, ColmapCameraModel::kPinhole,
    ColmapCameraModel::kSimpleRadial, ColmapCameraModel::kRadial, ColmapCameraModel::kOpenCV};

/// COLMAP 3.8's full model list (src/base/camera_models.h), so errors can name what a file holds.
constexpr std::array<std::string_view, 11> kColmapModelNames = {"SIMPLE_PINHOLE",
                                                                "PINHOLE",
                                                                "SIMPLE_RADIAL",
                                                                "RADIAL",
                                                                "OPENCV",
                                                                "OPENCV_FISHEYE",
                                                                "FULL_OPENCV",
                                                                "FOV",
                                                                "SIMPLE_RADIAL_FISHEYE",
                                                                "RADIAL_FISHEYE",
                                                                "THIN_PRISM_FISHEYE"};

std::string supported_list() {
  std::string s;
  for (const auto m : kSupportedModels) {
    if (!s.empty()) s += ", ";
    s += colmap_model_name(m);
  }
  return s;
}

}  // namespace

int colmap_param_count(ColmapCameraModel model) {
  switch (model) {
    case ColmapCameraModel::kSimplePinhole:
      return 3;
    case ColmapCameraModel::kPinhole:
    case ColmapCameraModel::kSimpleRadial:
      return 4;
    case ColmapCameraModel::kRadial:
      return 5;
    case ColmapCameraModel::kOpenCV:
      return 8;
  }
  MVGSR_CHECK(false, "invalid ColmapCameraModel");
  return 0;
}

std::string_view colmap_model_name(ColmapCameraModel model) {
  const int id = static_cast<int>(model);
  MVGSR_CHECK(id >= 0 && id < static_cast<int>(kSupportedModels.size()),
              "invalid ColmapCameraModel");
  return kColmapModelNames[static_cast<std::size_t>(id)];
}

Result<ColmapCameraModel> colmap_model_from_name(std::string_view name) {
  for (const auto m : kSupportedModels)
    if (colmap_model_name(m) == name) return m;
  for (std::size_t id = kSupportedModels.size(); id < kColmapModelNames.size(); ++id)
    if (kColmapModelNames[id] == name)
      return fail(ErrorCode::kUnsupported, "unsupported camera model " + std::string(name) +
                                               " (COLMAP model id " + std::to_string(id) +
                                               "; mvgsr supports " + supported_list() + ")");
  return fail(ErrorCode::kUnsupported, "unknown camera model " + std::string(name) +
                                           " (mvgsr supports " + supported_list() + ")");
}

Result<ColmapCameraModel> colmap_model_from_id(int id) {
  if (id >= 0 && id < static_cast<int>(kSupportedModels.size()))
    return static_cast<ColmapCameraModel>(id);
  if (id >= 0 && id < static_cast<int>(kColmapModelNames.size()))
    return fail(ErrorCode::kUnsupported,
                "unsupported camera model id " + std::to_string(id) + " (" +
                    std::string(kColmapModelNames[static_cast<std::size_t>(id)]) +
                    "; mvgsr supports " + supported_list() + ")");
  return fail(ErrorCode::kUnsupported, "unknown camera model id " + std::to_string(id) +
                                           " (mvgsr supports " + supported_list() + ")");
}

Intrinsics pinhole_intrinsics(const ColmapCamera& camera) {
  MVGSR_CHECK(camera.params.size() == static_cast<std::size_t>(colmap_param_count(camera.model)),
              "camera parameter count does not match its model");
  const auto& p = camera.params;
  switch (camera.model) {
    case ColmapCameraModel::kSimplePinhole:
    case ColmapCameraModel::kSimpleRadial:
    case ColmapCameraModel::kRadial:
      return {camera.width, camera.height, p[0], p[0], p[1], p[2]};
    case ColmapCameraModel::kPinhole:
    case ColmapCameraModel::kOpenCV:
      return {camera.width, camera.height, p[0], p[1], p[2], p[3]};
  }
  MVGSR_CHECK(false, "invalid ColmapCameraModel");
  return {};
}

namespace {

/// OpenCV distortion vector (k1, k2, p1, p2) of a camera; all zero for pinhole models.
std::array<double, 4> opencv_distortion(const ColmapCamera& camera) {
  const auto& p = camera.params;
  switch (camera.model) {
    case ColmapCameraModel::kSimplePinhole:
    case ColmapCameraModel::kPinhole:
      return {0, 0, 0, 0};
    case ColmapCameraModel::kSimpleRadial:
      return {p[3], 0, 0, 0};
    case ColmapCameraModel::kRadial:
      return {p[3], p[4], 0, 0};
    case ColmapCameraModel::kOpenCV:
      return {p[4], p[5], p[6], p[7]};
  }
  MVGSR_CHECK(false, "invalid ColmapCameraModel");
  return {};
}

}  // namespace

bool is_pinhole(const ColmapCamera& camera) {
  if (camera.model == ColmapCameraModel::kSimplePinhole ||
      camera.model == ColmapCameraModel::kPinhole)
    return true;
  if (camera.params.size() != static_cast<std::size_t>(colmap_param_count(camera.model)))
    return false;
  const auto d = opencv_distortion(camera);
  return std::all_of(d.begin(), d.end(), [](double v) { return v == 0.0; });
}

Result<void> validate_colmap_camera(const ColmapCamera& camera) {
  const std::string what = "camera " + std::to_string(camera.id.value());
  const int model_id = static_cast<int>(camera.model);
  if (model_id < 0 || model_id >= static_cast<int>(kSupportedModels.size()))
    return fail(ErrorCode::kUnsupported,
                what + ": invalid camera model id " + std::to_string(model_id));
  if (camera.width <= 0 || camera.height <= 0)
    return fail(ErrorCode::kParse, what + ": image size " + std::to_string(camera.width) + "x" +
                                       std::to_string(camera.height) + " is not positive");
  const int expected = colmap_param_count(camera.model);
  if (camera.params.size() != static_cast<std::size_t>(expected))
    return fail(ErrorCode::kParse, what + " (" + std::string(colmap_model_name(camera.model)) +
                                       ") needs " + std::to_string(expected) + " parameters, got " +
                                       std::to_string(camera.params.size()));
  for (const double v : camera.params)
    if (!std::isfinite(v))
      return fail(ErrorCode::kParse, what + ": parameters contain NaN or infinity");
  return ok();
}

// --- validation ----------------------------------------------------------------------------

namespace {

Result<void> check_image_values(const ColmapImage& image) {
  const auto& q = image.cam_from_world_rotation;
  if (!q.coeffs().allFinite() || !image.cam_from_world_translation.allFinite())
    return fail(ErrorCode::kParse, image_label(image) + ": pose contains NaN or infinity");
  if (!(q.coeffs().norm() > 0.0))
    return fail(ErrorCode::kParse,
                image_label(image) + ": quaternion has zero norm and cannot be normalised");
  if (image.points2d.size() != image.point3d_ids.size())
    return fail(ErrorCode::kInconsistent,
                image_label(image) + ": " + std::to_string(image.points2d.size()) +
                    " points2d but " + std::to_string(image.point3d_ids.size()) + " point3d_ids");
  for (std::size_t i = 0; i < image.points2d.size(); ++i)
    if (!image.points2d[i].allFinite())
      return fail(ErrorCode::kParse,
                  image_label(image) + ": point2D " + std::to_string(i) + " is not finite");
  return ok();
}

Result<void> check_point_values(const ColmapPoint3D& point) {
  const std::string what = "point3D " + std::to_string(point.id.value());
  if (point.id == kInvalidPoint3DId)
    return fail(ErrorCode::kParse, what + ": id is COLMAP's invalid-point marker");
  if (!point.xyz.allFinite()) return fail(ErrorCode::kParse, what + ": position is not finite");
  if (!std::isfinite(point.error)) return fail(ErrorCode::kParse, what + ": error is not finite");
  return ok();
}

/// Prefixes an error's message with a file label ("…/images.bin: image 3 …").
Error in_file(const Error& e, const std::string& file) {
  return Error(e.code(), file + ": " + e.message());
}

/// Cross-file consistency; value checks of each record are done by the readers (with offsets or
/// line numbers) and here again for in-memory models.
Result<void> check_model(const ColmapModel& model, const FileLabels& files) {
  std::unordered_set<CameraId> camera_ids;
  for (const auto& camera : model.cameras) {
    if (auto r = validate_colmap_camera(camera); !r) return fail(in_file(r.error(), files.cameras));
    if (!camera_ids.insert(camera.id).second)
      return fail(ErrorCode::kInconsistent,
                  files.cameras + ": duplicate camera id " + std::to_string(camera.id.value()));
  }
  std::unordered_map<ImageId, std::size_t> image_points;  // image id -> number of points2D
  for (const auto& image : model.images) {
    if (auto r = check_image_values(image); !r) return fail(in_file(r.error(), files.images));
    if (!image_points.emplace(image.id, image.points2d.size()).second)
      return fail(ErrorCode::kInconsistent,
                  files.images + ": duplicate image id " + std::to_string(image.id.value()));
    if (!camera_ids.contains(image.camera_id))
      return fail(ErrorCode::kInconsistent, files.images + ": " + image_label(image) +
                                                " refers to camera " +
                                                std::to_string(image.camera_id.value()) +
                                                ", which is not in " + files.cameras);
  }
  std::unordered_set<Point3DId> point_ids;
  for (const auto& point : model.points) {
    if (auto r = check_point_values(point); !r) return fail(in_file(r.error(), files.points));
    if (!point_ids.insert(point.id).second)
      return fail(ErrorCode::kInconsistent,
                  files.points + ": duplicate point3D id " + std::to_string(point.id.value()));
    for (const auto& el : point.track) {
      const auto it = image_points.find(el.image_id);
      if (it == image_points.end())
        return fail(ErrorCode::kInconsistent,
                    files.points + ": point3D " + std::to_string(point.id.value()) +
                        " is observed in image " + std::to_string(el.image_id.value()) +
                        ", which is not in " + files.images);
      if (el.point2d_idx >= it->second)
        return fail(ErrorCode::kInconsistent,
                    files.points + ": point3D " + std::to_string(point.id.value()) +
                        " is observed as point2D " + std::to_string(el.point2d_idx) + " of image " +
                        std::to_string(el.image_id.value()) + ", which has only " +
                        std::to_string(it->second) + " points2D");
    }
  }
  for (const auto& image : model.images)
    for (const auto pid : image.point3d_ids)
      if (pid != kInvalidPoint3DId && !point_ids.contains(pid))
        return fail(ErrorCode::kInconsistent,
                    files.images + ": " + image_label(image) + " refers to point3D " +
                        std::to_string(pid.value()) + ", which is not in " + files.points);
  return ok();
}

}  // namespace

Result<void> validate_colmap_model(const ColmapModel& model) {
  return check_model(model, {"cameras", "images", "points3D"});
}

// --- binary files --------------------------------------------------------------------------

namespace {

/// Little-endian cursor over a file's bytes; every read is bounds-checked.
class ByteReader {
 public:
  ByteReader(std::span<const std::uint8_t> data, std::string file)
      : data_(data), file_(std::move(file)) {}

  [[nodiscard]] std::size_t offset() const { return pos_; }
  [[nodiscard]] std::size_t remaining() const { return data_.size() - pos_; }
  [[nodiscard]] const std::string& file() const { return file_; }

  [[nodiscard]] Result<void> need(std::size_t n) const {
    if (remaining() < n)
      return fail(ErrorCode::kParse, file_ + ": truncated: expected " + std::to_string(n) +
                                         " more bytes at offset " + std::to_string(pos_) +
                                         ", file ends at " + std::to_string(data_.size()));
    return ok();
  }

  /// Reads an unsigned little-endian integer of `bytes` bytes.
  Result<std::uint64_t> read_uint(std::size_t bytes) {
    MVGSR_TRY_VOID(need(bytes));
    std::uint64_t v = 0;
    for (std::size_t i = 0; i < bytes; ++i)
      v |= static_cast<std::uint64_t>(data_[pos_ + i]) << (8 * i);
    pos_ += bytes;
    return v;
  }
  Result<std::uint8_t> u8() { return static_cast<std::uint8_t>(MVGSR_TRY(read_uint(1))); }
  Result<std::uint32_t> u32() { return static_cast<std::uint32_t>(MVGSR_TRY(read_uint(4))); }
  Result<std::int32_t> i32() { return static_cast<std::int32_t>(MVGSR_TRY(u32())); }
  Result<std::uint64_t> u64() { return read_uint(8); }
  Result<double> f64() { return std::bit_cast<double>(MVGSR_TRY(read_uint(8))); }

  /// Reads a null-terminated string.
  Result<std::string> cstring() {
    const auto begin = data_.begin() + static_cast<std::ptrdiff_t>(pos_);
    const auto end = std::find(begin, data_.end(), std::uint8_t{0});
    if (end == data_.end())
      return fail(ErrorCode::kParse,
                  file_ + ": truncated: expected a null-terminated image name at offset " +
                      std::to_string(pos_) + ", file ends at " + std::to_string(data_.size()));
    std::string s(begin, end);
    pos_ += s.size() + 1;
    return s;
  }

  /// Reads a record count and checks that `count` records of at least `min_record_bytes` fit in
  /// the rest of the file, so a corrupt count fails cleanly instead of allocating terabytes.
  Result<std::uint64_t> count(std::size_t min_record_bytes) {
    const std::uint64_t n = MVGSR_TRY(u64());
    if (n > remaining() / min_record_bytes) {
      const std::string needed_text = n > UINT64_MAX / min_record_bytes
                                          ? std::string("more than 2^64")
                                          : std::to_string(n * min_record_bytes);
      return fail(ErrorCode::kParse, file_ + ": truncated: expected " + needed_text +
                                         " more bytes at offset " + std::to_string(pos_) + " for " +
                                         std::to_string(n) + " records, file ends at " +
                                         std::to_string(data_.size()));
    }
    return n;
  }

  Result<void> expect_end() const {
    if (remaining() != 0)
      return fail(ErrorCode::kParse, file_ + ": " + std::to_string(remaining()) +
                                         " unexpected trailing bytes at offset " +
                                         std::to_string(pos_));
    return ok();
  }

 private:
  std::span<const std::uint8_t> data_;
  std::string file_;
  std::size_t pos_ = 0;
};

/// Appends little-endian values to a byte buffer.
class ByteWriter {
 public:
  void uint(std::uint64_t v, std::size_t bytes) {
    for (std::size_t i = 0; i < bytes; ++i)
      bytes_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u8(std::uint8_t v) { bytes_.push_back(v); }
  void u32(std::uint32_t v) { uint(v, 4); }
  void i32(std::int32_t v) { uint(static_cast<std::uint32_t>(v), 4); }
  void u64(std::uint64_t v) { uint(v, 8); }
  void f64(double v) { uint(std::bit_cast<std::uint64_t>(v), 8); }
  void cstring(std::string_view s) {
    bytes_.insert(bytes_.end(), s.begin(), s.end());
    bytes_.push_back(0);
  }
  [[nodiscard]] const std::vector<std::uint8_t>& bytes() const { return bytes_; }

 private:
  std::vector<std::uint8_t> bytes_;
};

/// Prefixes an error with the file and the offset of the record it is about.
Error at_record(const Error& e, const std::string& file, std::size_t offset) {
  return Error(e.code(),
               file + ": record at offset " + std::to_string(offset) + ": " + e.message());
}

Result<int> image_dimension(ByteReader& in, const std::string& what) {
  const std::size_t at = in.offset();
  const std::uint64_t v = MVGSR_TRY(in.u64());
  if (v == 0 || v > static_cast<std::uint64_t>(INT_MAX))
    return fail(ErrorCode::kParse, in.file() + ": " + what + " " + std::to_string(v) +
                                       " at offset " + std::to_string(at) + " is out of range");
  return static_cast<int>(v);
}

Result<std::vector<ColmapCamera>> read_cameras_bin(const fs::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  ByteReader in(bytes, path.string());
  // Smallest camera record: id, model, width, height, 3 params.
  const std::uint64_t n = MVGSR_TRY(in.count(4 + 4 + 8 + 8 + 3 * 8));
  std::vector<ColmapCamera> cameras;
  cameras.reserve(n);
  for (std::uint64_t i = 0; i < n; ++i) {
    ColmapCamera camera;
    camera.id = CameraId(MVGSR_TRY(in.u32()));
    const std::string what = "camera " + std::to_string(camera.id.value());
    const std::size_t model_at = in.offset();
    const int model_id = MVGSR_TRY(in.i32());
    auto model = colmap_model_from_id(model_id);
    if (!model)
      return fail(ErrorCode::kUnsupported, in.file() + ": " + what + " (offset " +
                                               std::to_string(model_at) +
                                               "): " + model.error().message());
    camera.model = *model;
    camera.width = MVGSR_TRY(image_dimension(in, what + " width"));
    camera.height = MVGSR_TRY(image_dimension(in, what + " height"));
    camera.params.resize(static_cast<std::size_t>(colmap_param_count(camera.model)));
    for (auto& p : camera.params) p = MVGSR_TRY(in.f64());
    if (auto r = validate_colmap_camera(camera); !r) return fail(in_file(r.error(), in.file()));
    cameras.push_back(std::move(camera));
  }
  MVGSR_TRY_VOID(in.expect_end());
  return cameras;
}

Result<std::vector<ColmapImage>> read_images_bin(const fs::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  ByteReader in(bytes, path.string());
  // Smallest image record: id, qvec, tvec, camera id, empty name, point count.
  const std::uint64_t n = MVGSR_TRY(in.count(4 + 7 * 8 + 4 + 1 + 8));
  std::vector<ColmapImage> images;
  images.reserve(n);
  for (std::uint64_t i = 0; i < n; ++i) {
    ColmapImage image;
    const std::size_t record_at = in.offset();
    image.id = ImageId(MVGSR_TRY(in.u32()));
    const double qw = MVGSR_TRY(in.f64());
    const double qx = MVGSR_TRY(in.f64());
    const double qy = MVGSR_TRY(in.f64());
    const double qz = MVGSR_TRY(in.f64());
    image.cam_from_world_rotation = Eigen::Quaterniond(qw, qx, qy, qz);
    for (int k = 0; k < 3; ++k) image.cam_from_world_translation[k] = MVGSR_TRY(in.f64());
    image.camera_id = CameraId(MVGSR_TRY(in.u32()));
    image.name = MVGSR_TRY(in.cstring());
    const std::uint64_t num_points = MVGSR_TRY(in.count(std::size_t{3} * 8));
    image.points2d.resize(num_points);
    image.point3d_ids.resize(num_points);
    for (std::uint64_t j = 0; j < num_points; ++j) {
      image.points2d[j].x() = MVGSR_TRY(in.f64());
      image.points2d[j].y() = MVGSR_TRY(in.f64());
      image.point3d_ids[j] = Point3DId(MVGSR_TRY(in.u64()));  // int64 -1 reads as kInvalidPoint3DId
    }
    if (auto r = check_image_values(image); !r)
      return fail(at_record(r.error(), in.file(), record_at));
    images.push_back(std::move(image));
  }
  MVGSR_TRY_VOID(in.expect_end());
  return images;
}

Result<std::vector<ColmapPoint3D>> read_points_bin(const fs::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  ByteReader in(bytes, path.string());
  // Smallest point record: id, xyz, rgb, error, track length.
  const std::uint64_t n = MVGSR_TRY(in.count(8 + 3 * 8 + 3 + 8 + 8));
  std::vector<ColmapPoint3D> points;
  points.reserve(n);
  for (std::uint64_t i = 0; i < n; ++i) {
    ColmapPoint3D point;
    const std::size_t record_at = in.offset();
    point.id = Point3DId(MVGSR_TRY(in.u64()));
    for (int k = 0; k < 3; ++k) point.xyz[k] = MVGSR_TRY(in.f64());
    for (auto& c : point.rgb) c = MVGSR_TRY(in.u8());
    point.error = MVGSR_TRY(in.f64());
    const std::uint64_t track_length = MVGSR_TRY(in.count(4 + 4));
    point.track.resize(track_length);
    for (auto& el : point.track) {
      el.image_id = ImageId(MVGSR_TRY(in.u32()));
      el.point2d_idx = MVGSR_TRY(in.u32());
    }
    if (auto r = check_point_values(point); !r)
      return fail(at_record(r.error(), in.file(), record_at));
    points.push_back(std::move(point));
  }
  MVGSR_TRY_VOID(in.expect_end());
  return points;
}

std::vector<std::uint8_t> cameras_bin(const std::vector<ColmapCamera>& cameras) {
  ByteWriter out;
  out.u64(cameras.size());
  for (const auto& camera : cameras) {
    out.u32(camera.id.value());
    out.i32(static_cast<std::int32_t>(camera.model));
    out.u64(static_cast<std::uint64_t>(camera.width));
    out.u64(static_cast<std::uint64_t>(camera.height));
    for (const double p : camera.params) out.f64(p);
  }
  return out.bytes();
}

std::vector<std::uint8_t> images_bin(const std::vector<ColmapImage>& images) {
  ByteWriter out;
  out.u64(images.size());
  for (const auto& image : images) {
    out.u32(image.id.value());
    const auto& q = image.cam_from_world_rotation;
    out.f64(q.w());
    out.f64(q.x());
    out.f64(q.y());
    out.f64(q.z());
    for (int k = 0; k < 3; ++k) out.f64(image.cam_from_world_translation[k]);
    out.u32(image.camera_id.value());
    out.cstring(image.name);
    out.u64(image.points2d.size());
    for (std::size_t j = 0; j < image.points2d.size(); ++j) {
      out.f64(image.points2d[j].x());
      out.f64(image.points2d[j].y());
      out.u64(image.point3d_ids[j].value());
    }
  }
  return out.bytes();
}

std::vector<std::uint8_t> points_bin(const std::vector<ColmapPoint3D>& points) {
  ByteWriter out;
  out.u64(points.size());
  for (const auto& point : points) {
    out.u64(point.id.value());
    for (int k = 0; k < 3; ++k) out.f64(point.xyz[k]);
    for (const auto c : point.rgb) out.u8(c);
    out.f64(point.error);
    out.u64(point.track.size());
    for (const auto& el : point.track) {
      out.u32(el.image_id.value());
      out.u32(el.point2d_idx);
    }
  }
  return out.bytes();
}

// --- text files ----------------------------------------------------------------------------

bool is_space(char c) {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split_fields(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_space(line[i])) ++i;
    const std::size_t begin = i;
    while (i < line.size() && !is_space(line[i])) ++i;
    if (i > begin) fields.push_back(line.substr(begin, i - begin));
  }
  return fields;
}

/// One text file split into trimmed lines, with helpers that format "path line N: …" errors.
class TextFile {
 public:
  static Result<TextFile> read(const fs::path& path) {
    TextFile f;
    f.path_ = path.string();
    f.text_ = MVGSR_TRY(read_file_text(path));
    std::size_t begin = 0;
    while (begin < f.text_.size()) {
      std::size_t end = f.text_.find('\n', begin);
      if (end == std::string::npos) end = f.text_.size();
      f.lines_.emplace_back(begin, end - begin);
      begin = end + 1;
    }
    return f;
  }

  [[nodiscard]] std::size_t size() const { return lines_.size(); }
  /// Line `i` (0-based) without surrounding whitespace or '\r'.
  [[nodiscard]] std::string_view line(std::size_t i) const {
    return trim(std::string_view(text_).substr(lines_[i].first, lines_[i].second));
  }
  /// True for lines that carry no data: empty or a '#' comment.
  [[nodiscard]] bool skippable(std::size_t i) const {
    const auto l = line(i);
    return l.empty() || l.front() == '#';
  }
  [[nodiscard]] tl::unexpected<Error> error(std::size_t i, ErrorCode code,
                                            const std::string& message) const {
    return fail(code, path_ + " line " + std::to_string(i + 1) + ": " + message);
  }

 private:
  TextFile() = default;
  std::string path_;
  std::string text_;
  std::vector<std::pair<std::size_t, std::size_t>> lines_;  // (offset, length) into text_
};

/// Parses a whole field as a number; names the field in the error.
template <typename T>
Result<T> parse_int(std::string_view field, std::string_view name) {
  T v{};
  const auto [ptr, ec] = std::from_chars(field.data(), field.data() + field.size(), v);
  if (ec == std::errc::result_out_of_range)
    return fail(ErrorCode::kParse,
                std::string(name) + " '" + std::string(field) + "' is out of range");
  if (ec != std::errc() || ptr != field.data() + field.size())
    return fail(ErrorCode::kParse,
                std::string(name) + " '" + std::string(field) + "' is not an integer");
  return v;
}

Result<double> parse_double(std::string_view field, std::string_view name) {
  // from_chars rejects a leading '+', which strtod/stold (COLMAP's parsers) accept.
  std::string_view digits = field;
  if (digits.size() > 1 && digits.front() == '+' && digits[1] != '-' && digits[1] != '+')
    digits.remove_prefix(1);
  double v = 0;
  const auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), v);
  if (ec == std::errc::result_out_of_range)
    return fail(ErrorCode::kParse,
                std::string(name) + " '" + std::string(field) + "' is out of range for a double");
  if (ec != std::errc() || ptr != digits.data() + digits.size())
    return fail(ErrorCode::kParse,
                std::string(name) + " '" + std::string(field) + "' is not a number");
  if (!std::isfinite(v))
    return fail(ErrorCode::kParse,
                std::string(name) + " '" + std::string(field) + "' is not a finite number");
  return v;
}

/// Wraps a field-parse error with the file and line.
template <typename T>
Result<T> field(const TextFile& file, std::size_t line, Result<T> r) {
  if (!r) return file.error(line, r.error().code(), r.error().message());
  return r;
}

Result<std::vector<ColmapCamera>> read_cameras_txt(const fs::path& path) {
  const TextFile file = MVGSR_TRY(TextFile::read(path));
  std::vector<ColmapCamera> cameras;
  for (std::size_t i = 0; i < file.size(); ++i) {
    if (file.skippable(i)) continue;
    const auto f = split_fields(file.line(i));
    if (f.size() < 4)
      return file.error(i, ErrorCode::kParse,
                        "expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], got " +
                            std::to_string(f.size()) + " fields");
    ColmapCamera camera;
    camera.id = CameraId(MVGSR_TRY(field(file, i, parse_int<std::uint32_t>(f[0], "CAMERA_ID"))));
    camera.model = MVGSR_TRY(field(file, i, colmap_model_from_name(f[1])));
    camera.width = MVGSR_TRY(field(file, i, parse_int<int>(f[2], "WIDTH")));
    camera.height = MVGSR_TRY(field(file, i, parse_int<int>(f[3], "HEIGHT")));
    for (std::size_t k = 4; k < f.size(); ++k)
      camera.params.push_back(
          MVGSR_TRY(field(file, i, parse_double(f[k], "PARAMS[" + std::to_string(k - 4) + "]"))));
    if (auto r = validate_colmap_camera(camera); !r)
      return file.error(i, r.error().code(), r.error().message());
    cameras.push_back(std::move(camera));
  }
  return cameras;
}

Result<std::vector<ColmapImage>> read_images_txt(const fs::path& path) {
  const TextFile file = MVGSR_TRY(TextFile::read(path));
  std::vector<ColmapImage> images;
  for (std::size_t i = 0; i < file.size(); ++i) {
    if (file.skippable(i)) continue;
    const std::string_view line = file.line(i);
    const auto f = split_fields(line);
    if (f.size() < 10)
      return file.error(i, ErrorCode::kParse,
                        "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, got " +
                            std::to_string(f.size()) + " fields");
    ColmapImage image;
    image.id = ImageId(MVGSR_TRY(field(file, i, parse_int<std::uint32_t>(f[0], "IMAGE_ID"))));
    std::array<double, 7> pose{};
    constexpr std::array<std::string_view, 7> kPoseNames = {"QW", "QX", "QY", "QZ",
                                                            "TX", "TY", "TZ"};
    for (std::size_t k = 0; k < 7; ++k)
      pose[k] = MVGSR_TRY(field(file, i, parse_double(f[1 + k], kPoseNames[k])));
    image.cam_from_world_rotation = Eigen::Quaterniond(pose[0], pose[1], pose[2], pose[3]);
    image.cam_from_world_translation = Vec3(pose[4], pose[5], pose[6]);
    image.camera_id =
        CameraId(MVGSR_TRY(field(file, i, parse_int<std::uint32_t>(f[8], "CAMERA_ID"))));
    // The name is the rest of the line, so names with spaces (written by other tools) survive;
    // COLMAP itself would keep only the first word.
    image.name = std::string(line.substr(static_cast<std::size_t>(f[9].data() - line.data())));

    // The keypoint line follows directly and may be empty (COLMAP writes "" for no points). A
    // missing last line at the end of the file is read as "no points" (COLMAP drops the image).
    const std::size_t first_line = i;
    if (i + 1 < file.size()) {
      ++i;
      const auto p = split_fields(file.line(i));
      if (p.size() % 3 != 0)
        return file.error(i, ErrorCode::kParse,
                          "POINTS2D of " + image_label(image) +
                              " must be (X, Y, POINT3D_ID) triples, got " +
                              std::to_string(p.size()) + " values");
      const std::size_t n = p.size() / 3;
      image.points2d.resize(n);
      image.point3d_ids.resize(n);
      for (std::size_t j = 0; j < n; ++j) {
        image.points2d[j].x() =
            MVGSR_TRY(field(file, i, parse_double(p[3 * j], "X of point2D " + std::to_string(j))));
        image.points2d[j].y() = MVGSR_TRY(
            field(file, i, parse_double(p[3 * j + 1], "Y of point2D " + std::to_string(j))));
        const std::string_view id = p[3 * j + 2];
        image.point3d_ids[j] =
            id == "-1"
                ? kInvalidPoint3DId
                : Point3DId(MVGSR_TRY(field(
                      file, i,
                      parse_int<std::uint64_t>(id, "POINT3D_ID of point2D " + std::to_string(j)))));
      }
    }
    if (auto r = check_image_values(image); !r)
      return file.error(first_line, r.error().code(), r.error().message());
    images.push_back(std::move(image));
  }
  return images;
}

Result<std::vector<ColmapPoint3D>> read_points_txt(const fs::path& path) {
  const TextFile file = MVGSR_TRY(TextFile::read(path));
  std::vector<ColmapPoint3D> points;
  for (std::size_t i = 0; i < file.size(); ++i) {
    if (file.skippable(i)) continue;
    const auto f = split_fields(file.line(i));
    if (f.size() < 8 || (f.size() - 8) % 2 != 0)
      return file.error(
          i, ErrorCode::kParse,
          "expected POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX) pairs, got " +
              std::to_string(f.size()) + " fields");
    ColmapPoint3D point;
    point.id = Point3DId(MVGSR_TRY(field(file, i, parse_int<std::uint64_t>(f[0], "POINT3D_ID"))));
    constexpr std::array<std::string_view, 3> kXyz = {"X", "Y", "Z"};
    for (int k = 0; k < 3; ++k)
      point.xyz[k] = MVGSR_TRY(field(file, i, parse_double(f[1 + k], kXyz[k])));
    constexpr std::array<std::string_view, 3> kRgb = {"R", "G", "B"};
    for (std::size_t k = 0; k < 3; ++k)
      point.rgb[k] = MVGSR_TRY(field(file, i, parse_int<std::uint8_t>(f[4 + k], kRgb[k])));
    point.error = MVGSR_TRY(field(file, i, parse_double(f[7], "ERROR")));
    for (std::size_t k = 8; k < f.size(); k += 2) {
      ColmapTrackElement el;
      el.image_id = ImageId(MVGSR_TRY(field(file, i, parse_int<std::uint32_t>(f[k], "IMAGE_ID"))));
      el.point2d_idx = MVGSR_TRY(field(file, i, parse_int<std::uint32_t>(f[k + 1], "POINT2D_IDX")));
      point.track.push_back(el);
    }
    if (auto r = check_point_values(point); !r)
      return file.error(i, r.error().code(), r.error().message());
    points.push_back(std::move(point));
  }
  return points;
}

/// Appends a double as "%.17g" (what COLMAP's `precision(17)` streams print), locale-independent.
void append_double(std::string& out, double v) {
  char buf[40];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::general, 17);
  MVGSR_CHECK(r.ec == std::errc(), "to_chars failed");
  out.append(buf, r.ptr);
}

template <typename T>
void append_int(std::string& out, T v) {
  char buf[24];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  MVGSR_CHECK(r.ec == std::errc(), "to_chars failed");
  out.append(buf, r.ptr);
}

/// Observations as COLMAP counts them for its header lines: keypoints with a 3D point.
std::size_t num_observations(const ColmapModel& model) {
  std::size_t n = 0;
  for (const auto& image : model.images)
    n += static_cast<std::size_t>(
        std::count_if(image.point3d_ids.begin(), image.point3d_ids.end(),
                      [](Point3DId id) { return id != kInvalidPoint3DId; }));
  return n;
}

std::string cameras_txt(const ColmapModel& model) {
  std::string out =
      "# Camera list with one line of data per camera:\n"
      "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
      "# Number of cameras: ";
  append_int(out, model.cameras.size());
  out += '\n';
  for (const auto& camera : model.cameras) {
    append_int(out, camera.id.value());
    out += ' ';
    out += colmap_model_name(camera.model);
    out += ' ';
    append_int(out, camera.width);
    out += ' ';
    append_int(out, camera.height);
    for (const double p : camera.params) {
      out += ' ';
      append_double(out, p);
    }
    out += '\n';
  }
  return out;
}

std::string images_txt(const ColmapModel& model) {
  // COLMAP 3.8 prints the mean with precision 17 and 0 for an empty model.
  const double mean_obs = model.images.empty() ? 0.0
                                               : static_cast<double>(num_observations(model)) /
                                                     static_cast<double>(model.images.size());
  std::string out =
      "# Image list with two lines of data per image:\n"
      "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
      "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
      "# Number of images: ";
  append_int(out, model.images.size());
  out += ", mean observations per image: ";
  append_double(out, mean_obs);
  out += '\n';
  for (const auto& image : model.images) {
    append_int(out, image.id.value());
    const auto& q = image.cam_from_world_rotation;
    for (const double v :
         {q.w(), q.x(), q.y(), q.z(), image.cam_from_world_translation.x(),
          image.cam_from_world_translation.y(), image.cam_from_world_translation.z()}) {
      out += ' ';
      append_double(out, v);
    }
    out += ' ';
    append_int(out, image.camera_id.value());
    out += ' ';
    out += image.name;
    out += '\n';
    for (std::size_t j = 0; j < image.points2d.size(); ++j) {
      if (j > 0) out += ' ';
      append_double(out, image.points2d[j].x());
      out += ' ';
      append_double(out, image.points2d[j].y());
      out += ' ';
      if (image.point3d_ids[j] == kInvalidPoint3DId)
        out += "-1";
      else
        append_int(out, image.point3d_ids[j].value());
    }
    out += '\n';
  }
  return out;
}

std::string points_txt(const ColmapModel& model) {
  // COLMAP 3.8 divides the observations counted in images.txt (not the track lengths) by the
  // number of points.
  const double mean_track = model.points.empty() ? 0.0
                                                 : static_cast<double>(num_observations(model)) /
                                                       static_cast<double>(model.points.size());
  std::string out =
      "# 3D point list with one line of data per point:\n"
      "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
      "# Number of points: ";
  append_int(out, model.points.size());
  out += ", mean track length: ";
  append_double(out, mean_track);
  out += '\n';
  for (const auto& point : model.points) {
    append_int(out, point.id.value());
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      append_double(out, point.xyz[k]);
    }
    for (const auto c : point.rgb) {
      out += ' ';
      append_int(out, static_cast<int>(c));
    }
    out += ' ';
    append_double(out, point.error);
    // COLMAP writes "ERROR " and then the track without its trailing space, so a point with an
    // empty track ends in a space; reproduced for byte-identical files.
    out += ' ';
    for (std::size_t k = 0; k < point.track.size(); ++k) {
      if (k > 0) out += ' ';
      append_int(out, point.track[k].image_id.value());
      out += ' ';
      append_int(out, point.track[k].point2d_idx);
    }
    out += '\n';
  }
  return out;
}

Result<void> check_writable(const ColmapModel& model, const fs::path& dir, std::string_view ext) {
  if (auto r = check_model(model, labels_in(dir, ext)); !r)
    return fail(ErrorCode::kInvalidArgument, "cannot write COLMAP model: " + r.error().message());
  return ok();
}

Result<ColmapModel> finish(ColmapModel model, const FileLabels& labels) {
  MVGSR_TRY_VOID(check_model(model, labels));
  return model;
}

bool model_files_exist(const fs::path& dir, std::string_view ext) {
  std::error_code ec;
  for (const auto stem : {kCamerasStem, kImagesStem, kPointsStem})
    if (!fs::is_regular_file(dir / (std::string(stem) + std::string(ext)), ec)) return false;
  return true;
}

bool any_model_file_exists(const fs::path& dir, std::string_view ext) {
  std::error_code ec;
  for (const auto stem : {kCamerasStem, kImagesStem, kPointsStem})
    if (fs::exists(dir / (std::string(stem) + std::string(ext)), ec)) return true;
  return false;
}

}  // namespace

// --- public file API -----------------------------------------------------------------------

Result<ColmapModel> read_colmap_model_bin(const fs::path& dir) {
  ColmapModel model;
  model.cameras = MVGSR_TRY(read_cameras_bin(dir / "cameras.bin"));
  model.images = MVGSR_TRY(read_images_bin(dir / "images.bin"));
  model.points = MVGSR_TRY(read_points_bin(dir / "points3D.bin"));
  return finish(std::move(model), labels_in(dir, ".bin"));
}

Result<ColmapModel> read_colmap_model_txt(const fs::path& dir) {
  ColmapModel model;
  model.cameras = MVGSR_TRY(read_cameras_txt(dir / "cameras.txt"));
  model.images = MVGSR_TRY(read_images_txt(dir / "images.txt"));
  model.points = MVGSR_TRY(read_points_txt(dir / "points3D.txt"));
  return finish(std::move(model), labels_in(dir, ".txt"));
}

Result<ColmapModel> read_colmap_model(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return fail(ErrorCode::kNotFound,
                dir.string() + ": COLMAP model folder does not exist or is not a folder");
  // COLMAP's rule: binary when all three .bin files exist, else text. When neither set is
  // complete, read the one that is partly there so the error names the missing file.
  if (model_files_exist(dir, ".bin")) return read_colmap_model_bin(dir);
  if (model_files_exist(dir, ".txt")) return read_colmap_model_txt(dir);
  if (any_model_file_exists(dir, ".bin")) return read_colmap_model_bin(dir);
  if (any_model_file_exists(dir, ".txt")) return read_colmap_model_txt(dir);
  return fail(ErrorCode::kNotFound,
              dir.string() +
                  ": no COLMAP model (cameras, images, points3D as .bin or .txt) in this folder");
}

Result<void> write_colmap_model_txt(const fs::path& dir, const ColmapModel& model) {
  MVGSR_TRY_VOID(check_writable(model, dir, ".txt"));
  for (const auto& image : model.images) {
    const bool bad = image.name.empty() || image.name.find_first_of("\n\r") != std::string::npos ||
                     trim(image.name).size() != image.name.size();
    if (bad)
      return fail(ErrorCode::kInvalidArgument, (dir / "images.txt").string() + ": " +
                                                   image_label(image) +
                                                   ": name cannot be stored in a text model "
                                                   "(empty, line break or surrounding whitespace)");
  }
  MVGSR_TRY_VOID(write_file_atomic(dir / "cameras.txt", cameras_txt(model)));
  MVGSR_TRY_VOID(write_file_atomic(dir / "images.txt", images_txt(model)));
  return write_file_atomic(dir / "points3D.txt", points_txt(model));
}

Result<void> write_colmap_model_bin(const fs::path& dir, const ColmapModel& model) {
  MVGSR_TRY_VOID(check_writable(model, dir, ".bin"));
  for (const auto& image : model.images)
    if (image.name.find('\0') != std::string::npos)
      return fail(ErrorCode::kInvalidArgument, (dir / "images.bin").string() + ": " +
                                                   image_label(image) +
                                                   ": name contains a null character");
  MVGSR_TRY_VOID(write_file_atomic(dir / "cameras.bin", cameras_bin(model.cameras)));
  MVGSR_TRY_VOID(write_file_atomic(dir / "images.bin", images_bin(model.images)));
  return write_file_atomic(dir / "points3D.bin", points_bin(model.points));
}

// --- undistortion --------------------------------------------------------------------------

namespace {

/// Builds OpenCV remap tables from the distorted camera to the pinhole camera with the same K.
///
/// Half-pixel shift: COLMAP's principal point is in continuous coordinates where the centre of
/// pixel (0,0) is (0.5, 0.5); OpenCV's initUndistortRectifyMap and remap put that centre at
/// (0, 0). A point at COLMAP coordinate u is at OpenCV coordinate u − 0.5, so both the source and
/// the new camera matrix use (cx − 0.5, cy − 0.5); focal lengths and distortion (which act on
/// normalised rays) are unchanged. Without the shift the output would be offset by up to half a
/// pixel wherever the distortion is not a pure scaling about the principal point.
Result<std::pair<cv::Mat, cv::Mat>> undistortion_maps(const ColmapCamera& camera) {
  const Intrinsics k = pinhole_intrinsics(camera);
  const auto d = opencv_distortion(camera);
  const cv::Matx33d camera_matrix(k.fx, 0, k.cx - 0.5, 0, k.fy, k.cy - 0.5, 0, 0, 1);
  const cv::Vec4d dist(d[0], d[1], d[2], d[3]);
  cv::Mat map_x, map_y;
  try {
    cv::initUndistortRectifyMap(camera_matrix, dist, cv::noArray(), camera_matrix,
                                cv::Size(k.width, k.height), CV_32FC1, map_x, map_y);
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kInternal,
                std::string("cv::initUndistortRectifyMap failed: ") + e.what());
  }
  return std::pair{std::move(map_x), std::move(map_y)};
}

Result<void> check_undistort_input(int width, int height, int channels,
                                   const ColmapCamera& camera) {
  if (auto r = validate_colmap_camera(camera); !r)
    return fail(ErrorCode::kInvalidArgument, "cannot undistort: " + r.error().message());
  if (width != camera.width || height != camera.height)
    return fail(ErrorCode::kInvalidArgument,
                "cannot undistort: image is " + std::to_string(width) + "x" +
                    std::to_string(height) + " but camera " + std::to_string(camera.id.value()) +
                    " is " + std::to_string(camera.width) + "x" + std::to_string(camera.height));
  if (channels < 1 || channels > 4)
    return fail(ErrorCode::kInvalidArgument,
                "cannot undistort: " + std::to_string(channels) + " channels (supported: 1 to 4)");
  return ok();
}

template <typename T>
Result<ImageBuffer<T>> remap_image(const ImageBuffer<T>& image, const ColmapCamera& camera,
                                   int cv_depth, int interpolation) {
  const auto [map_x, map_y] = MVGSR_TRY(undistortion_maps(camera));
  const int type = CV_MAKETYPE(cv_depth, image.channels());
  // OpenCV needs a non-const pointer for a header; the source is only read.
  const cv::Mat src(image.height(), image.width(), type, const_cast<T*>(image.data().data()));
  ImageBuffer<T> out(image.width(), image.height(), image.channels());
  cv::Mat dst(out.height(), out.width(), type, out.data().data());
  try {
    cv::remap(src, dst, map_x, map_y, interpolation, cv::BORDER_CONSTANT, cv::Scalar::all(0));
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kInternal, std::string("cv::remap failed: ") + e.what());
  }
  MVGSR_CHECK(dst.data == reinterpret_cast<uchar*>(out.data().data()),
              "cv::remap reallocated its output");
  return out;
}

}  // namespace

Result<std::pair<ImageF, Intrinsics>> undistort_to_pinhole(const ImageF& image,
                                                           const ColmapCamera& camera) {
  MVGSR_TRY_VOID(check_undistort_input(image.width(), image.height(), image.channels(), camera));
  if (is_pinhole(camera)) return std::pair{image, pinhole_intrinsics(camera)};
  auto out = MVGSR_TRY(remap_image(image, camera, CV_32F, cv::INTER_LINEAR));
  return std::pair{std::move(out), pinhole_intrinsics(camera)};
}

Result<ImageU8> undistort_mask(const ImageU8& mask, const ColmapCamera& camera) {
  MVGSR_TRY_VOID(check_undistort_input(mask.width(), mask.height(), mask.channels(), camera));
  if (mask.channels() != 1)
    return fail(ErrorCode::kInvalidArgument,
                "cannot undistort mask: " + std::to_string(mask.channels()) + " channels (need 1)");
  if (is_pinhole(camera)) return mask;
  return remap_image(mask, camera, CV_8U, cv::INTER_NEAREST);
}

}  // namespace mvgsr
