#include "mvgsr/tools/report.h"

#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>

#include "fixtures.h"
#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/core/random.h"
#include "mvgsr/core/run_dir.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/robustify.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {

tools::ToolContext quiet_ctx() {
  return {.tool = "mvgsr-report", .progress_style = ProgressOptions::Style::kSilent};
}

Json formats_json() {
  const auto j = read_json(test::source_dir() / "web" / "src" / "formats.json");
  REQUIRE(j.has_value());
  return *j;
}

GaussianSet random_model(std::size_t n, int degree, std::uint64_t seed) {
  Rng rng(seed);
  GaussianSet g;
  g.sh_degree = degree;
  g.resize(n);
  for (auto& v : g.means) v = static_cast<float>(rng.uniform(-1, 1));
  for (auto& v : g.log_scales) v = static_cast<float>(rng.uniform(-7, -1));
  for (auto& v : g.quats) v = static_cast<float>(rng.uniform(-1, 1));
  for (auto& v : g.opacity_logits) v = static_cast<float>(rng.uniform(-4, 4));
  for (auto& v : g.sh) v = static_cast<float>(rng.uniform(-0.3, 0.3));
  return g;
}

/// One triangle with normals and colours.
TriangleMesh triangle_mesh() {
  TriangleMesh m;
  m.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  m.normals = {{0, 0, 1}, {0, 0, 1}, {0, 0, 1}};
  m.colors = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  m.faces = {{0, 1, 2}};
  return m;
}

/// A fake built bundle: what the report needs of web/dist, nothing more.
fs::path fake_bundle(const fs::path& dir, const std::string& app = "window.fake = 1;\n") {
  REQUIRE(write_file_atomic(dir / "index.html",
                            "<!doctype html><html><head><title>x</title></head><body>\n" +
                                std::string(tools::kReportDataPlaceholder) +
                                "\n<script src=\"app.js\"></script>\n</body></html>\n"));
  REQUIRE(write_file_atomic(dir / "app.js", app));
  return dir;
}

/// A run with a scene (COLMAP import + distractor masks), a model, progress lines and metrics.
fs::path make_run(const test::ScratchDir& dir, const GaussianSet& model) {
  test::make_colmap_dataset(dir / "data", 8, false, 64, 48);
  tools::ImportOptions io;
  io.input = dir / "data";
  io.run_dir = dir / "clean";
  REQUIRE(tools::run_import(io, quiet_ctx()));
  REQUIRE(tools::run_robustify(
      {.input_run = dir / "clean", .output_run = dir / "run", .rate = 1.0, .seed = 3},
      quiet_ctx()));
  const RunDir run(dir / "run");
  // What the masks stage (mvgsr-mask) leaves: Mask_mv per training view and metrics.json.
  fs::create_directories(run.stage_dir("masks") / "mv");
  fs::copy_file(run.scene().mask(MaskKind::kDistractorGt, "000"),
                run.stage_dir("masks") / "mv" / "000.png");
  REQUIRE(write_json(run.stage_dir("masks") / "metrics.json", Json{{"mean_iou", 0.5}}));
  REQUIRE(write_gaussian_ply(run.stage_dir("train") / "point_cloud.ply", model));
  REQUIRE(write_manifest(run.stage_dir("train"),
                         Manifest{.stage = "train", .tool = "mvgsr-train", .elapsed_s = 1.5}));
  std::string lines;
  for (int i = 1; i <= 50; ++i)
    lines += "{\"stage\":\"train\",\"done\":" + std::to_string(10 * i) +
             ",\"iteration\":" + std::to_string(10 * i) + ",\"loss\":" + std::to_string(1.0 / i) +
             ",\"psnr\":" + std::to_string(10 + i * 0.3) +
             ",\"gaussians\":" + std::to_string(100 + i) + ",\"note\":\"</script>\"}\n";
  lines += "not json\n";
  REQUIRE(write_file_atomic(run.progress_jsonl(), lines));
  REQUIRE(write_json(run.stage_dir("eval") / "images.json",
                     Json{{"mean_psnr", 25.0}, {"mean_ssim", 0.9}, {"views", Json::array()}}));
  return run.root();
}

/// The JSON of the report's data element.
Json embedded_data(const std::string& html) {
  const std::string open =
      "<script type=\"application/json\" id=\"" + std::string(tools::kReportDataElementId) + "\">";
  const auto a = html.find(open);
  REQUIRE(a != std::string::npos);
  const auto b = html.find("</script>", a);
  REQUIRE(b != std::string::npos);
  const auto j = parse_json(html.substr(a + open.size(), b - a - open.size()), "report.html");
  REQUIRE(j.has_value());
  return *j;
}

