#include "mvgsr/io/colmap.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <random>
#include <sstream>

#include "mvgsr/core/fs.h"
#include "test_util.h"

using namespace mvgsr;

namespace {

// --- fixtures ------------------------------------------------------------------------------

/// sqrt of the squared norm summed in `order` (indices into w, x, y, z).
double norm_in_order(const std::array<double, 4>& q, const std::array<int, 4>& order) {
  double s = 0;
  for (const int i : order) s += q[static_cast<std::size_t>(i)] * q[static_cast<std::size_t>(i)];
  return std::sqrt(s);
}

/// A random unit quaternion that COLMAP's renormalisation (q / q.norm() on read and on write)
/// leaves bit-identical: its norm is exactly 1.0 whichever order Eigen sums the squares in
/// (scalar w,x,y,z; SSE2 pairs (w²+y²)+(x²+z²); AVX / x,y,z,w storage orders). Without this, a
/// last-bit difference after COLMAP's renormalisation would be indistinguishable from a bug.
Eigen::Quaterniond colmap_stable_quaternion(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  for (;;) {
    std::array<double, 4> q{n(rng), n(rng), n(rng), n(rng)};
    const double norm = norm_in_order(q, {0, 1, 2, 3});
    for (auto& v : q) v /= norm;
    const double pair_sum = std::sqrt((q[0] * q[0] + q[2] * q[2]) + (q[1] * q[1] + q[3] * q[3]));
    const double half_sum = std::sqrt((q[0] * q[0] + q[1] * q[1]) + (q[2] * q[2] + q[3] * q[3]));
    const double xyzw_pairs = std::sqrt((q[1] * q[1] + q[3] * q[3]) + (q[2] * q[2] + q[0] * q[0]));
    if (norm_in_order(q, {0, 1, 2, 3}) == 1.0 && norm_in_order(q, {1, 2, 3, 0}) == 1.0 &&
        pair_sum == 1.0 && half_sum == 1.0 && xyzw_pairs == 1.0)
      return Eigen::Quaterniond(q[0], q[1], q[2], q[3]);
  }
}

/// A consistent random model: one camera of every supported model, images (some with no
/// keypoints, some keypoints without 3D point), points whose tracks match the images' ids (one
/// point with an empty track). Ids are non-contiguous and not sorted. A few values exercise
/// exact round trips: a subnormal, a negative zero, 1/3.
ColmapModel random_model(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  ColmapModel model;

  const std::array<ColmapCameraModel, 5> models = {
      ColmapCameraModel::kOpenCV, ColmapCameraModel::kSimplePinhole, ColmapCameraModel::kRadial,
      ColmapCameraModel::kPinhole, ColmapCameraModel::kSimpleRadial};
  const std::array<std::uint32_t, 5> camera_ids = {4, 1, 17, 2, 9};
  for (std::size_t c = 0; c < models.size(); ++c) {
    ColmapCamera cam;
    cam.id = CameraId(camera_ids[c]);
    cam.model = models[c];
    cam.width = 200 + static_cast<int>(u01(rng) * 1800);
    cam.height = 150 + static_cast<int>(u01(rng) * 1200);
    const double f = 300 + 900 * u01(rng);
    switch (cam.model) {
      case ColmapCameraModel::kSimplePinhole:
        cam.params = {f, cam.width / 2.0 + u01(rng), cam.height / 2.0 - u01(rng)};
        break;
      case ColmapCameraModel::kPinhole:
        cam.params = {f, f * (1 + 0.01 * u01(rng)), cam.width * u01(rng), cam.height * u01(rng)};
        break;
      case ColmapCameraModel::kSimpleRadial:
        cam.params = {f, cam.width / 2.0, cam.height / 2.0, -0.1 * u01(rng)};
        break;
      case ColmapCameraModel::kRadial:
        cam.params = {f, cam.width * u01(rng), cam.height * u01(rng), -0.1 * u01(rng),
                      0.02 * u01(rng)};
        break;
      case ColmapCameraModel::kOpenCV:
        cam.params = {f,
                      f * 1.001,
                      cam.width * u01(rng),
                      cam.height * u01(rng),
                      -0.2 * u01(rng),
                      0.05 * u01(rng),
                      1e-3 * (u01(rng) - 0.5),
                      1e-3 * (u01(rng) - 0.5)};
        break;
    }
    model.cameras.push_back(cam);
  }

  const int num_images = 7;
  for (int i = 0; i < num_images; ++i) {
    ColmapImage image;
    image.id = ImageId(static_cast<std::uint32_t>(100 - 7 * i + (i % 2) * 50));
    image.cam_from_world_rotation = colmap_stable_quaternion(rng);
    image.cam_from_world_translation =
        Vec3(10 * (u01(rng) - 0.5), 10 * (u01(rng) - 0.5), 10 * u01(rng));
    const auto& cam = model.cameras[static_cast<std::size_t>(i) % model.cameras.size()];
    image.camera_id = cam.id;
    image.name = (i % 3 == 0 ? "sub/dir/" : "") + std::string("frame_") +
                 std::to_string(1000 + i * 13) + ".png";
    const int num_points = (i == 2) ? 0 : 5 + static_cast<int>(u01(rng) * 40);
    for (int j = 0; j < num_points; ++j) {
      image.points2d.emplace_back(cam.width * u01(rng), cam.height * u01(rng));
      image.point3d_ids.push_back(kInvalidPoint3DId);
    }
    model.images.push_back(image);
  }
  model.images[1].cam_from_world_translation.x() = -0.0;
  model.images[3].points2d[0].x() = 1.0 / 3.0;
  model.images[3].points2d[1].y() = 4.9406564584124654e-324;  // smallest subnormal

  const int num_points = 60;
  for (int p = 0; p < num_points; ++p) {
    ColmapPoint3D point;
    point.id =
        Point3DId(1 + static_cast<std::uint64_t>(p) * 7919 + (p % 5 == 0 ? 4000000000ull : 0));
    point.xyz = Vec3(u01(rng) - 0.5, u01(rng) - 0.5, 3 + u01(rng)) * 4.0;
    point.rgb = {static_cast<std::uint8_t>(u01(rng) * 256),
                 static_cast<std::uint8_t>(u01(rng) * 256),
                 static_cast<std::uint8_t>(u01(rng) * 256)};
    point.error = 2.0 * u01(rng);
    const int track_length = p == 7 ? 0 : 1 + static_cast<int>(u01(rng) * 4);
    for (int t = 0; t < track_length; ++t) {
      auto& image = model.images[static_cast<std::size_t>(u01(rng) * num_images)];
      for (std::size_t k = 0; k < image.points2d.size(); ++k) {
        const std::size_t idx =
            (k + static_cast<std::size_t>(u01(rng) * 1000)) % image.points2d.size();
        if (image.point3d_ids[idx] == kInvalidPoint3DId) {
          image.point3d_ids[idx] = point.id;
          point.track.push_back({image.id, static_cast<std::uint32_t>(idx)});
          break;
        }
      }
    }
    model.points.push_back(point);
  }
  model.points[3].error = 0.0;
  return model;
}

// --- exact comparison ----------------------------------------------------------------------

bool same_bits(double a, double b) {
  return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
}

template <typename V>
bool same_bits_vec(const V& a, const V& b) {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (!same_bits(a[i], b[i])) return false;
  return true;
}

/// Empty when the models are bit-identical (doubles compared by bit pattern, so -0 ≠ +0);
/// otherwise the first difference. `sort_by_id` compares COLMAP output (hash-map order).
std::string model_diff(ColmapModel a, ColmapModel b, bool sort_by_id) {
  if (sort_by_id) {
    for (auto* m : {&a, &b}) {
      std::sort(m->cameras.begin(), m->cameras.end(),
                [](const auto& x, const auto& y) { return x.id < y.id; });
      std::sort(m->images.begin(), m->images.end(),
                [](const auto& x, const auto& y) { return x.id < y.id; });
      std::sort(m->points.begin(), m->points.end(),
                [](const auto& x, const auto& y) { return x.id < y.id; });
    }
  }
  std::ostringstream d;
  if (a.cameras.size() != b.cameras.size()) return "camera count differs";
  for (std::size_t i = 0; i < a.cameras.size(); ++i) {
    const auto &x = a.cameras[i], &y = b.cameras[i];
    bool same = x.id == y.id && x.model == y.model && x.width == y.width && x.height == y.height &&
                x.params.size() == y.params.size();
    for (std::size_t k = 0; same && k < x.params.size(); ++k)
      same = same_bits(x.params[k], y.params[k]);
    if (!same) return "camera " + std::to_string(x.id.value()) + " differs";
  }
  if (a.images.size() != b.images.size()) return "image count differs";
  for (std::size_t i = 0; i < a.images.size(); ++i) {
    const auto &x = a.images[i], &y = b.images[i];
    const std::string what = "image " + std::to_string(x.id.value());
    if (x.id != y.id || x.camera_id != y.camera_id || x.name != y.name)
      return what + " header differs";
    if (!same_bits_vec(x.cam_from_world_rotation.coeffs(), y.cam_from_world_rotation.coeffs()) ||
        !same_bits_vec(x.cam_from_world_translation, y.cam_from_world_translation))
      return what + " pose differs";
    if (x.points2d.size() != y.points2d.size() || x.point3d_ids != y.point3d_ids)
      return what + " point ids differ";
    for (std::size_t k = 0; k < x.points2d.size(); ++k)
      if (!same_bits_vec(x.points2d[k], y.points2d[k]))
        return what + " point2D " + std::to_string(k) + " differs";
  }
  if (a.points.size() != b.points.size()) return "point count differs";
  for (std::size_t i = 0; i < a.points.size(); ++i) {
    const auto &x = a.points[i], &y = b.points[i];
    if (x.id != y.id || !same_bits_vec(x.xyz, y.xyz) || x.rgb != y.rgb ||
        !same_bits(x.error, y.error) || x.track != y.track)
      return "point3D " + std::to_string(x.id.value()) + " differs";
  }
  return "";
}

std::vector<std::uint8_t> bytes_of(const fs::path& p) {
  auto r = read_file_bytes(p);
  REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
  return *r;
}

void require_same_files(const fs::path& a, const fs::path& b, std::string_view ext) {
  for (const std::string stem : {"cameras", "images", "points3D"}) {
    const std::string name = stem + std::string(ext);
    INFO("file: ", name);
    CHECK(bytes_of(a / name) == bytes_of(b / name));
  }
}

ColmapModel require_read(Result<ColmapModel> r) {
  REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
  return std::move(*r);
}

void require_ok(const Result<void>& r) {
  REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
}

/// Rewrites text line `line` (1-based) of a file with `edit`.
template <typename F>
void edit_line(const fs::path& path, int line, F edit) {
  const std::string text = *read_file_text(path);
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) lines.push_back(l);
  REQUIRE(line - 1 < static_cast<int>(lines.size()));
  edit(lines[static_cast<std::size_t>(line - 1)]);
  std::string out;
  for (const auto& l : lines) out += l + "\n";
  require_ok(write_file_atomic(path, out));
}

