// The committed sample is what its README says, and the demo chain runs on it with the real
// binaries.
#include <doctest/doctest.h>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/colmap.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/tools/import.h"
#include "test_util.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {
std::string bin(const char* tool) {
  return (test::bin_dir() / tool).string();
}
}  // namespace

namespace {
/// Equal up to the last bits of floating point: the sample is regenerated on machines whose
/// compiler flags (-march=native, FMA contraction, sanitizers) round differently.
void check_images_close(const ImageF& a, const ImageF& b) {
  REQUIRE(a.width() == b.width());
  REQUIRE(a.height() == b.height());
  std::size_t off = 0;
  float worst = 0;
  for (std::size_t i = 0; i < a.data().size(); ++i) {
    const float d = std::abs(a.data()[i] - b.data()[i]);
    worst = std::max(worst, d);
    off += d > 0;
  }
  CHECK(worst <= 1.5f / 255);
  CHECK(static_cast<double>(off) / static_cast<double>(a.data().size()) < 1e-3);
}
}  // namespace

TEST_CASE("tools/sample: data/sample is reproduced by the command in data/README.md") {
  test::ScratchDir dir("sample_regen");
  const auto out = dir / "sample";
  REQUIRE(test::run_command(bin("mvgsr-synth") + " -q -o " + out.string() +
                            " --seed 1 --views 32 --width 256 --height 192 --sparse-points 2000 "
                            "--no-gt-maps --colmap-binary") == 0);
  const auto committed = test::source_dir() / "data" / "sample";
  for (const char* f : {"0000", "0013", "0031"}) {
    check_images_close(read_image(committed / "images" / (std::string(f) + ".png")).value().rgb,
                       read_image(out / "images" / (std::string(f) + ".png")).value().rgb);
    const auto ma = read_mask(committed / "masks" / (std::string(f) + ".png")).value();
    const auto mb = read_mask(out / "masks" / (std::string(f) + ".png")).value();
    std::size_t differ = 0;
    for (std::size_t i = 0; i < ma.pixel_count(); ++i) differ += ma.data()[i] != mb.data()[i];
    CHECK(differ <= 2);  // a pixel centre exactly on a silhouette edge may flip
  }
  const auto ca = read_colmap_model(committed / "sparse" / "0").value();
  const auto cb = read_colmap_model(out / "sparse" / "0").value();
  REQUIRE(ca.images.size() == cb.images.size());
  for (std::size_t i = 0; i < ca.images.size(); ++i) {
    CHECK((ca.images[i].cam_from_world().R - cb.images[i].cam_from_world().R).norm() < 1e-9);
    CHECK((ca.images[i].cam_from_world().t - cb.images[i].cam_from_world().t).norm() < 1e-9);
  }
  // Point visibility sits on a depth threshold, so a few points may differ between machines.
  CHECK(std::abs(static_cast<double>(ca.points.size()) - static_cast<double>(cb.points.size())) <=
        0.01 * static_cast<double>(ca.points.size()));
  const auto a = read_mesh_ply(committed / "gt" / "mesh.ply").value();
  const auto b = read_mesh_ply(out / "gt" / "mesh.ply").value();
  REQUIRE(a.vertices.size() == b.vertices.size());
  CHECK(a.faces == b.faces);
  float worst = 0;
  for (std::size_t i = 0; i < a.vertices.size(); ++i)
    worst = std::max(worst, (a.vertices[i] - b.vertices[i]).norm());
  CHECK(worst < 1e-5f);
}

