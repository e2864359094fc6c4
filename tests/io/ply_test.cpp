#include "mvgsr/io/ply.h"

#include <doctest/doctest.h>
#include <fmt/core.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <random>
#include <sstream>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/gaussian_ply.h"
#include "test_util.h"

using namespace mvgsr;

namespace {

GaussianSet random_gaussians(std::size_t n, int degree, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-2.0f, 2.0f);
  GaussianSet g;
  g.sh_degree = degree;
  g.resize(n);
  for (auto* v : {&g.means, &g.log_scales, &g.quats, &g.opacity_logits, &g.sh})
    for (float& x : *v) x = u(rng);
  for (float& s : g.log_scales) s = s * 2.0f - 3.0f;  // scales exp(-7..1)
  return g;
}

/// The value a standard 3DGS property has for Gaussian i, derived here from the documented layouts
/// (f_rest channel-major in the file, sh[(i*K + k)*3 + c] in memory), independently of the writer.
float standard_value(const GaussianSet& g, std::size_t i, const std::string& name) {
  const auto k = static_cast<std::size_t>(g.coeffs());
  auto idx = [&](const char* prefix) {
    return static_cast<std::size_t>(std::stoi(name.substr(std::strlen(prefix))));
  };
  if (name == "x" || name == "y" || name == "z")
    return g.means[3 * i + static_cast<std::size_t>(name[0] - 'x')];
  if (name == "nx" || name == "ny" || name == "nz") return 0.0f;
  if (name.rfind("f_dc_", 0) == 0) return g.sh[i * k * 3 + idx("f_dc_")];
  if (name.rfind("f_rest_", 0) == 0) {
    const std::size_t r = idx("f_rest_");
    const std::size_t c = r / (k - 1), coeff = r % (k - 1) + 1;
    return g.sh[(i * k + coeff) * 3 + c];
  }
  if (name == "opacity") return g.opacity_logits[i];
  if (name.rfind("scale_", 0) == 0) return g.log_scales[3 * i + idx("scale_")];
  if (name.rfind("rot_", 0) == 0) return g.quats[4 * i + idx("rot_")];
  return 42.0f;  // an unknown extra property
}

std::vector<std::string> standard_names(int degree) {
  std::vector<std::string> n = {"x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2"};
  for (int r = 0; r < 3 * ((degree + 1) * (degree + 1) - 1); ++r)
    n.push_back("f_rest_" + std::to_string(r));
  n.emplace_back("opacity");
  for (const char* s : {"scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"})
    n.emplace_back(s);
  return n;
}

template <typename T>
void put(std::string& out, T v, bool big_endian) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if (big_endian != (std::endian::native == std::endian::big)) std::reverse(b, b + sizeof(T));
  out.append(b, sizeof(T));
}

/// A hand-made vertex-only PLY with the given property names and types ("float", "double",
/// "uchar"), values from `standard_value`.
std::string custom_ply(const GaussianSet& g, const std::vector<std::string>& names,
                       const std::string& format = "binary_little_endian",
                       const std::function<std::string(const std::string&)>& type_of = nullptr) {
  std::string out = "ply\nformat " + format + " 1.0\ncomment hand-made\nelement vertex " +
                    std::to_string(g.size()) + "\n";
  auto type = [&](const std::string& n) { return type_of ? type_of(n) : std::string("float"); };
  for (const auto& n : names) out += "property " + type(n) + " " + n + "\n";
  out += "end_header\n";
  const bool be = format == "binary_big_endian";
  for (std::size_t i = 0; i < g.size(); ++i) {
    for (const auto& n : names) {
      const float v = standard_value(g, i, n);
      const std::string t = type(n);
      if (format == "ascii") {
        char buf[64];
        std::snprintf(buf, sizeof(buf), "%.9g ", static_cast<double>(v));
        out += buf;
      } else if (t == "double") {
        put(out, static_cast<double>(v), be);
      } else if (t == "uchar") {
        put(out, static_cast<std::uint8_t>(7), be);
      } else {
        put(out, v, be);
      }
    }
    if (format == "ascii") out += "\n";
  }
  return out;
}

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary);
  f.write(s.data(), static_cast<std::streamsize>(s.size()));
}