/// Replaces the `field`-th (0-based) space-separated field of text line `line` (1-based).
void edit_field(const fs::path& path, int line, int field, const std::string& value) {
  edit_line(path, line, [&](std::string& l) {
    std::istringstream ls(l);
    std::vector<std::string> fields;
    for (std::string f; ls >> f;) fields.push_back(f);
    REQUIRE(field < static_cast<int>(fields.size()));
    fields[static_cast<std::size_t>(field)] = value;
    l.clear();
    for (const auto& f : fields) l += (l.empty() ? "" : " ") + f;
  });
}

/// Expects a read error with `code` whose message names `file` (and contains `also`).
void check_read_error(const Result<ColmapModel>& r, ErrorCode code, const std::string& file,
                      const std::string& also = "") {
  REQUIRE_FALSE(r);
  INFO("error: ", r.error().what());
  CHECK(r.error().code() == code);
  CHECK(r.error().message().find(file) != std::string::npos);
  if (!also.empty()) CHECK(r.error().message().find(also) != std::string::npos);
}

int colmap_convert(const fs::path& in, const fs::path& out, const std::string& type,
                   const fs::path& log) {
  fs::create_directories(out);
  return test::run_command("colmap model_converter --input_path '" + in.string() +
                           "' --output_path '" + out.string() + "' --output_type " + type + " > '" +
                           log.string() + "' 2>&1");
}

}  // namespace