TEST_CASE("tools/sample: end to end with the real binaries — import, GT maps, robustify") {
  test::ScratchDir dir("sample_e2e");
  const auto sample = test::source_dir() / "data" / "sample";
  REQUIRE(test::run_command(bin("mvgsr-import") + " -q " + sample.string() + " -o " +
                            (dir / "clean").string()) == 0);
  const RunDir clean(dir / "clean");
  const auto scene = tools::load_scene(clean).value();
  CHECK(scene.views.size() == 32);
  CHECK(scene.indices(Split::kTest).size() == 4);
  CHECK(scene.points.size() > 1000);
  CHECK(scene.views[3].has_object_mask);
  // GT maps rendered at import agree with the sparse points: every point lies on the GT surface and
  // mvgsr-synth kept only points seen in >= 2 views, so >= 2 GT depth maps must match its depth.
  std::vector<NpyArray> depths;
  for (const auto& v : scene.views) {
    auto maps = read_npz(clean.scene().gt_maps(v.name)).value();
    REQUIRE(maps.at("depth").shape == std::vector<std::size_t>{192, 256});
    REQUIRE(maps.at("normal").shape == std::vector<std::size_t>{192, 256, 3});
    depths.push_back(std::move(maps.at("depth")));
  }
  std::size_t seen_twice = 0;
  for (const auto& p : scene.points) {
    int seen = 0;
    for (std::size_t i = 0; i < scene.views.size(); ++i) {
      const Vec3 uvz = scene.views[i].camera.project(p.position);
      if (uvz.z() <= 0 || uvz.x() < 0 || uvz.y() < 0 || uvz.x() >= 256 || uvz.y() >= 192) continue;
      const auto idx = static_cast<std::size_t>(uvz.y()) * 256 + static_cast<std::size_t>(uvz.x());
      seen += std::abs(depths[i].data[idx] - uvz.z()) < 0.01 * uvz.z();
    }
    seen_twice += seen >= 2;
  }
  MESSAGE(seen_twice << " of " << scene.points.size()
                     << " sparse points match the GT depth in >= 2 views");
  CHECK(static_cast<double>(seen_twice) / static_cast<double>(scene.points.size()) > 0.97);
  REQUIRE(test::run_command(bin("mvgsr-robustify") + " -q " + (dir / "clean").string() + " -o " +
                            (dir / "robust").string() + " --rate 0.5 --seed 1") == 0);
  const auto manifest = read_manifest(RunDir(dir / "robust"), "scene").value();
  CHECK(manifest.summary["affected_views"].get<int>() == 14);
  CHECK(manifest.summary["object_coverage"].get<double>() > 0.02);
}

TEST_CASE("tools/synth: an existing -o is replaced only when empty or an earlier synth dataset") {
  // Any folder given as -o was replaced whole, its contents deleted.
  test::ScratchDir dir("synth_output");
  const std::string err = (dir / "err.txt").string();
  const auto synth = [&](const fs::path& out) {
    return test::run_command(bin("mvgsr-synth") +
                             " -q --views 2 --width 16 --height 16 --sparse-points 50 -j 1 -o " +
                             out.string() + " 2> " + err);
  };
  const auto stderr_text = [&] { return read_file_text(err).value_or(""); };
  // A folder of something else: refused, named, untouched.
  const fs::path other = dir / "precious";
  REQUIRE(write_file_atomic(other / "keep.txt", std::string("data")));
  CHECK(synth(other) == 1);
  CHECK(stderr_text().find(other.string() + ": the folder is not empty and not an mvgsr-synth") !=
        std::string::npos);
  CHECK(read_file_text(other / "keep.txt").value_or("") == "data");
  CHECK_FALSE(fs::exists(other / "synth.json"));
  // A regular file: refused, named, untouched.
  const fs::path file = dir / "file.txt";
  REQUIRE(write_file_atomic(file, std::string("text")));
  CHECK(synth(file) == 1);
  CHECK(stderr_text().find(file.string() + ": exists and is not a folder") != std::string::npos);
  CHECK(read_file_text(file).value_or("") == "text");
  // An empty folder, and then the dataset written there: replaced.
  const fs::path empty = dir / "empty";
  fs::create_directories(empty);
  REQUIRE(synth(empty) == 0);
  CHECK(fs::exists(empty / "synth.json"));
  REQUIRE(write_file_atomic(empty / "stale.txt", std::string("old")));
  REQUIRE(synth(empty) == 0);
  CHECK(fs::exists(empty / "synth.json"));
  CHECK_FALSE(fs::exists(empty / "stale.txt"));
  for (const auto& e : fs::directory_iterator(dir.path()))
    CHECK_MESSAGE(e.path().filename().string().find(".tmp-") == std::string::npos, e.path());
}