std::string read_all(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

bool have_numpy() {
  return test::run_command("/usr/bin/python3 -c 'import numpy' >/dev/null 2>&1") == 0;
}

}  // namespace

TEST_CASE("io/ply: Gaussian PLY round trip is bit-exact for SH degrees 0..3") {
  test::ScratchDir dir("gply");
  for (int degree = 0; degree <= 3; ++degree) {
    CAPTURE(degree);
    const GaussianSet g = random_gaussians(37, degree, 100 + static_cast<unsigned>(degree));
    const auto path = dir.path() / fmt::format("g{}.ply", degree);
    REQUIRE(write_gaussian_ply(path, g));
    const auto r = read_gaussian_ply(path, {.strict_order = true});
    REQUIRE_MESSAGE(r, r.error().what());
    CHECK(r->sh_degree == degree);
    CHECK(*r == g);
    const std::size_t k = static_cast<std::size_t>(sh_coeff_count(degree));
    const std::string bytes = read_all(path);
    const std::size_t header_end = bytes.find("end_header\n") + 11;
    CHECK(bytes.size() == header_end + g.size() * 4 * (14 + 3 * k));
  }
  // An empty set is a valid file too.
  GaussianSet empty;
  empty.sh_degree = 3;
  REQUIRE(write_gaussian_ply(dir / "empty.ply", empty));
  const auto r = read_gaussian_ply(dir / "empty.ply");
  REQUIRE(r);
  CHECK(r->size() == 0);
  CHECK(r->sh_degree == 3);
}

TEST_CASE("io/ply: Gaussian PLY header matches the reference 3DGS/plyfile header byte for byte") {
  test::ScratchDir dir("gply-header");
  const GaussianSet g = random_gaussians(5, 3, 7);
  const auto path = dir / "point_cloud.ply";
  REQUIRE(write_gaussian_ply(path, g));
  // Written out by hand: 62 float properties, f_rest_0..44.
  std::string expected =
      "ply\n"
      "format binary_little_endian 1.0\n"
      "element vertex 5\n"
      "property float x\n"
      "property float y\n"
      "property float z\n"
      "property float nx\n"
      "property float ny\n"
      "property float nz\n"
      "property float f_dc_0\n"
      "property float f_dc_1\n"
      "property float f_dc_2\n";
  for (int r = 0; r < 45; ++r) expected += "property float f_rest_" + std::to_string(r) + "\n";
  expected +=
      "property float opacity\n"
      "property float scale_0\n"
      "property float scale_1\n"
      "property float scale_2\n"
      "property float rot_0\n"
      "property float rot_1\n"
      "property float rot_2\n"
      "property float rot_3\n"
      "end_header\n";
  const std::string bytes = read_all(path);
  REQUIRE(bytes.size() == expected.size() + 5 * 62 * 4);
  CHECK(bytes.substr(0, expected.size()) == expected);
  // Raw row values: property j of vertex i sits at header + (62 i + j) * 4, little endian.
  auto raw = [&](std::size_t i, std::size_t j) {
    float v;
    std::memcpy(&v, bytes.data() + expected.size() + (62 * i + j) * 4, 4);
    return v;
  };
  const auto names = standard_names(3);
  REQUIRE(names.size() == 62);
  for (std::size_t i = 0; i < g.size(); ++i)
    for (std::size_t j = 0; j < names.size(); ++j) {
      CAPTURE(names[j]);
      CHECK(raw(i, j) == standard_value(g, i, names[j]));
    }
  // f_rest is channel-major: f_rest_15 is the first rest coefficient (k = 1) of green.
  CHECK(raw(2, 9 + 15) == g.sh[(2 * 16 + 1) * 3 + 1]);
  CHECK(raw(2, 9 + 44) == g.sh[(2 * 16 + 15) * 3 + 2]);
}