// --- camera models -------------------------------------------------------------------------

TEST_CASE("io/colmap: camera model names, ids, parameter counts and intrinsics") {
  CHECK(colmap_param_count(ColmapCameraModel::kSimplePinhole) == 3);
  CHECK(colmap_param_count(ColmapCameraModel::kPinhole) == 4);
  CHECK(colmap_param_count(ColmapCameraModel::kSimpleRadial) == 4);
  CHECK(colmap_param_count(ColmapCameraModel::kRadial) == 5);
  CHECK(colmap_param_count(ColmapCameraModel::kOpenCV) == 8);
  for (int id = 0; id <= 4; ++id) {
    const auto m = colmap_model_from_id(id);
    REQUIRE(m);
    CHECK(static_cast<int>(*m) == id);
    const auto by_name = colmap_model_from_name(colmap_model_name(*m));
    REQUIRE(by_name);
    CHECK(*by_name == *m);
  }
  CHECK(colmap_model_name(ColmapCameraModel::kOpenCV) == "OPENCV");
  for (const int id : {5, 6, 7, 10, 11, -1}) {
    const auto m = colmap_model_from_id(id);
    REQUIRE_FALSE(m);
    CHECK(m.error().code() == ErrorCode::kUnsupported);
  }
  CHECK(colmap_model_from_id(7).error().message().find("FOV") != std::string::npos);
  for (const char* name : {"FOV", "FULL_OPENCV", "OPENCV_FISHEYE", "pinhole", ""})
    CHECK(colmap_model_from_name(name).error().code() == ErrorCode::kUnsupported);

  const ColmapCamera simple{
      CameraId(1), ColmapCameraModel::kSimpleRadial, 640, 480, {500, 320.5, 240.25, 0.01}};
  const Intrinsics k = pinhole_intrinsics(simple);
  CHECK(k.width == 640);
  CHECK(k.height == 480);
  CHECK(k.fx == 500);
  CHECK(k.fy == 500);
  CHECK(k.cx == 320.5);
  CHECK(k.cy == 240.25);
  const ColmapCamera opencv{
      CameraId(2), ColmapCameraModel::kOpenCV, 100, 80, {90, 91, 50, 40, 0, 0, 0, 0}};
  const Intrinsics k2 = pinhole_intrinsics(opencv);
  CHECK(k2.fx == 90);
  CHECK(k2.fy == 91);
  CHECK(k2.cx == 50);
  CHECK(k2.cy == 40);
  CHECK_FALSE(is_pinhole(simple));
  CHECK(is_pinhole(opencv));  // all distortion coefficients zero
  CHECK(is_pinhole({CameraId(3), ColmapCameraModel::kPinhole, 10, 10, {1, 1, 5, 5}}));

  CHECK(validate_colmap_camera({CameraId(4), ColmapCameraModel::kPinhole, 10, 10, {1, 1, 5}})
            .error()
            .code() == ErrorCode::kParse);
  CHECK(validate_colmap_camera({CameraId(4), ColmapCameraModel::kPinhole, 0, 10, {1, 1, 5, 5}})
            .error()
            .code() == ErrorCode::kParse);
}

// --- round trips ---------------------------------------------------------------------------

TEST_CASE("io/colmap: binary model round-trips exactly, in file order") {
  const ColmapModel model = random_model(1);
  require_ok(validate_colmap_model(model));
  test::ScratchDir dir("colmap-bin");
  require_ok(write_colmap_model_bin(dir.path(), model));
  const ColmapModel back = require_read(read_colmap_model_bin(dir.path()));
  CHECK(model_diff(model, back, false) == "");
  CHECK(back == model);
  const ColmapModel via_auto = require_read(read_colmap_model(dir.path()));
  CHECK(model_diff(model, via_auto, false) == "");
  // No temp files left behind by the atomic writes.
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path())) ++files;
  CHECK(files == 3);
}