std::vector<std::uint8_t> base64_decode(const std::string& s) {
  auto val = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    return c == '+' ? 62 : 63;
  };
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i + 4 <= s.size(); i += 4) {
    const std::uint32_t v = (val(s[i]) << 18) | (val(s[i + 1]) << 12) |
                            (s[i + 2] == '=' ? 0 : val(s[i + 2]) << 6) |
                            (s[i + 3] == '=' ? 0 : val(s[i + 3]));
    out.push_back(static_cast<std::uint8_t>(v >> 16));
    if (s[i + 2] != '=') out.push_back(static_cast<std::uint8_t>(v >> 8));
    if (s[i + 3] != '=') out.push_back(static_cast<std::uint8_t>(v));
  }
  return out;
}

}  // namespace

TEST_CASE("tools/report: web/src/formats.json agrees with the C++ format constants") {
  const Json f = formats_json();
  // Run directory.
  CHECK(f["run_dir"]["layout_version"].get<int>() == kRunDirLayoutVersion);
  const RunDir run("");
  const SceneLayout scene = run.scene();
  CHECK(f["run_dir"]["scene_json"] == scene.scene_json().generic_string());
  CHECK(f["run_dir"]["progress_jsonl"] == run.progress_jsonl().generic_string());
  CHECK(f["run_dir"]["manifest"] == manifest_in("").generic_string());
  CHECK(f["run_dir"]["images_dir"] == scene.images_dir().generic_string());
  CHECK(f["run_dir"]["mask_dirs"]["distractor_gt"] ==
        scene.masks_dir(MaskKind::kDistractorGt).generic_string());
  CHECK(f["run_dir"]["mask_dirs"]["ignore"] ==
        scene.masks_dir(MaskKind::kIgnoreUser).generic_string());
  CHECK(f["run_dir"]["mask_dirs"]["object"] == scene.masks_dir(MaskKind::kObject).generic_string());
  std::vector<std::string> gallery;
  for (const auto& m : f["run_dir"]["gallery_masks"])
    gallery.push_back(m["dir"].get<std::string>());
  CHECK(gallery == tools::report_mask_dirs());
  CHECK(f["run_dir"]["extra_metrics"].get<std::vector<std::string>>() ==
        tools::report_extra_metrics());
  CHECK(f["run_dir"]["model"] == (run.stage_dir("train") / "point_cloud.ply").generic_string());
  CHECK(f["run_dir"]["report_html"] == (run.stage_dir("report") / "report.html").generic_string());
  // Standard 3DGS PLY property names for every SH degree.
  const Json& ply = f["gaussian_ply"];
  CHECK(ply["max_sh_degree"].get<int>() == 3);
  for (int degree = 0; degree <= 3; ++degree) {
    std::vector<std::string> names = ply["head"].get<std::vector<std::string>>();
    for (int i = 0; i < 3 * (sh_coeff_count(degree) - 1); ++i)
      names.push_back(ply["rest_prefix"].get<std::string>() + std::to_string(i));
    for (const auto& t : ply["tail"]) names.push_back(t.get<std::string>());
    CHECK(names == gaussian_ply_property_names(degree));
  }
  CHECK(ply["sh_c0"].get<float>() == kShC0);
  // .splat.
  CHECK(f["splat"]["record_bytes"].get<std::size_t>() == kSplatRecordBytes);
  CHECK(f["splat"]["rotation_offset"].get<std::size_t>() + 4 == kSplatRecordBytes);
  // The rasterizer rules the page reimplements.
  const Json& r = f["rasterizer"];
  CHECK(r["dilation"].get<float>() == splat::kDilation);
  CHECK(r["max_alpha"].get<float>() == splat::kMaxAlpha);
  CHECK(r["min_alpha"].get<float>() == splat::kMinAlpha);
  CHECK(r["min_transmittance"].get<float>() == splat::kMinTransmittance);
  CHECK(r["near_plane"].get<float>() == splat::RenderOptions{}.near_plane);
  // Report and compact model.
  CHECK(f["report"]["format"] == std::string(tools::kReportFormat));
  CHECK(f["report"]["version"].get<int>() == tools::kReportVersion);
  CHECK(f["report"]["data_element_id"] == std::string(tools::kReportDataElementId));
  CHECK(f["report"]["data_placeholder"] == std::string(tools::kReportDataPlaceholder));
  CHECK(f["report"]["app_script"] == std::string(tools::kReportAppScript));
  CHECK(f["compact"]["magic"] == std::string(tools::kCompactMagic));
  CHECK(f["compact"]["version"].get<std::uint32_t>() == tools::kCompactVersion);
  CHECK(f["compact"]["header_bytes"].get<std::size_t>() == tools::kCompactHeaderBytes);
  CHECK(f["compact"]["extension"] == std::string(tools::kCompactExtension));
  // The page template carries what the report replaces.
  const auto index = read_file_text(test::source_dir() / "web" / "index.html");
  REQUIRE(index.has_value());
  CHECK(index->find(tools::kReportDataPlaceholder) != std::string::npos);
  CHECK(index->find("<script src=\"app.js\"></script>") != std::string::npos);
}