TEST_CASE("io/ply: an independent numpy reader sees the same values") {
  if (!test::have_command("/usr/bin/python3") || !have_numpy()) {
    MESSAGE("skipped: /usr/bin/python3 with numpy not available");
    return;
  }
  test::ScratchDir dir("gply-numpy");
  const GaussianSet g = random_gaussians(11, 3, 21);
  const auto path = dir / "g.ply";
  REQUIRE(write_gaussian_ply(path, g));
  const auto script = dir / "read.py";
  write_text(script, R"(import sys
import numpy as np
data = open(sys.argv[1], 'rb').read()
end = data.index(b'end_header\n') + len(b'end_header\n')
lines = data[:end].decode('ascii').split('\n')
assert lines[0] == 'ply' and lines[1] == 'format binary_little_endian 1.0'
count = int([l for l in lines if l.startswith('element vertex')][0].split()[2])
names = [l.split()[2] for l in lines if l.startswith('property')]
assert all(l.split()[1] == 'float' for l in lines if l.startswith('property'))
v = np.frombuffer(data, dtype=np.dtype([(n, '<f4') for n in names]), count=count, offset=end)
assert len(data) == end + count * len(names) * 4
i = 3
with open(sys.argv[2], 'w') as out:
    for n in ['x', 'z', 'f_dc_1', 'f_rest_0', 'f_rest_15', 'f_rest_44', 'opacity', 'scale_2', 'rot_0', 'rot_3']:
        out.write('%s %.9g\n' % (n, float(v[n][i])))
    out.write('count %d\n' % count)
)");
  const auto out = dir / "values.txt";
  REQUIRE(test::run_command("/usr/bin/python3 " + script.string() + " " + path.string() + " " +
                            out.string()) == 0);
  std::istringstream in(read_all(out));
  std::string name;
  double value = 0;
  int checked = 0;
  while (in >> name >> value) {
    CAPTURE(name);
    if (name == "count") {
      CHECK(value == 11);
      continue;
    }
    CHECK(static_cast<float>(value) == standard_value(g, 3, name));  // %.9g round-trips a float
    ++checked;
  }
  CHECK(checked == 10);
  if (test::run_command("/usr/bin/python3 -c 'import plyfile' >/dev/null 2>&1") == 0) {
    const auto script2 = dir / "plyfile_read.py";
    write_text(script2,
               "import sys, plyfile\nv = plyfile.PlyData.read(sys.argv[1])['vertex']\n"
               "print('%.9g' % v['f_rest_44'][3])\n");
    REQUIRE(test::run_command("/usr/bin/python3 " + script2.string() + " " + path.string() + " > " +
                              out.string()) == 0);
    CHECK(static_cast<float>(std::stod(read_all(out))) == standard_value(g, 3, "f_rest_44"));
  } else {
    MESSAGE("plyfile not installed: only the numpy reader was used");
  }
}

TEST_CASE("io/ply: reordered properties are accepted by default and refused in strict mode") {
  test::ScratchDir dir("gply-order");
  const GaussianSet g = random_gaussians(9, 1, 3);
  auto names = standard_names(1);
  // Move f_rest_3 to index 7, where f_dc_1 belongs.
  names.erase(std::find(names.begin(), names.end(), "f_rest_3"));
  names.insert(names.begin() + 7, "f_rest_3");
  const auto path = dir / "reordered.ply";
  write_text(path, custom_ply(g, names));
  const auto loose = read_gaussian_ply(path);
  REQUIRE_MESSAGE(loose, loose.error().what());
  CHECK(*loose == g);
  const auto strict = read_gaussian_ply(path, {.strict_order = true});
  REQUIRE_FALSE(strict);
  CHECK(strict.error().code() == ErrorCode::kParse);
  CHECK(strict.error().what().find("property 7 is f_rest_3, expected f_dc_1") != std::string::npos);
  CHECK(strict.error().what().find(path.string()) != std::string::npos);

  // A fully shuffled order (as some exporters write) with extra unknown properties, one of them
  // not even float, interleaved: still the same Gaussians.
  auto shuffled = standard_names(1);
  std::mt19937 rng(5);
  std::shuffle(shuffled.begin(), shuffled.end(), rng);
  shuffled.insert(shuffled.begin() + 4, "filter_3D");
  shuffled.insert(shuffled.begin() + 11, "red");
  write_text(dir / "shuffled.ply",
             custom_ply(g, shuffled, "binary_little_endian",
                        [](const std::string& n) { return n == "red" ? "uchar" : "float"; }));
  const auto r = read_gaussian_ply(dir / "shuffled.ply");
  REQUIRE_MESSAGE(r, r.error().what());
  CHECK(*r == g);

  // Standard order with unknown extras is fine in strict mode; missing normals are not.
  auto extra = standard_names(1);
  extra.insert(extra.begin() + 3, "filter_3D");
  write_text(dir / "extra.ply", custom_ply(g, extra));
  const auto re = read_gaussian_ply(dir / "extra.ply", {.strict_order = true});
  REQUIRE_MESSAGE(re, re.error().what());
  CHECK(*re == g);
  auto no_normals = standard_names(1);
  no_normals.erase(no_normals.begin() + 3, no_normals.begin() + 6);
  write_text(dir / "nonormals.ply", custom_ply(g, no_normals));
  const auto rn = read_gaussian_ply(dir / "nonormals.ply");
  REQUIRE_MESSAGE(rn, rn.error().what());
  CHECK(*rn == g);
  const auto rns = read_gaussian_ply(dir / "nonormals.ply", {.strict_order = true});
  REQUIRE_FALSE(rns);
  CHECK(rns.error().what().find("property 3 is f_dc_0, expected nx") != std::string::npos);
}