TEST_CASE("io/colmap: text model round-trips exactly, in file order") {
  const ColmapModel model = random_model(2);
  test::ScratchDir dir("colmap-txt");
  require_ok(write_colmap_model_txt(dir.path(), model));
  const ColmapModel back = require_read(read_colmap_model_txt(dir.path()));
  CHECK(model_diff(model, back, false) == "");
  const ColmapModel via_auto = require_read(read_colmap_model(dir.path()));
  CHECK(model_diff(model, via_auto, false) == "");
}

TEST_CASE("io/colmap: bin -> txt -> bin and txt -> bin -> txt reproduce the files byte for byte") {
  const ColmapModel model = random_model(3);
  test::ScratchDir dir("colmap-chain");
  require_ok(write_colmap_model_bin(dir / "a", model));
  require_ok(write_colmap_model_txt(dir / "b", require_read(read_colmap_model_bin(dir / "a"))));
  require_ok(write_colmap_model_bin(dir / "c", require_read(read_colmap_model_txt(dir / "b"))));
  require_same_files(dir / "a", dir / "c", ".bin");
  require_ok(write_colmap_model_txt(dir / "d", require_read(read_colmap_model_bin(dir / "c"))));
  require_same_files(dir / "b", dir / "d", ".txt");
}

TEST_CASE("io/colmap: read_colmap_model prefers the binary model, like COLMAP") {
  test::ScratchDir dir("colmap-prefer");
  ColmapModel bin_model = random_model(4);
  ColmapModel txt_model = bin_model;
  txt_model.points.pop_back();
  for (auto& image : txt_model.images)
    for (auto& id : image.point3d_ids)
      if (id == bin_model.points.back().id) id = kInvalidPoint3DId;
  require_ok(write_colmap_model_bin(dir.path(), bin_model));
  require_ok(write_colmap_model_txt(dir.path(), txt_model));
  CHECK(require_read(read_colmap_model(dir.path())).points.size() == bin_model.points.size());
  fs::remove(dir / "points3D.bin");
  // COLMAP's rule is "all three .bin, else all three .txt": an incomplete binary set falls back.
  CHECK(require_read(read_colmap_model(dir.path())).points.size() == txt_model.points.size());

  const auto missing = read_colmap_model(dir / "nope");
  REQUIRE_FALSE(missing);
  CHECK(missing.error().code() == ErrorCode::kNotFound);
  fs::create_directories(dir / "empty");
  CHECK(read_colmap_model(dir / "empty").error().code() == ErrorCode::kNotFound);
}

TEST_CASE("io/colmap: text reader accepts what other writers produce") {
  // CRLF line ends, tabs, a leading '+', a final image without its (empty) keypoint line, and a
  // name with a space (kept whole; COLMAP would keep only "my").
  test::ScratchDir dir("colmap-lenient");
  require_ok(
      write_file_atomic(dir / "cameras.txt", "# c\r\n1\tPINHOLE 640 480 500 +500 320 240\r\n"));
  require_ok(write_file_atomic(
      dir / "images.txt",
      "# i\r\n3 1 0 0 0 0.5 0 0 1 a.png\r\n10 20 5\r\n4 1 0 0 0 0 0 0 1 my image.png\r\n"));
  require_ok(write_file_atomic(dir / "points3D.txt", "5 1 2 3 255 0 7 0.25 3 0\r\n"));
  const ColmapModel m = require_read(read_colmap_model(dir.path()));
  REQUIRE(m.cameras.size() == 1);
  CHECK(m.cameras[0].params[1] == 500.0);
  REQUIRE(m.images.size() == 2);
  CHECK(m.images[0].points2d.size() == 1);
  CHECK(m.images[0].point3d_ids[0] == Point3DId(5));
  CHECK(m.images[1].name == "my image.png");
  CHECK(m.images[1].points2d.empty());
  REQUIRE(m.points.size() == 1);
  CHECK(m.points[0].rgb == std::array<std::uint8_t, 3>{255, 0, 7});
  CHECK(m.points[0].track == std::vector<ColmapTrackElement>{{ImageId(3), 0}});
}

// --- interop with COLMAP 3.8 ---------------------------------------------------------------
//
// Findings with Debian's colmap 3.8 (model_converter), which these tests pin down:
// - COLMAP writes cameras, images and points in std::unordered_map iteration order (for
//   libstdc++ and these ids: reverse insertion order), so models are compared by id and our
//   bytes are compared against COLMAP's after reading COLMAP's output (same order).
// - Text numbers use precision(17), i.e. "%.17g": text output is exact, so no tolerance is
//   needed (the brief allowed 1e-6 relative; the comparisons below are bit-exact).
// - COLMAP renormalises quaternions on read and on write (q / q.norm()); fixtures use quaternions
//   whose norm evaluates to exactly 1.0, so the renormalisation is the identity.
// - The header's "mean track length" is observations counted in images / number of points, and
//   a point with an empty track is written as "... ERROR " with a trailing space.