TEST_CASE("tools/report: half floats round to nearest even like IEEE binary16") {
  using tools::float_to_half;
  using tools::half_to_float;
  CHECK(float_to_half(1.f) == 0x3c00);
  CHECK(float_to_half(-2.f) == 0xc000);
  CHECK(float_to_half(65504.f) == 0x7bff);
  CHECK(float_to_half(65519.f) == 0x7bff);
  CHECK(float_to_half(65520.f) == 0x7c00);  // rounds to infinity
  CHECK(float_to_half(std::ldexp(1.f, -24)) == 0x0001);
  CHECK(float_to_half(std::ldexp(1.f, -25)) == 0x0000);            // tie to even
  CHECK(float_to_half(std::ldexp(3.f, -26)) == 0x0001);            // 0.75 ulp rounds up
  CHECK(float_to_half(std::ldexp(1.f, -14)) == 0x0400);            // smallest normal
  CHECK(float_to_half(1.f + std::ldexp(1.f, -11)) == 0x3c00);      // tie to even (down)
  CHECK(float_to_half(1.f + 3 * std::ldexp(1.f, -11)) == 0x3c02);  // tie to even (up)
  CHECK(std::isnan(half_to_float(float_to_half(std::numeric_limits<float>::quiet_NaN()))));
  CHECK(std::isinf(half_to_float(float_to_half(1e9f))));
  Rng rng(1);
  for (int i = 0; i < 2000; ++i) {
    const auto v = static_cast<float>(rng.uniform(-100, 100));
    CHECK(std::abs(half_to_float(float_to_half(v)) - v) <= std::abs(v) * 0x1p-11f + 1e-7f);
  }
  for (std::uint32_t h = 0; h < 0x7c00; ++h)  // every finite half survives the round trip
    REQUIRE(float_to_half(half_to_float(static_cast<std::uint16_t>(h))) == h);
}

TEST_CASE("tools/report: base64 matches RFC 4648's test vectors") {
  const auto b64 = [](std::string_view s) {
    return tools::base64_encode(
        std::span(reinterpret_cast<const std::uint8_t*>(s.data()), s.size()));
  };
  CHECK(b64("") == "");
  CHECK(b64("f") == "Zg==");
  CHECK(b64("fo") == "Zm8=");
  CHECK(b64("foo") == "Zm9v");
  CHECK(b64("foob") == "Zm9vYg==");
  CHECK(b64("fooba") == "Zm9vYmE=");
  CHECK(b64("foobar") == "Zm9vYmFy");
}

