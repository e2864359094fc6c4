// The bad-input table: each row runs the real binary on a broken input and checks exit code 1, an
// error that names the file and the problem, and that no output was left behind.
#include <doctest/doctest.h>

#include <fstream>
#include <sstream>

#include "fixtures.h"
#include "mvgsr/core/fs.h"
#include "mvgsr/io/gaussian_ply.h"

using namespace mvgsr;

namespace {

struct Outcome {
  int rc;
  std::string err;
};

Outcome run_tool(const std::string& args, const test::ScratchDir& dir) {
  const auto log = dir / "stderr.txt";
  const int rc = test::run_command(args + " > /dev/null 2> " + log.string());
  return {rc, read_file_text(log).value_or("")};
}

std::string bin(const char* tool) {
  return (test::bin_dir() / tool).string();
}

void expect_clean_failure(const Outcome& o, const fs::path& output,
                          std::initializer_list<const char*> needles) {
  INFO("stderr: " << o.err);
  CHECK(o.rc == 1);
  for (const char* n : needles)
    CHECK_MESSAGE(o.err.find(n) != std::string::npos, "missing '" << n << "'");
  CHECK_FALSE(fs::exists(output));
}

void replace_in_file(const fs::path& p, const std::string& from, const std::string& to) {
  std::string s = read_file_text(p).value();
  const auto pos = s.find(from);
  REQUIRE(pos != std::string::npos);
  s.replace(pos, from.size(), to);
  REQUIRE(write_file_atomic(p, s));
}

}  // namespace

TEST_CASE("tools/bad-input: missing input file") {
  test::ScratchDir dir("bad_missing");
  test::make_neus_dataset(dir / "data");
  fs::remove(dir / "data" / "cameras_sphere.npz");
  // Without the npz the folder is not recognisable; forcing the format names the missing file.
  const auto o = run_tool(bin("mvgsr-import") + " --format neus " + (dir / "data").string() +
                              " -o " + (dir / "run").string(),
                          dir);
  expect_clean_failure(o, dir / "run", {"cameras_sphere.npz", "does not exist"});
}

TEST_CASE("tools/bad-input: truncated images.bin") {
  test::ScratchDir dir("bad_trunc");
  test::make_colmap_dataset(dir / "data", 4, /*binary=*/true);
  const auto p = dir / "data" / "sparse" / "0" / "images.bin";
  auto bytes = read_file_bytes(p).value();
  bytes.resize(bytes.size() / 2);
  REQUIRE(write_file_atomic(p, bytes));
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  expect_clean_failure(o, dir / "run", {"images.bin", "truncated"});
}

TEST_CASE("tools/bad-input: wrong PLY property order") {
  test::ScratchDir dir("bad_ply");
  GaussianSet g;
  g.sh_degree = 0;
  g.resize(2);
  REQUIRE(write_gaussian_ply(dir / "in.ply", g));
  // Swap two property lines of the header: same size, different order.
  replace_in_file(dir / "in.ply", "property float opacity\nproperty float scale_0\n",
                  "property float scale_0\nproperty float opacity\n");
  const auto o = run_tool(bin("mvgsr-convert") + " --strict-order " + (dir / "in.ply").string() +
                              " " + (dir / "out.splat").string(),
                          dir);
  expect_clean_failure(o, dir / "out.splat", {"in.ply", "scale_0", "opacity"});
}

TEST_CASE("tools/bad-input: NaN pose") {
  test::ScratchDir dir("bad_nan");
  test::make_colmap_dataset(dir / "data", 4, /*binary=*/false);
  // The first image line after the header: "1 QW QX QY QZ TX TY TZ 1 000.png" -> NaN translation.
  const auto p = dir / "data" / "sparse" / "0" / "images.txt";
  std::string s = read_file_text(p).value();
  const auto line = s.find("\n1 ");
  REQUIRE(line != std::string::npos);
  const auto end = s.find('\n', line + 1);
  std::string fields = s.substr(line + 1, end - line - 1);
  std::istringstream is(fields);
  std::vector<std::string> f;
  for (std::string t; is >> t;) f.push_back(t);
  REQUIRE(f.size() == 10);
  f[5] = "nan";
  std::string joined;
  for (const auto& t : f) joined += (joined.empty() ? "" : " ") + t;
  s.replace(line + 1, end - line - 1, joined);
  REQUIRE(write_file_atomic(p, s));
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  expect_clean_failure(o, dir / "run", {"images.txt"});
  CHECK((o.err.find("NaN") != std::string::npos || o.err.find("finite") != std::string::npos));
}

TEST_CASE("tools/bad-input: image count differs from camera count") {
  test::ScratchDir dir("bad_count");
  test::make_neus_dataset(dir / "data", /*images=*/3, /*cameras=*/2);
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  expect_clean_failure(o, dir / "run", {"cameras_sphere.npz", "2 cameras", "3 images"});
}