TEST_CASE(
    "io/colmap: COLMAP 3.8 reads our text model and writes binary files we reproduce byte for "
    "byte") {
  if (!test::have_command("colmap")) {
    MESSAGE("colmap not installed: skipping interop test");
    return;
  }
  const ColmapModel model = random_model(5);
  test::ScratchDir dir("colmap-interop-txt");
  require_ok(write_colmap_model_txt(dir / "ours_txt", model));
  REQUIRE(colmap_convert(dir / "ours_txt", dir / "colmap_bin", "BIN", dir / "log.txt") == 0);
  const ColmapModel from_colmap = require_read(read_colmap_model_bin(dir / "colmap_bin"));
  CHECK(model_diff(model, from_colmap, true) == "");
  // Written by us in COLMAP's order, the files must be identical.
  require_ok(write_colmap_model_bin(dir / "ours_bin", from_colmap));
  require_same_files(dir / "colmap_bin", dir / "ours_bin", ".bin");
}

TEST_CASE(
    "io/colmap: COLMAP 3.8 reads our binary model and writes text files we reproduce byte for "
    "byte") {
  if (!test::have_command("colmap")) {
    MESSAGE("colmap not installed: skipping interop test");
    return;
  }
  const ColmapModel model = random_model(6);
  test::ScratchDir dir("colmap-interop-bin");
  require_ok(write_colmap_model_bin(dir / "ours_bin", model));
  REQUIRE(colmap_convert(dir / "ours_bin", dir / "colmap_txt", "TXT", dir / "log.txt") == 0);
  const ColmapModel from_colmap = require_read(read_colmap_model_txt(dir / "colmap_txt"));
  CHECK(model_diff(model, from_colmap, true) == "");
  require_ok(write_colmap_model_txt(dir / "ours_txt", from_colmap));
  require_same_files(dir / "colmap_txt", dir / "ours_txt", ".txt");
  // And COLMAP's binary output of its own text equals ours too (txt -> COLMAP -> bin).
  REQUIRE(colmap_convert(dir / "colmap_txt", dir / "colmap_bin", "BIN", dir / "log2.txt") == 0);
  require_ok(write_colmap_model_bin(dir / "ours_bin2",
                                    require_read(read_colmap_model_bin(dir / "colmap_bin"))));
  require_same_files(dir / "colmap_bin", dir / "ours_bin2", ".bin");
}

// --- errors --------------------------------------------------------------------------------

TEST_CASE("io/colmap: error: missing file") {
  test::ScratchDir dir("colmap-err-missing");
  require_ok(write_colmap_model_bin(dir.path(), random_model(7)));
  fs::remove(dir / "images.bin");
  check_read_error(read_colmap_model_bin(dir.path()), ErrorCode::kNotFound, "images.bin");
  // The automatic reader also names the missing binary file rather than reporting "no model".
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kNotFound, "images.bin");
}

TEST_CASE("io/colmap: error: truncated images.bin") {
  test::ScratchDir dir("colmap-err-trunc");
  require_ok(write_colmap_model_bin(dir.path(), random_model(8)));
  auto bytes = bytes_of(dir / "images.bin");
  bytes.resize(bytes.size() / 2);
  require_ok(write_file_atomic(dir / "images.bin", bytes));
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, "images.bin",
                   "truncated: expected");
  // Also a file cut inside the record count.
  bytes.resize(5);
  require_ok(write_file_atomic(dir / "images.bin", bytes));
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, "images.bin",
                   "truncated: expected 8 more bytes at offset 0");
}

TEST_CASE("io/colmap: error: unknown camera model id in cameras.bin") {
  test::ScratchDir dir("colmap-err-model-bin");
  require_ok(write_colmap_model_bin(dir.path(), random_model(9)));
  auto bytes = bytes_of(dir / "cameras.bin");
  bytes[8 + 4] = 7;  // first camera's int32 model id (after the count and the camera id): FOV
  require_ok(write_file_atomic(dir / "cameras.bin", bytes));
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kUnsupported, "cameras.bin", "FOV");
}

TEST_CASE("io/colmap: error: unknown camera model name in cameras.txt") {
  test::ScratchDir dir("colmap-err-model-txt");
  require_ok(write_colmap_model_txt(dir.path(), random_model(10)));
  edit_field(dir / "cameras.txt", 4, 1, "FOV");  // line 4: first camera after 3 comment lines
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kUnsupported, "cameras.txt line 4",
                   "camera model FOV");
  edit_field(dir / "cameras.txt", 4, 1, "NO_SUCH_MODEL");
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kUnsupported, "cameras.txt line 4",
                   "unknown camera model NO_SUCH_MODEL");
}

TEST_CASE("io/colmap: error: wrong parameter count in cameras.txt") {
  test::ScratchDir dir("colmap-err-params");
  require_ok(write_colmap_model_txt(dir.path(), random_model(11)));
  std::string text = *read_file_text(dir / "cameras.txt");
  const std::size_t eol =
      text.find('\n', text.find("\n4 OPENCV") + 1);  // first camera: OPENCV, id 4
  text.insert(eol, " 0.5");
  require_ok(write_file_atomic(dir / "cameras.txt", text));
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, "cameras.txt line 4",
                   "needs 8 parameters, got 9");
}

TEST_CASE("io/colmap: error: NaN pose in images.txt") {
  test::ScratchDir dir("colmap-err-nan");
  require_ok(write_colmap_model_txt(dir.path(), random_model(12)));
  edit_field(dir / "images.txt", 5, 6, "nan");  // line 5: first image, field 6: TY
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, "images.txt line 5", "TY");
}