TEST_CASE("tools/report: the compact model round-trips within its quantisation") {
  const GaussianSet g = random_model(501, 3, 7);
  const auto bytes = tools::encode_compact_gaussians(g, 3);
  REQUIRE(bytes.has_value());
  CHECK(bytes->size() == 16 + 4 * 45 + 501 * 12 + 3008 + 501 * 8 + 1004 + 3008 + 22548);
  const auto d = tools::decode_compact_gaussians(*bytes, "test");
  REQUIRE(d.has_value());
  REQUIRE(d->size() == g.size());
  CHECK(d->sh_degree == 3);
  CHECK(d->means == g.means);
  float step = 0;
  for (std::size_t j = 3; j < 48; ++j) {
    float m = 0;
    for (std::size_t i = 0; i < g.size(); ++i) m = std::max(m, std::abs(g.sh[i * 48 + j]));
    step = std::max(step, m / 127);
  }
  for (std::size_t i = 0; i < g.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      const float v = g.log_scales[3 * i + k];
      CHECK(std::abs(d->log_scales[3 * i + k] - v) <= std::abs(v) * 0x1p-11f);
    }
    const float* q = &g.quats[4 * i];
    const float qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int k = 0; k < 4; ++k) CHECK(std::abs(d->quats[4 * i + k] - q[k] / qn) <= 5e-4f);
    const auto sig = [](float x) { return 1.f / (1.f + std::exp(-x)); };
    CHECK(std::abs(sig(d->opacity_logits[i]) - sig(g.opacity_logits[i])) <= 5e-4f);
    for (int c = 0; c < 3; ++c) CHECK(std::abs(d->sh[i * 48 + c] - g.sh[i * 48 + c]) <= 2e-4f);
    for (std::size_t j = 3; j < 48; ++j)
      CHECK(std::abs(d->sh[i * 48 + j] - g.sh[i * 48 + j]) <= 0.5f * step + 1e-6f);
  }
  // A lower degree keeps the first bands only.
  const auto low = tools::encode_compact_gaussians(g, 1);
  REQUIRE(low.has_value());
  const auto dl = tools::decode_compact_gaussians(*low, "test");
  REQUIRE(dl.has_value());
  CHECK(dl->sh_degree == 1);
  CHECK(std::abs(dl->sh[5 * 12 + 11] - g.sh[5 * 48 + 11]) < 0.01f);
  CHECK_FALSE(tools::encode_compact_gaussians(random_model(3, 1, 1), 2).has_value());
  auto cut = *bytes;
  cut.pop_back();
  const auto bad = tools::decode_compact_gaussians(cut, "cut.mvgs");
  REQUIRE_FALSE(bad.has_value());
  CHECK(bad.error().code() == ErrorCode::kParse);
}

TEST_CASE("tools/report: writes one self-contained page with the run's data, atomically") {
  test::ScratchDir dir("report");
  const GaussianSet model = random_model(200, 3, 11);
  const fs::path root = make_run(dir, model);
  const fs::path bundle = fake_bundle(dir / "web");
  tools::ReportOptions o{.run_dir = root, .web_dirs = {dir / "missing", bundle}, .thumb_size = 32};
  o.max_progress_lines = 20;
  const auto s = tools::run_report(o, quiet_ctx());
  REQUIRE_MESSAGE(s.has_value(), s.error().what());
  CHECK(s->gaussians == 200);
  CHECK(s->sh_degree == 3);
  CHECK(s->views == 8);
  CHECK_FALSE(s->mesh);
  const auto html = read_file_text(root / "report" / "report.html");
  REQUIRE(html.has_value());
  CHECK(html->size() == s->bytes);
  CHECK(html->find("window.fake = 1;") != std::string::npos);         // app inlined
  CHECK(html->find("<script src=\"app.js\">") == std::string::npos);  // nothing left to load
  CHECK(html->find(tools::kReportDataPlaceholder) == std::string::npos);
  const Json data = embedded_data(*html);
  CHECK(data["format"] == "mvgsr-report");
  CHECK(data["layout_version"] == kRunDirLayoutVersion);
  const Json& files = data["files"];
  for (const char* p :
       {"scene/scene.json", "scene/manifest.json", "train/manifest.json", "eval/images.json",
        "progress.jsonl", "scene/images/000.png", "scene/masks/distractor_gt/000.png",
        "masks/mv/000.png", "masks/metrics.json"})
    CHECK_MESSAGE(files.contains(p), p);
  CHECK_FALSE(files.contains("report/manifest.json"));
  // progress.jsonl: thinned to about the limit, first/last kept, the bad line dropped, and its
  // "</script>" did not end the data element early (the JSON parsed above).
  const std::string progress = files["progress.jsonl"]["text"];
  const auto n_lines = std::count(progress.begin(), progress.end(), '\n');
  CHECK(n_lines >= 10);
  CHECK(n_lines <= 22);
  CHECK(progress.find("\"done\":10,") != std::string::npos);
  CHECK(progress.find("\"done\":500,") != std::string::npos);
  // The embedded model decodes to the run's model.
  const std::string key = data["model_path"];
  CHECK(key == "train/point_cloud.mvgs");
  const auto compact = base64_decode(files[key]["base64"].get<std::string>());
  const auto decoded = tools::decode_compact_gaussians(compact, key);
  REQUIRE(decoded.has_value());
  CHECK(decoded->means == model.means);
  // Thumbnails were shrunk to 32 px.
  const auto jpg = base64_decode(files["scene/images/000.png"]["base64"].get<std::string>());
  CHECK(jpg.size() > 100);
  CHECK(jpg[0] == 0xff);
  CHECK(jpg[1] == 0xd8);
  // Manifest last, no staging leftovers.
  const auto m = read_manifest(RunDir(root), "report");
  REQUIRE(m.has_value());
  CHECK(m->tool == "mvgsr-report");
  CHECK(m->outputs == std::vector<std::string>{"report/report.html"});
  for (const auto& e : fs::directory_iterator(root))
    CHECK_MESSAGE(e.path().filename().string().find(".tmp-") == std::string::npos, e.path());
  // A mesh given explicitly is embedded as it is.
  REQUIRE(write_mesh_glb(dir / "m.glb", triangle_mesh()));
  o.mesh = dir / "m.glb";
  o.sh_degree = 0;
  const auto s2 = tools::run_report(o, quiet_ctx());
  REQUIRE(s2.has_value());
  CHECK(s2->mesh);
  CHECK(s2->sh_degree == 0);
  const Json data2 = embedded_data(*read_file_text(root / "report" / "report.html"));
  CHECK(base64_decode(data2["files"]["mesh/mesh.glb"]["base64"]) ==
        read_file_bytes(dir / "m.glb").value());
}