TEST_CASE("tools/bad-input: unreadable image") {
  test::ScratchDir dir("bad_image");
  test::make_colmap_dataset(dir / "data", 4);
  REQUIRE(write_file_atomic(dir / "data" / "images" / "002.png",
                            std::string_view("\x89PNG garbage, not an image")));
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  expect_clean_failure(o, dir / "run", {"002.png", "cannot decode"});
}

TEST_CASE("tools/bad-input: mask of the wrong size") {
  test::ScratchDir dir("bad_mask");
  test::make_neus_dataset(dir / "data", 3, 3);
  REQUIRE(write_mask(dir / "data" / "mask" / "001.png", ImageU8(16, 16, 1)));
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  expect_clean_failure(o, dir / "run", {"001.png", "16x16", "32x24"});
}

TEST_CASE("tools/bad-input: a masks folder given explicitly that is missing or not a folder") {
  // --ignore-masks imported without any masks, silently.
  test::ScratchDir dir("bad_masks_dir");
  test::make_colmap_dataset(dir / "data", 4);
  const std::string import =
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string();
  for (const char* flag : {"--ignore-masks", "--object-masks"}) {
    INFO(flag);
    const auto missing = dir / "no_such_masks";
    expect_clean_failure(run_tool(import + " " + flag + " " + missing.string(), dir), dir / "run",
                         {missing.string().c_str(), flag, "does not exist"});
    const auto file = dir / "data" / "images" / "000.png";
    expect_clean_failure(run_tool(import + " " + flag + " " + file.string(), dir), dir / "run",
                         {file.string().c_str(), flag, "not a folder"});
  }
}

TEST_CASE("tools/bad-input: unknown camera model") {
  test::ScratchDir dir("bad_model");
  test::make_colmap_dataset(dir / "data", 4);
  replace_in_file(dir / "data" / "sparse" / "0" / "cameras.txt", "PINHOLE", "FOV");
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  expect_clean_failure(o, dir / "run", {"cameras.txt", "FOV"});
}

TEST_CASE("tools/bad-input: a failed re-import keeps the previous scene intact") {
  test::ScratchDir dir("bad_keep");
  test::make_colmap_dataset(dir / "data", 4);
  REQUIRE(test::run_command(bin("mvgsr-import") + " -q " + (dir / "data").string() + " -o " +
                            (dir / "run").string()) == 0);
  const auto before = read_file_text(dir / "run" / "scene" / "scene.json").value();
  REQUIRE(write_file_atomic(dir / "data" / "images" / "003.png", std::string_view("broken")));
  const auto o = run_tool(
      bin("mvgsr-import") + " " + (dir / "data").string() + " -o " + (dir / "run").string(), dir);
  CHECK(o.rc == 1);
  CHECK(read_file_text(dir / "run" / "scene" / "scene.json").value() == before);
  for (const auto& e : fs::directory_iterator(dir / "run"))
    CHECK(e.path().filename().string().find(".tmp-") == std::string::npos);
}

TEST_CASE("tools/convert: the input's kind comes from its header, not from a text match") {
  test::ScratchDir dir("convert_kind");
  // A Gaussian PLY whose properties are spelt float32 (the PLY reader takes both spellings):
  // converted to .ply it stays Gaussians, not a vertex-only mesh.
  GaussianSet g;
  g.sh_degree = 0;
  g.resize(3);
  for (std::size_t i = 0; i < 3; ++i) g.means[3 * i] = static_cast<float>(i);
  REQUIRE(write_gaussian_ply(dir / "g.ply", g));
  std::string text = read_file_text(dir / "g.ply").value();
  for (std::size_t at; (at = text.find("property float ")) != std::string::npos;)
    text.replace(at, 15, "property float32 ");
  REQUIRE(write_file_atomic(dir / "g32.ply", text));
  const auto o = run_tool(
      bin("mvgsr-convert") + " " + (dir / "g32.ply").string() + " " + (dir / "out.ply").string(),
      dir);
  INFO(o.err);
  REQUIRE(o.rc == 0);
  const auto back = read_gaussian_ply(dir / "out.ply");
  REQUIRE_MESSAGE(back, back.error().what());
  CHECK(back->size() == 3);
  CHECK(back->means[6] == 2.0f);
  // A .glb mesh input goes to the mesh reader (it was read as a PLY: "not a PLY file").
  REQUIRE(test::run_command(bin("mvgsr-convert") + " " + (dir / "out.ply").string() + " " +
                            (dir / "points.glb").string() + " --kind mesh > /dev/null 2>&1") == 0);
  const auto m = run_tool(bin("mvgsr-convert") + " " + (dir / "points.glb").string() + " " +
                              (dir / "points.ply").string(),
                          dir);
  INFO(m.err);
  CHECK(m.rc == 0);
  CHECK(fs::exists(dir / "points.ply"));
}