TEST_CASE("io/colmap: error: zero quaternion in images.bin") {
  test::ScratchDir dir("colmap-err-zero-q");
  ColmapModel model = random_model(13);
  require_ok(write_colmap_model_bin(dir.path(), model));
  auto bytes = bytes_of(dir / "images.bin");
  std::fill(bytes.begin() + 8 + 4, bytes.begin() + 8 + 4 + 32, std::uint8_t{0});  // first qvec
  require_ok(write_file_atomic(dir / "images.bin", bytes));
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, "images.bin", "zero norm");
  // The writer refuses such a model as well.
  model.images[0].cam_from_world_rotation = Eigen::Quaterniond(0, 0, 0, 0);
  CHECK(write_colmap_model_bin(dir / "out", model).error().code() == ErrorCode::kInvalidArgument);
}

TEST_CASE("io/colmap: error: image referencing an unknown camera") {
  test::ScratchDir dir("colmap-err-camera");
  ColmapModel model = random_model(14);
  require_ok(write_colmap_model_txt(dir.path(), model));
  edit_field(dir / "images.txt", 5, 8, "999");  // first image's CAMERA_ID
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kInconsistent, "images.txt",
                   "camera 999");
  model.images[0].camera_id = CameraId(999);
  const auto w = write_colmap_model_bin(dir / "out", model);
  REQUIRE_FALSE(w);
  CHECK(w.error().code() == ErrorCode::kInvalidArgument);
  CHECK_FALSE(fs::exists(dir / "out" / "cameras.bin"));  // nothing written
}

TEST_CASE("io/colmap: error: malformed text lines report their line number") {
  test::ScratchDir dir("colmap-err-lines");
  const ColmapModel model = random_model(15);
  require_ok(write_colmap_model_txt(dir.path(), model));
  // Line of the first point with a non-empty track (3 comment lines, then one line per point).
  const auto tracked = std::find_if(model.points.begin(), model.points.end(),
                                    [](const ColmapPoint3D& p) { return !p.track.empty(); });
  REQUIRE(tracked != model.points.end());
  const int line = 4 + static_cast<int>(tracked - model.points.begin());
  const std::string at = "points3D.txt line " + std::to_string(line);
  const auto original = *read_file_text(dir / "points3D.txt");

  edit_line(dir / "points3D.txt", line, [](std::string& l) { l += " 12"; });  // odd track
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, at, "TRACK");

  require_ok(write_file_atomic(dir / "points3D.txt", original));
  edit_field(dir / "points3D.txt", line, 4, "256");  // R out of range
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, at, "R '256'");

  require_ok(write_file_atomic(dir / "points3D.txt", original));
  edit_field(dir / "points3D.txt", line, 2, "1.5.2");  // Y not a number
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, at, "Y '1.5.2'");

  require_ok(write_file_atomic(dir / "points3D.txt", original));
  edit_field(dir / "points3D.txt", line, 8, "424242");  // track names an unknown image
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kInconsistent, "points3D.txt",
                   "image 424242");

  require_ok(write_file_atomic(dir / "points3D.txt", original));
  edit_line(dir / "images.txt", 6,
            [](std::string& l) { l += " 3.5"; });  // keypoints not in triples
  check_read_error(read_colmap_model(dir.path()), ErrorCode::kParse, "images.txt line 6",
                   "triples");
}

TEST_CASE("io/colmap: every truncation and random corruption of a binary model fails cleanly") {
  // A small model keeps this exhaustive over every prefix length of every file.
  ColmapModel model = random_model(16);
  model.images.resize(3);
  model.points.clear();
  for (auto& image : model.images)
    for (auto& id : image.point3d_ids) id = kInvalidPoint3DId;
  test::ScratchDir dir("colmap-corrupt");
  require_ok(write_colmap_model_bin(dir.path(), model));
  for (const std::string name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const auto original = bytes_of(dir / name);
    for (std::size_t len = 0; len < original.size(); ++len) {
      require_ok(write_file_atomic(dir / name, std::span(original.data(), len)));
      const auto r = read_colmap_model_bin(dir.path());
      REQUIRE_FALSE(r);
      CHECK(r.error().code() == ErrorCode::kParse);
      CHECK(r.error().message().find(name) != std::string::npos);
    }
    // Random byte changes: any outcome but a crash (run under the sanitizer build in CI).
    std::mt19937_64 rng(17);
    for (int trial = 0; trial < 300; ++trial) {
      auto bytes = original;
      for (int k = 0; k < 3; ++k) bytes[rng() % bytes.size()] = static_cast<std::uint8_t>(rng());
      require_ok(write_file_atomic(dir / name, bytes));
      const auto r = read_colmap_model_bin(dir.path());
      if (!r) CHECK(r.error().message().find(name) != std::string::npos);
    }
    require_ok(write_file_atomic(dir / name, original));
  }
}

// --- undistortion --------------------------------------------------------------------------