TEST_CASE("io/ply: Gaussian PLY in ascii or big endian or double precision reads the same") {
  test::ScratchDir dir("gply-variants");
  const GaussianSet g = random_gaussians(6, 2, 17);
  const auto names = standard_names(2);
  write_text(dir / "ascii.ply", custom_ply(g, names, "ascii"));
  write_text(dir / "be.ply", custom_ply(g, names, "binary_big_endian"));
  write_text(dir / "double.ply",
             custom_ply(g, names, "binary_little_endian",
                        [](const std::string& n) { return n[0] == 'f' ? "double" : "float"; }));
  for (const char* f : {"ascii.ply", "be.ply", "double.ply"}) {
    CAPTURE(f);
    const auto r = read_gaussian_ply(dir / f, {.strict_order = true});
    REQUIRE_MESSAGE(r, r.error().what());
    CHECK(*r == g);
  }
}

TEST_CASE("io/ply: malformed Gaussian PLY files fail with a message naming the problem") {
  test::ScratchDir dir("gply-bad");
  const GaussianSet g = random_gaussians(4, 1, 9);
  auto expect_error = [&](const std::string& file, const std::string& content,
                          const std::string& needle) {
    CAPTURE(file);
    write_text(dir / file, content);
    const auto r = read_gaussian_ply(dir / file);
    REQUIRE_FALSE(r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK_MESSAGE(r.error().what().find(needle) != std::string::npos, r.error().what());
    CHECK(r.error().what().find((dir / file).string()) != std::string::npos);
  };
  auto names = standard_names(1);
  {
    auto n = names;
    n.erase(std::find(n.begin(), n.end(), "opacity"));
    expect_error("no_opacity.ply", custom_ply(g, n), "missing property 'opacity'");
  }
  {
    auto n = names;
    n.push_back("f_rest_9");  // 10 f_rest fields
    expect_error("rest10.ply", custom_ply(g, n), "10 f_rest properties");
  }
  {
    auto n = names;
    *std::find(n.begin(), n.end(), "f_rest_8") = "f_rest_10";
    expect_error("gap.ply", custom_ply(g, n), "not contiguous");
  }
  {
    auto n = names;
    n.push_back("scale_1");
    expect_error("dup.ply", custom_ply(g, n), "'scale_1' appears twice");
  }
  expect_error("uchar.ply",
               custom_ply(g, names, "binary_little_endian",
                          [](const std::string& n) { return n == "opacity" ? "uchar" : "float"; }),
               "'opacity' has type uchar, expected float");
  {
    std::string full = custom_ply(g, names);
    full.resize(full.size() - 10);
    const std::size_t row = 4 * names.size();
    expect_error("truncated.ply", full,
                 "expected " + std::to_string(4 * row) + " bytes of vertex data (4 rows of " +
                     std::to_string(row) + " bytes), file has " + std::to_string(4 * row - 10));
  }
  {
    GaussianSet bad = g;
    bad.opacity_logits[2] = std::nanf("");
    REQUIRE(write_gaussian_ply(dir / "nan.ply", bad));
    const auto r = read_gaussian_ply(dir / "nan.ply");
    REQUIRE_FALSE(r);
    CHECK(r.error().what().find("vertex 2: opacity is nan") != std::string::npos);
  }
  expect_error(
      "mesh.ply",
      "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
      "no 'vertex' element");
  expect_error("not_ply.ply", "hello\nworld\n", "not a PLY file");
  expect_error("no_end.ply",
               "ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n",
               "no end_header");
  const auto missing = read_gaussian_ply(dir / "does_not_exist.ply");
  REQUIRE_FALSE(missing);
  CHECK(missing.error().code() == ErrorCode::kNotFound);
  GaussianSet inconsistent = g;
  inconsistent.quats.pop_back();
  const auto w = write_gaussian_ply(dir / "x.ply", inconsistent);
  REQUIRE_FALSE(w);
  CHECK(w.error().code() == ErrorCode::kInvalidArgument);
  CHECK_FALSE(fs::exists(dir / "x.ply"));
}

TEST_CASE("io/ply: generic reader decodes lists in both endiannesses and ascii") {
  // The same mesh-like content three ways: a vertex element with mixed types and a face element
  // with a uint-counted list.
  auto binary = [](bool be) {
    std::string s =
        std::string("ply\nformat ") + (be ? "binary_big_endian" : "binary_little_endian") +
        " 1.0\nelement vertex 2\nproperty short a\nproperty double b\nproperty uchar c\n"
        "element face 2\nproperty list uint int idx\nproperty float w\nend_header\n";
    put(s, std::int16_t{-300}, be), put(s, 1.25, be), put(s, std::uint8_t{200}, be);
    put(s, std::int16_t{7}, be), put(s, -0.5, be), put(s, std::uint8_t{0}, be);
    put(s, std::uint32_t{3}, be), put(s, 0, be), put(s, 1, be), put(s, -2, be), put(s, 0.75f, be);
    put(s, std::uint32_t{1}, be), put(s, 9, be), put(s, 2.5f, be);
    return s;
  };
  const std::string ascii =
      "ply\r\nformat ascii 1.0\r\ncomment windows line endings\r\nelement vertex 2\r\nproperty "
      "int16 a\r\n"
      "property float64 b\r\nproperty uint8 c\r\nelement face 2\r\nproperty list uchar int "
      "idx\r\nproperty float w\r\n"
      "end_header\r\n-300 1.25 200\r\n7 -0.5 0\r\n3 0 1 -2 0.75\r\n1 9 2.5\r\n";
  for (const std::string& content : {binary(false), binary(true), ascii}) {
    auto r = ply::PlyFile::parse(std::vector<std::uint8_t>(content.begin(), content.end()), "mem");
    REQUIRE_MESSAGE(r, r.error().what());
    const auto& h = r->header();
    REQUIRE(h.elements.size() == 2);
    CHECK(h.elements[1].properties[0].is_list);
    const std::size_t v = *r->find_element("vertex"), f = *r->find_element("face");
    CHECK(r->get<int>(v, 0, 0) == -300);
    CHECK(r->get<double>(v, 0, 1) == 1.25);
    CHECK(r->get<int>(v, 0, 2) == 200);
    CHECK(r->get<float>(v, 1, 1) == -0.5f);
    CHECK(r->column<int>(v, 0) == std::vector<int>{-300, 7});
    const auto l0 = r->list(f, 0, 0);
    CHECK(std::vector<double>(l0.begin(), l0.end()) == std::vector<double>{0, 1, -2});
    CHECK(r->list(f, 1, 0).size() == 1);
    CHECK(r->get<float>(f, 0, 1) == 0.75f);
    CHECK(r->get<float>(f, 1, 1) == 2.5f);
  }
  // Truncated list data and bad ascii values are reported with the element and row.
  std::string cut = binary(false);
  cut.resize(cut.size() - 6);
  auto rc = ply::PlyFile::parse(std::vector<std::uint8_t>(cut.begin(), cut.end()), "cut.ply");
  REQUIRE_FALSE(rc);
  CHECK(rc.error().what().find("cut.ply: truncated: face data ends in row 1") != std::string::npos);
  const std::string bad_ascii =
      "ply\nformat ascii 1.0\nelement vertex 1\nproperty uchar c\nend_header\n300\n";
  auto ra =
      ply::PlyFile::parse(std::vector<std::uint8_t>(bad_ascii.begin(), bad_ascii.end()), "a.ply");
  REQUIRE_FALSE(ra);
  CHECK(ra.error().what().find("cannot read '300' as uchar") != std::string::npos);
  // format_header writes what parse_header reads.
  ply::Header h;
  h.format = ply::Format::kAscii;
  h.comments = {"hi there"};
  h.elements.push_back({.name = "face",
                        .count = 3,
                        .properties = {{.name = "vertex_indices",
                                        .type = ply::Type::kInt32,
                                        .is_list = true,
                                        .count_type = ply::Type::kUInt8}}});
  const std::string text = ply::format_header(h);
  CHECK(text ==
        "ply\nformat ascii 1.0\ncomment hi there\nelement face 3\nproperty list uchar int "
        "vertex_indices\nend_header\n");
  const auto parsed = ply::parse_header(
      std::span(reinterpret_cast<const std::uint8_t*>(text.data()), text.size()), "h");
  REQUIRE(parsed);
  CHECK(parsed->data_offset == text.size());
  CHECK(parsed->header.comments == h.comments);
  CHECK(ply::format_header(parsed->header) == text);
}

TEST_CASE(
    "io/ply: .splat is 32 bytes per Gaussian sorted by importance and decodes within "
    "quantisation") {
  test::ScratchDir dir("splat");
  GaussianSet g = random_gaussians(64, 2, 33);
  g.quats[0] = g.quats[1] = g.quats[2] = g.quats[3] = 0.0f;  // degenerate rotation → identity
  g.opacity_logits[5] = 30.0f;                               // sigmoid == 1 exactly in float
  const auto path = dir / "g.splat";
  REQUIRE(write_splat(path, g));
  const std::string bytes = read_all(path);
  REQUIRE(bytes.size() == 32 * g.size());
  const auto r = read_splat(path);
  REQUIRE_MESSAGE(r, r.error().what());
  REQUIRE(r->size() == g.size());
  CHECK(r->sh_degree == 0);
  const auto k = static_cast<std::size_t>(g.coeffs());
  auto sigmoid = [](float x) { return 1.0f / (1.0f + std::exp(-x)); };
  auto importance = [&](std::size_t i) {
    return std::exp(g.log_scales[3 * i] + g.log_scales[3 * i + 1] + g.log_scales[3 * i + 2]) *
           sigmoid(g.opacity_logits[i]);
  };
  float last_importance = INFINITY;
  std::vector<bool> used(g.size(), false);
  for (std::size_t row = 0; row < r->size(); ++row) {
    // Positions are stored as float32, so they identify the Gaussian exactly.
    std::size_t i = g.size();
    for (std::size_t j = 0; j < g.size(); ++j)
      if (g.means[3 * j] == r->means[3 * row] && g.means[3 * j + 1] == r->means[3 * row + 1] &&
          g.means[3 * j + 2] == r->means[3 * row + 2])
        i = j;
    REQUIRE(i < g.size());
    CHECK_FALSE(used[i]);
    used[i] = true;
    CHECK(importance(i) <= last_importance * (1 + 1e-6f));
    last_importance = importance(i);
    for (int c = 0; c < 3; ++c)
      CHECK(r->log_scales[3 * row + c] == doctest::Approx(g.log_scales[3 * i + c]).epsilon(1e-5));
    for (std::size_t c = 0; c < 3; ++c) {
      const float want = std::clamp(0.5f + kShC0 * g.sh[i * k * 3 + c], 0.0f, 1.0f);
      CHECK(std::abs(0.5f + kShC0 * r->sh[3 * row + c] - want) <= 0.5f / 255 + 1e-5f);
    }
    CHECK(std::abs(sigmoid(r->opacity_logits[row]) - sigmoid(g.opacity_logits[i])) <=
          0.5f / 255 + 1e-5f);
    const float* q = &g.quats[4 * i];
    const float norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int c = 0; c < 4; ++c) {
      const float want = norm > 0 ? q[c] / norm : (c == 0 ? 1.0f : 0.0f);
      CHECK(std::abs(r->quats[4 * row + c] - want) <= 1.0f / 128 + 1e-6f);
    }
    // The quantised bytes follow antimatter15's convert.py exactly (clip, then truncate).
    const char* rec = bytes.data() + 32 * row;
    float scale0;
    std::memcpy(&scale0, rec + 12, 4);
    CHECK(scale0 == std::exp(g.log_scales[3 * i]));
    const auto byte = [&](int at) { return static_cast<int>(static_cast<unsigned char>(rec[at])); };
    CHECK(byte(24) ==
          static_cast<int>(std::clamp((0.5f + kShC0 * g.sh[i * k * 3]) * 255.0f, 0.0f, 255.0f)));
    CHECK(byte(27) ==
          static_cast<int>(std::clamp(sigmoid(g.opacity_logits[i]) * 255.0f, 0.0f, 255.0f)));
    if (i == 0) CHECK((byte(28) == 255 && byte(29) == 128 && byte(30) == 128 && byte(31) == 128));
    if (i == 5) CHECK(byte(27) == 255);
  }
  CHECK(std::all_of(used.begin(), used.end(), [](bool b) { return b; }));
  write_text(dir / "bad.splat", std::string(33, '\0'));
  const auto bad = read_splat(dir / "bad.splat");
  REQUIRE_FALSE(bad);
  CHECK(bad.error().what().find("not a multiple of 32") != std::string::npos);
  // A zero scale (log: −∞) or a NaN position in a record of another tool's file: refused, with
  // the record named, as the PLY reader does.
  const auto with_float = [&](const char* name, int record, int at, float v) {
    std::string bytes(64, '\0');
    for (int r = 0; r < 2; ++r) {
      const float one = 1.0f;
      for (int c = 0; c < 3; ++c) std::memcpy(&bytes[32 * r + 12 + 4 * c], &one, 4);
    }
    std::memcpy(&bytes[32 * record + at], &v, 4);
    write_text(dir / name, bytes);
    return read_splat(dir / name);
  };
  REQUIRE(with_float("ok.splat", 1, 0, 0.5f));
  const auto zero = with_float("zero.splat", 1, 16, 0.0f);
  REQUIRE_FALSE(zero);
  CHECK(zero.error().what().find("zero.splat: splat 1: scale y is 0") != std::string::npos);
  const auto nan = with_float("nan.splat", 0, 8, std::nanf(""));
  REQUIRE_FALSE(nan);
  CHECK(nan.error().what().find("nan.splat: splat 0: position z") != std::string::npos);
}