TEST_CASE("tools/report: a mesh that is not a valid glb is an error naming it, nothing written") {
  // It was embedded as it was: the page then had a mesh the viewer could not load.
  test::ScratchDir dir("report-bad-mesh");
  const fs::path root = make_run(dir, random_model(10, 0, 2));
  tools::ReportOptions o{.run_dir = root, .web_dirs = {fake_bundle(dir / "web")}};
  const auto expect_error = [&](const fs::path& mesh, const char* problem) {
    o.mesh = mesh;
    const auto r = tools::run_report(o, quiet_ctx());
    REQUIRE_FALSE(r.has_value());
    const std::string what = r.error().what();
    INFO(what);
    CHECK(what.find(mesh.string()) != std::string::npos);
    CHECK(what.find(problem) != std::string::npos);
    CHECK_FALSE(fs::exists(root / "report"));
  };
  REQUIRE(write_file_atomic(dir / "garbage.glb", std::string("not a glb at all")));
  expect_error(dir / "garbage.glb", "not a valid glb");
  REQUIRE(write_mesh_ply(dir / "mesh.ply", triangle_mesh()));
  expect_error(dir / "mesh.ply", ".glb");
  // The default, <run>/mesh/mesh.glb, is checked the same way.
  REQUIRE(write_file_atomic(root / "mesh" / "mesh.glb", std::string("glTF truncated")));
  expect_error({}, "mesh.glb: not a valid glb");
  REQUIRE(write_mesh_glb(root / "mesh" / "mesh.glb", triangle_mesh()));
  o.mesh.clear();
  const auto ok = tools::run_report(o, quiet_ctx());
  REQUIRE_MESSAGE(ok.has_value(), ok.error().what());
  CHECK(ok->mesh);
}

TEST_CASE("tools/report: a missing or unusable web bundle is a clear error and writes nothing") {
  test::ScratchDir dir("report-bad");
  const fs::path root = make_run(dir, random_model(10, 0, 2));
  tools::ReportOptions o{.run_dir = root, .web_dirs = {dir / "nowhere"}};
  const auto r = tools::run_report(o, quiet_ctx());
  REQUIRE_FALSE(r.has_value());
  CHECK(r.error().code() == ErrorCode::kNotFound);
  const std::string what = r.error().what();
  CHECK(what.find((dir / "nowhere").string()) != std::string::npos);
  CHECK(what.find("web/scripts/build.sh") != std::string::npos);
  CHECK_FALSE(fs::exists(root / "report"));
  // An app script that would end its <script> element early.
  o.web_dirs = {fake_bundle(dir / "web", "var s = '</SCRIPT>';")};
  const auto r2 = tools::run_report(o, quiet_ctx());
  REQUIRE_FALSE(r2.has_value());
  CHECK(r2.error().code() == ErrorCode::kParse);
  CHECK_FALSE(fs::exists(root / "report"));
  // A run without a scene.
  o.web_dirs = {fake_bundle(dir / "web2")};
  o.run_dir = dir / "empty";
  const auto r3 = tools::run_report(o, quiet_ctx());
  REQUIRE_FALSE(r3.has_value());
  CHECK(r3.error().code() == ErrorCode::kNotFound);
}