namespace {

/// COLMAP's distortion (src/base/camera_models.h), written independently of the library: maps
/// normalised ideal coordinates to normalised distorted ones. OPENCV: radial k1, k2 and
/// tangential p1, p2; SIMPLE_RADIAL / RADIAL are the special cases p = 0 (and k2 = 0).
Vec2 distort(const Vec2& p, double k1, double k2, double p1, double p2) {
  const double x = p.x(), y = p.y();
  const double r2 = x * x + y * y;
  const double radial = k1 * r2 + k2 * r2 * r2;
  return {x + x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
          y + y * radial + 2 * p2 * x * y + p1 * (r2 + 2 * y * y)};
}

/// Inverse of `distort` by Newton's method with a numeric Jacobian.
Vec2 undistort(const Vec2& pd, double k1, double k2, double p1, double p2) {
  Vec2 p = pd;
  for (int it = 0; it < 50; ++it) {
    const Vec2 r = distort(p, k1, k2, p1, p2) - pd;
    if (r.norm() < 1e-15) break;
    const double h = 1e-7;
    Eigen::Matrix2d jac;
    jac.col(0) =
        (distort(p + Vec2(h, 0), k1, k2, p1, p2) - distort(p - Vec2(h, 0), k1, k2, p1, p2)) /
        (2 * h);
    jac.col(1) =
        (distort(p + Vec2(0, h), k1, k2, p1, p2) - distort(p - Vec2(0, h), k1, k2, p1, p2)) /
        (2 * h);
    p -= jac.inverse() * r;
  }
  return p;
}

/// A smooth checkerboard (squares of `square` px, edges a few px wide so bilinear sampling is
/// accurate while a half-pixel shift is clearly visible), at continuous COLMAP coordinates.
double checker(double u, double v, double square) {
  return 0.5 + 0.5 * std::tanh(4.0 * std::sin(M_PI * u / square) * std::sin(M_PI * v / square));
}

struct DistortionCase {
  ColmapCamera camera;
  double k1, k2, p1, p2;
};

std::vector<DistortionCase> distortion_cases() {
  const int w = 320, h = 240;
  return {
      {{CameraId(1),
        ColmapCameraModel::kOpenCV,
        w,
        h,
        {280, 275, 163.7, 118.2, -0.18, 0.04, 0.002, -0.0015}},
       -0.18,
       0.04,
       0.002,
       -0.0015},
      {{CameraId(2), ColmapCameraModel::kSimpleRadial, w, h, {290, 158.3, 121.9, -0.15}},
       -0.15,
       0,
       0,
       0},
      {{CameraId(3), ColmapCameraModel::kRadial, w, h, {270, 161.1, 117.6, -0.2, 0.06}},
       -0.2,
       0.06,
       0,
       0},
  };
}

/// Pixel (i, j) of the distorted camera: its centre (i + 0.5, j + 0.5) back to the ideal pinhole
/// image plane, where the checkerboard is defined.
Vec2 ideal_position_of_distorted_pixel(const DistortionCase& c, int i, int j) {
  const Intrinsics k = pinhole_intrinsics(c.camera);
  const Vec2 pd((i + 0.5 - k.cx) / k.fx, (j + 0.5 - k.cy) / k.fy);
  const Vec2 p = undistort(pd, c.k1, c.k2, c.p1, c.p2);
  return {k.fx * p.x() + k.cx, k.fy * p.y() + k.cy};
}

/// Whether ideal pixel (i, j) samples the distorted image at least 2 px inside its border.
bool source_inside(const DistortionCase& c, int i, int j) {
  const Intrinsics k = pinhole_intrinsics(c.camera);
  const Vec2 p((i + 0.5 - k.cx) / k.fx, (j + 0.5 - k.cy) / k.fy);
  const Vec2 pd = distort(p, c.k1, c.k2, c.p1, c.p2);
  const double u = k.fx * pd.x() + k.cx, v = k.fy * pd.y() + k.cy;
  return u > 2 && v > 2 && u < k.width - 2 && v < k.height - 2;
}

}  // namespace

TEST_CASE("io/colmap: undistort_to_pinhole inverts the COLMAP distortion models") {
  const double square = 16.0;
  for (const auto& c : distortion_cases()) {
    INFO("model: ", colmap_model_name(c.camera.model));
    const int w = c.camera.width, h = c.camera.height;
    ImageF ideal(w, h, 3), distorted(w, h, 3);
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const double vi = checker(i + 0.5, j + 0.5, square);
        const Vec2 q = ideal_position_of_distorted_pixel(c, i, j);
        const double vd = checker(q.x(), q.y(), square);
        for (int ch = 0; ch < 3; ++ch) {
          ideal.at(i, j, ch) = static_cast<float>(ch == 1 ? 1.0 - vi : vi);
          distorted.at(i, j, ch) = static_cast<float>(ch == 1 ? 1.0 - vd : vd);
        }
      }
    const auto r = undistort_to_pinhole(distorted, c.camera);
    REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
    const auto& [undistorted, k] = *r;
    CHECK(k.fx == pinhole_intrinsics(c.camera).fx);
    CHECK(k.cx == pinhole_intrinsics(c.camera).cx);
    REQUIRE(undistorted.width() == w);
    REQUIRE(undistorted.height() == h);

    // Mean absolute errors over pixels whose source is inside the distorted image: result vs
    // ideal, and the untouched distorted image vs ideal (how much there was to correct).
    double err = 0, err_distorted = 0, max_err = 0;
    int n = 0;
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        if (!source_inside(c, i, j)) continue;
        for (int ch = 0; ch < 3; ++ch) {
          const double e = std::abs(undistorted.at(i, j, ch) - ideal.at(i, j, ch));
          err += e;
          max_err = std::max(max_err, e);
          err_distorted += std::abs(distorted.at(i, j, ch) - ideal.at(i, j, ch));
        }
        ++n;
      }
    REQUIRE(n > w * h / 2);
    err /= 3.0 * n;
    err_distorted /= 3.0 * n;
    INFO("mean abs error ", err, " (max ", max_err, "), distorted image ", err_distorted);
    // Tolerances: bilinear resampling of this soft checkerboard (edges ~3 px wide) costs ~0.006
    // mean / ~0.04 max (measured with OpenCV 4.6); the distorted input is ~0.2 off. The
    // pixel-centre convention moves edges by < 0.2 px here and is checked precisely by the blob
    // test below.
    CHECK(err < 0.008);
    CHECK(max_err < 0.06);
    CHECK(err_distorted > 20 * err);
  }
}