TEST_CASE("io/ply: corrupted and truncated files give errors and never crash") {
  // Every prefix of a valid file and random byte edits (fixed seed) must either parse or fail
  // cleanly; under the sanitizer build this also checks bounds.
  test::ScratchDir dir("gply-fuzz");
  const GaussianSet g = random_gaussians(3, 1, 77);
  const auto names = standard_names(1);
  std::vector<std::string> seeds = {
      custom_ply(g, names), custom_ply(g, names, "ascii"),
      "ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n" +
          std::string(24, '\0') + std::string("\x03\0\0\0\0\x01\0\0\0\x01\0\0\0", 13)};
  std::mt19937 rng(2024);
  int parsed = 0, failed = 0;
  for (const std::string& seed : seeds) {
    for (std::size_t len = 0; len < seed.size(); len += 3) {
      const std::string cut = seed.substr(0, len);
      auto r = ply::PlyFile::parse(std::vector<std::uint8_t>(cut.begin(), cut.end()), "cut");
      (r ? parsed : failed)++;
    }
    for (int t = 0; t < 300; ++t) {
      std::string m = seed;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits; ++e) {
        const std::size_t at = rng() % m.size();
        const char pool[] = "0123456789 \n-.eplyxfloatuintlistelement\xff";
        m[at] = (rng() % 2) ? pool[rng() % (sizeof(pool) - 1)] : static_cast<char>(rng() % 256);
      }
      auto r = decode_gaussian_ply(std::vector<std::uint8_t>(m.begin(), m.end()), "fuzz");
      auto p = ply::PlyFile::parse(std::vector<std::uint8_t>(m.begin(), m.end()), "fuzz");
      (r ? parsed : failed)++;
      if (p) {
        // Walk every value of every element to touch all decoded data.
        for (std::size_t e = 0; e < p->header().elements.size(); ++e)
          for (std::size_t row = 0; row < p->element(e).count; ++row)
            for (std::size_t q = 0; q < p->element(e).properties.size(); ++q)
              (void)(p->element(e).properties[q].is_list
                         ? p->list(e, row, q).size()
                         : static_cast<std::size_t>(p->get<double>(e, row, q) != 0));
      }
    }
  }
  CHECK(failed > 0);
  CHECK(parsed > 0);
}