TEST_CASE("io/colmap: undistortion keeps COLMAP's pixel-centre convention (blob centroids)") {
  // Round Gaussian blobs at known ideal positions, rendered through the distortion; after
  // undistortion each blob's intensity centroid (pixel (i, j) at (i + 0.5, j + 0.5)) must be back
  // at its ideal position. Getting the half-pixel shift between COLMAP and OpenCV wrong moves
  // the distortion centre by half a pixel, which displaces the corner blobs by ~0.13 px.
  const double sigma = 2.0;
  for (const auto& c : distortion_cases()) {
    INFO("model: ", colmap_model_name(c.camera.model));
    const int w = c.camera.width, h = c.camera.height;
    std::vector<Vec2> centres;
    for (int by = 0; by < 4; ++by)
      for (int bx = 0; bx < 5; ++bx) centres.emplace_back(25.3 + bx * 67.1, 22.7 + by * 64.9);
    ImageF distorted(w, h, 1);
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const Vec2 q = ideal_position_of_distorted_pixel(c, i, j);
        double v = 0;
        for (const auto& m : centres) v += std::exp(-(q - m).squaredNorm() / (2 * sigma * sigma));
        distorted.at(i, j) = static_cast<float>(v);
      }
    const auto r = undistort_to_pinhole(distorted, c.camera);
    REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
    double max_offset = 0;
    for (const auto& m : centres) {
      const int radius = 7;
      Vec2 sum = Vec2::Zero();
      double weight = 0;
      for (int j = static_cast<int>(m.y()) - radius; j <= static_cast<int>(m.y()) + radius; ++j)
        for (int i = static_cast<int>(m.x()) - radius; i <= static_cast<int>(m.x()) + radius; ++i) {
          if (i < 0 || j < 0 || i >= w || j >= h) continue;
          const double v = r->first.at(i, j);
          sum += v * Vec2(i + 0.5, j + 0.5);
          weight += v;
        }
      REQUIRE(weight > 1.0);
      max_offset = std::max(max_offset, (sum / weight - m).norm());
    }
    INFO("largest centroid offset ", max_offset, " px");
    // Tolerance: measured 0.023 px with the right convention (OpenCV's remap quantises sub-pixel
    // positions to 1/32 px) and 0.13-0.14 px with the shift left out, so 0.05 separates the two.
    CHECK(max_offset < 0.05);
  }
}

TEST_CASE("io/colmap: undistort_mask resamples masks with nearest neighbour") {
  const auto c = distortion_cases()[0];
  const int w = c.camera.width, h = c.camera.height;
  const auto inside_disk = [](double u, double v) {
    return std::hypot(u - 220.0, v - 70.0) < 45.0;
  };
  ImageU8 ideal(w, h, 1), distorted(w, h, 1);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      ideal.at(i, j) = inside_disk(i + 0.5, j + 0.5) ? 255 : 0;
      const Vec2 q = ideal_position_of_distorted_pixel(c, i, j);
      distorted.at(i, j) = inside_disk(q.x(), q.y()) ? 255 : 0;
    }
  const auto r = undistort_mask(distorted, c.camera);
  REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
  int wrong = 0, wrong_before = 0, set = 0;
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      const auto v = r->at(i, j);
      CHECK((v == 0 || v == 255));
      wrong += v != ideal.at(i, j);
      wrong_before += distorted.at(i, j) != ideal.at(i, j);
      set += ideal.at(i, j) != 0;
    }
  INFO("wrong pixels ", wrong, " of ", set, " in the disk; before undistortion ", wrong_before);
  // Nearest sampling can only flip pixels on the disk's boundary (~2π·45 ≈ 280 px); allow a third.
  CHECK(wrong < 100);
  CHECK(wrong_before > 5 * wrong);
}

TEST_CASE("io/colmap: undistortion passes pinhole images through and rejects mismatched sizes") {
  const ColmapCamera pinhole{CameraId(1), ColmapCameraModel::kPinhole, 8, 6, {10, 11, 4, 3}};
  ImageF img(8, 6, 3);
  for (std::size_t i = 0; i < img.data().size(); ++i)
    img.data()[i] = static_cast<float>(i % 7) / 7.0f;
  const auto r = undistort_to_pinhole(img, pinhole);
  REQUIRE(r);
  CHECK(r->first == img);
  CHECK(r->second.fy == 11);

  const ColmapCamera radial{CameraId(2), ColmapCameraModel::kSimpleRadial, 10, 6, {10, 5, 3, 0.1}};
  const auto bad = undistort_to_pinhole(img, radial);
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code() == ErrorCode::kInvalidArgument);
  CHECK(undistort_mask(ImageU8(8, 6, 1), radial).error().code() == ErrorCode::kInvalidArgument);
  CHECK(undistort_mask(ImageU8(10, 6, 3), radial).error().code() == ErrorCode::kInvalidArgument);
}
