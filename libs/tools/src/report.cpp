#include "mvgsr/tools/report.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/progress.h"
#include "mvgsr/core/run_dir.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/mesh_io.h"

namespace mvgsr::tools {

Result<void> ReportOptions::validate() const {
  const auto bad = [](const std::string& m) { return fail(ErrorCode::kInvalidArgument, m); };
  if (run_dir.empty()) return bad("no run directory given");
  if (sh_degree < -1 || sh_degree > 3) return bad("--sh-degree must be -1..3");
  if (thumb_size < 16 || thumb_size > 4096) return bad("--thumb-size must be 16..4096");
  if (jpeg_quality < 1 || jpeg_quality > 100) return bad("--jpeg-quality must be 1..100");
  if (max_progress_lines < 10) return bad("--max-progress-lines must be >= 10");
  return ok();
}

std::uint16_t float_to_half(float value) {
  std::uint32_t f = 0;
  std::memcpy(&f, &value, sizeof f);
  const auto sign = static_cast<std::uint16_t>((f >> 16) & 0x8000u);
  const std::uint32_t a = f & 0x7fffffffu;
  if (a >= 0x7f800000u)  // inf, NaN (kept quiet)
    return static_cast<std::uint16_t>(sign | 0x7c00u | (a > 0x7f800000u ? 0x200u : 0u));
  if (a >= 0x477ff000u) return static_cast<std::uint16_t>(sign | 0x7c00u);  // ≥ 65520 → inf
  if (a < 0x38800000u) {               // below 2^-14: subnormal half or zero
    if (a < 0x33000000u) return sign;  // ≤ 2^-25 rounds to ±0
    const std::uint32_t e = a >> 23;   // 102..112
    const std::uint32_t m = (a & 0x7fffffu) | 0x800000u;
    const std::uint32_t shift = 126 - e;  // value = m·2^(e−150) = q·2^−24
    std::uint32_t q = m >> shift;
    const std::uint32_t rem = m & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rem > half || (rem == half && (q & 1u))) ++q;
    return static_cast<std::uint16_t>(sign | q);
  }
  std::uint32_t h = (a - 0x38000000u) >> 13;  // rebias 127 → 15
  const std::uint32_t rem = a & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1u))) ++h;  // a carry rounds into the exponent
  return static_cast<std::uint16_t>(sign | h);
}

float half_to_float(std::uint16_t half) {
  const std::uint32_t sign = (half & 0x8000u) << 16;
  const std::uint32_t e = (half >> 10) & 0x1fu, m = half & 0x3ffu;
  std::uint32_t f = 0;
  if (e == 0) {
    const float v = static_cast<float>(m) * 0x1p-24f;
    std::memcpy(&f, &v, sizeof f);
    f |= sign;
  } else if (e == 31) {
    f = sign | 0x7f800000u | (m << 13);
  } else {
    f = sign | ((e + 112) << 23) | (m << 13);
  }
  float out = 0;
  std::memcpy(&out, &f, sizeof out);
  return out;
}

std::string base64_encode(std::span<const std::uint8_t> bytes) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 3 <= bytes.size(); i += 3) {
    const std::uint32_t v =
        (std::uint32_t{bytes[i]} << 16) | (std::uint32_t{bytes[i + 1]} << 8) | bytes[i + 2];
    for (int s = 18; s >= 0; s -= 6) out.push_back(kAlphabet[(v >> s) & 63]);
  }
  if (const std::size_t r = bytes.size() - i; r > 0) {
    std::uint32_t v = std::uint32_t{bytes[i]} << 16;
    if (r == 2) v |= std::uint32_t{bytes[i + 1]} << 8;
    out.push_back(kAlphabet[(v >> 18) & 63]);
    out.push_back(kAlphabet[(v >> 12) & 63]);
    out.push_back(r == 2 ? kAlphabet[(v >> 6) & 63] : '=');
    out.push_back('=');
  }
  return out;
}

namespace {

/// Little-endian byte writer for the compact format.
class ByteWriter {
 public:
  void u32(std::uint32_t v) { raw(&v, 4); }
  void f32(float v) { raw(&v, 4); }
  void f16(float v) {
    const std::uint16_t h = float_to_half(v);
    raw(&h, 2);
  }
  void i8(std::int8_t v) { bytes_.push_back(static_cast<std::uint8_t>(v)); }
  void align4() {
    while (bytes_.size() % 4 != 0) bytes_.push_back(0);
  }
  void raw(const void* p, std::size_t n) {
    const auto* b = static_cast<const std::uint8_t*>(p);
    bytes_.insert(bytes_.end(), b, b + n);
  }
  std::vector<std::uint8_t> take() { return std::move(bytes_); }

 private:
  std::vector<std::uint8_t> bytes_;
};

/// Section sizes of the compact format for n Gaussians with `rest` rest coefficients.
std::size_t align4(std::size_t n) {
  return (n + 3) / 4 * 4;
}
std::size_t compact_size(std::size_t n, std::size_t rest) {
  return kCompactHeaderBytes + 4 * rest + 12 * n + align4(6 * n) + 8 * n + align4(2 * n) +
         align4(6 * n) + align4(rest * n);
}

}  // namespace

Result<std::vector<std::uint8_t>> encode_compact_gaussians(const GaussianSet& g, int sh_degree) {
  if (sh_degree < 0 || sh_degree > 3 || sh_degree > g.sh_degree)
    return fail(ErrorCode::kInvalidArgument,
                "compact model: SH degree " + std::to_string(sh_degree) +
                    " outside 0..model degree " + std::to_string(g.sh_degree));
  const std::size_t n = g.size();
  const auto km = static_cast<std::size_t>(g.coeffs());
  if (g.means.size() != 3 * n || g.log_scales.size() != 3 * n || g.quats.size() != 4 * n ||
      g.sh.size() != 3 * km * n)
    return fail(ErrorCode::kInvalidArgument, "compact model: Gaussian arrays disagree in size");
  const auto k = static_cast<std::size_t>(sh_coeff_count(sh_degree));
  const std::size_t rest = 3 * (k - 1);
  std::vector<float> step(rest, 0.f);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < rest; ++j)
      step[j] = std::max(step[j], std::abs(g.sh[(i * km + 1) * 3 + j]));
  for (float& s : step) s /= 127.f;

  ByteWriter w;
  w.raw(kCompactMagic.data(), 4);
  w.u32(kCompactVersion);
  w.u32(static_cast<std::uint32_t>(n));
  w.u32(static_cast<std::uint32_t>(sh_degree));
  for (const float s : step) w.f32(s);
  for (const float v : g.means) w.f32(v);
  for (const float v : g.log_scales) w.f16(v);
  w.align4();
  for (std::size_t i = 0; i < n; ++i) {
    const float* q = &g.quats[4 * i];
    const float norm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int c = 0; c < 4; ++c) w.f16(norm > 0 ? q[c] / norm : (c == 0 ? 1.f : 0.f));
  }
  for (const float logit : g.opacity_logits) w.f16(1.f / (1.f + std::exp(-logit)));
  w.align4();
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) w.f16(g.sh[i * km * 3 + static_cast<std::size_t>(c)]);
  w.align4();
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < rest; ++j) {
      const float v = g.sh[(i * km + 1) * 3 + j];
      w.i8(step[j] > 0 ? static_cast<std::int8_t>(std::clamp(std::lround(v / step[j]), -127L, 127L))
                       : std::int8_t{0});
    }
  w.align4();
  return w.take();
}

Result<GaussianSet> decode_compact_gaussians(std::span<const std::uint8_t> bytes,
                                             std::string_view source) {
  const auto bad = [&](const std::string& m) {
    return fail(ErrorCode::kParse, std::string(source) + ": " + m);
  };
  if (bytes.size() < kCompactHeaderBytes || std::memcmp(bytes.data(), kCompactMagic.data(), 4) != 0)
    return bad("not a compact Gaussian model (no \"MVGS\" magic)");
  std::uint32_t head[3];
  std::memcpy(head, bytes.data() + 4, sizeof head);
  if (head[0] != kCompactVersion) return bad("compact model version " + std::to_string(head[0]));
  if (head[2] > 3) return bad("SH degree " + std::to_string(head[2]));
  const std::size_t n = head[1];
  const auto k = static_cast<std::size_t>(sh_coeff_count(static_cast<int>(head[2])));
  const std::size_t rest = 3 * (k - 1);
  if (bytes.size() != compact_size(n, rest))
    return bad("size " + std::to_string(bytes.size()) + " does not match " + std::to_string(n) +
               " Gaussians (expected " + std::to_string(compact_size(n, rest)) + ")");
  std::size_t at = kCompactHeaderBytes;
  const auto f32 = [&] {
    float v = 0;
    std::memcpy(&v, bytes.data() + at, 4);
    at += 4;
    return v;
  };
  const auto f16 = [&] {
    std::uint16_t h = 0;
    std::memcpy(&h, bytes.data() + at, 2);
    at += 2;
    return half_to_float(h);
  };
  const auto pad = [&] { at = align4(at); };
  GaussianSet g;
  g.sh_degree = static_cast<int>(head[2]);
  g.resize(n);
  std::vector<float> step(rest);
  for (float& s : step) s = f32();
  for (float& v : g.means) v = f32();
  for (float& v : g.log_scales) v = f16();
  pad();
  for (float& v : g.quats) v = f16();
  for (float& v : g.opacity_logits) {
    const float o = std::clamp(f16(), 1e-6f, 1.f - 1e-6f);
    v = std::log(o / (1.f - o));
  }
  pad();
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) g.sh[i * k * 3 + static_cast<std::size_t>(c)] = f16();
  pad();
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < rest; ++j)
      g.sh[(i * k + 1) * 3 + j] =
          static_cast<float>(static_cast<std::int8_t>(bytes[at++])) * step[j];
  return g;
}

namespace {

struct WebBundle {
  fs::path dir;
  std::string index_html;
  std::string app_js;
};

Result<WebBundle> find_bundle(const std::vector<fs::path>& dirs) {
  std::string tried;
  for (const auto& d : dirs) {
    std::error_code ec;
    if (fs::is_regular_file(d / "index.html", ec) &&
        fs::is_regular_file(d / std::string(kReportAppScript), ec)) {
      WebBundle b{d, MVGSR_TRY(read_file_text(d / "index.html")),
                  MVGSR_TRY(read_file_text(d / std::string(kReportAppScript)))};
      return b;
    }
    tried += (tried.empty() ? "" : ", ") + d.string();
  }
  return fail(ErrorCode::kNotFound,
              "the web bundle (index.html + app.js) was not found (looked in: " +
                  (tried.empty() ? std::string("no folder given") : tried) +
                  "); build it with web/scripts/build.sh (npm ci && npm run build in web/, "
                  "needs Node.js and npm) or pass --web-dir");
}

/// Inlines the app script and the data element into the bundle's index.html.
Result<std::string> assemble_html(const WebBundle& b, const std::string& data_json) {
  const std::string tag = "<script src=\"" + std::string(kReportAppScript) + "\"></script>";
  const auto index = (b.dir / "index.html").string();
  const std::size_t tag_at = b.index_html.find(tag);
  const std::size_t data_at = b.index_html.find(kReportDataPlaceholder);
  if (tag_at == std::string::npos)
    return fail(ErrorCode::kParse, index + ": no " + tag + " to inline (rebuild web/)");
  if (data_at == std::string::npos || data_at > tag_at)
    return fail(ErrorCode::kParse, index + ": no " + std::string(kReportDataPlaceholder) +
                                       " before the app script (rebuild web/)");
  std::string lower = b.app_js;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower.find("</script") != std::string::npos)
    return fail(ErrorCode::kParse, (b.dir / std::string(kReportAppScript)).string() +
                                       ": contains \"</script\", cannot be inlined");
  std::string html;
  html.reserve(b.index_html.size() + b.app_js.size() + data_json.size() + 128);
  html += b.index_html.substr(0, data_at);
  html += "<script type=\"application/json\" id=\"" + std::string(kReportDataElementId) + "\">";
  html += data_json;
  html += "</script>";
  html += b.index_html.substr(data_at + kReportDataPlaceholder.size(),
                              tag_at - data_at - kReportDataPlaceholder.size());
  html += "<script>\n";
  html += b.app_js;
  html += "\n</script>";
  html += b.index_html.substr(tag_at + tag.size());
  return html;
}

/// JSON text that is safe inside a <script> element: "</" never appears ("<\/" is the same JSON).
std::string script_safe_json(const Json& j) {
  std::string s = j.dump(-1, ' ', false, Json::error_handler_t::replace);
  std::string out;
  out.reserve(s.size() + 16);
  for (std::size_t i = 0; i < s.size(); ++i) {
    out.push_back(s[i]);
    if (s[i] == '<' && i + 1 < s.size() && s[i + 1] == '/') out.push_back('\\');
  }
  return out;
}

/// Keeps at most `max_lines` lines of progress.jsonl, evenly within each stage, always keeping a
/// stage's first, last and "finished" lines. Unparseable lines are dropped.
std::string thin_progress(const std::string& text, std::size_t max_lines, std::size_t& dropped) {
  std::vector<std::pair<std::string, std::string>> lines;  // (stage, line)
  std::size_t start = 0;
  while (start < text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(start, end - start);
    start = end + 1;
    if (line.empty()) continue;
    auto j = Json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) {
      ++dropped;
      continue;
    }
    lines.emplace_back(json_value_or(j, "stage", std::string()), std::move(line));
  }
  std::map<std::string, std::size_t> per_stage;
  for (const auto& l : lines) ++per_stage[l.first];
  std::map<std::string, std::size_t> seen;
  std::string out;
  for (const auto& [stage, line] : lines) {
    const std::size_t n = per_stage[stage], j = seen[stage]++;
    bool keep = lines.size() <= max_lines || j == 0 || j + 1 == n ||
                line.find("\"finished\":true") != std::string::npos;
    if (!keep) {
      const std::size_t quota = std::max<std::size_t>(2, max_lines * n / lines.size());
      keep = (j * quota) / n != ((j - 1) * quota) / n;
    }
    if (keep) {
      out += line;
      out += '\n';
    } else {
      ++dropped;
    }
  }
  return out;
}

Json text_entry(std::string text) {
  return Json{{"text", std::move(text)}};
}
Json blob_entry(std::span<const std::uint8_t> bytes, std::string_view mime) {
  return Json{{"base64", base64_encode(bytes)}, {"mime", mime}};
}

/// Reads an image, shrinks it so that its longest side is at most `size`, encodes it.
Result<std::vector<std::uint8_t>> thumbnail(const fs::path& path, int size, bool mask,
                                            int jpeg_quality) {
  try {
    const cv::Mat img = cv::imread(path.string(), mask ? cv::IMREAD_GRAYSCALE : cv::IMREAD_COLOR);
    if (img.empty()) return fail(ErrorCode::kParse, path.string() + ": cannot decode the image");
    cv::Mat small = img;
    const int longest = std::max(img.cols, img.rows);
    if (longest > size) {
      const double s = static_cast<double>(size) / longest;
      cv::resize(img, small,
                 cv::Size(std::max(1, static_cast<int>(std::lround(img.cols * s))),
                          std::max(1, static_cast<int>(std::lround(img.rows * s)))),
                 0, 0, cv::INTER_AREA);
    }
    std::vector<std::uint8_t> out;
    const bool encoded =
        mask ? cv::imencode(".png", small, out)
             : cv::imencode(".jpg", small, out, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality});
    if (!encoded) return fail(ErrorCode::kInternal, path.string() + ": cannot encode a thumbnail");
    return out;
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kInternal, path.string() + ": " + e.what());
  }
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

std::vector<std::string> report_mask_dirs() {
  const RunDir run("");
  const SceneLayout scene = run.scene();
  return {scene.masks_dir(MaskKind::kDistractorGt).generic_string(),
          scene.masks_dir(MaskKind::kIgnoreUser).generic_string(),
          (run.stage_dir("masks") / "mv").generic_string(),
          (run.stage_dir("masks") / "sam").generic_string()};
}

std::vector<std::string> report_extra_metrics() {
  return {(RunDir("").stage_dir("masks") / "metrics.json").generic_string()};
}

std::vector<fs::path> default_web_dirs() {
  std::vector<fs::path> dirs;
  if (const char* env = std::getenv("MVGSR_WEB_DIR"); env && *env) dirs.emplace_back(env);
  std::error_code ec;
  const auto exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) dirs.push_back(exe.parent_path().parent_path() / "share/mvgsr/web");
  dirs.emplace_back(MVGSR_WEB_DIST_DIR);
  return dirs;
}

Result<ReportSummary> run_report(const ReportOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  const Stopwatch timer;
  const RunDir run(o.run_dir);
  const WebBundle bundle = MVGSR_TRY(find_bundle(o.web_dirs));
  const fs::path scene_json = run.scene().scene_json();
  std::error_code ec;
  if (!fs::is_regular_file(scene_json, ec))
    return fail(ErrorCode::kNotFound,
                scene_json.string() + ": no scene in this run directory (run mvgsr-import first)");
  const std::string scene_text = MVGSR_TRY(read_file_text(scene_json));
  const Json scene = MVGSR_TRY(parse_json(scene_text, scene_json.string()));

  Json files = Json::object();
  files["scene/scene.json"] = text_entry(scene_text);
  std::vector<std::string> inputs{"scene/scene.json"};

  // Every finished stage's manifest and the evaluation results.
  std::vector<fs::path> stage_dirs;
  for (const auto& e : fs::directory_iterator(run.root(), ec))
    if (e.is_directory() && e.path().filename() != "report") stage_dirs.push_back(e.path());
  std::sort(stage_dirs.begin(), stage_dirs.end());
  for (const auto& d : stage_dirs) {
    const fs::path m = manifest_in(d);
    if (fs::is_regular_file(m, ec))
      files[d.filename().string() + "/manifest.json"] = text_entry(MVGSR_TRY(read_file_text(m)));
  }
  std::vector<fs::path> eval_files;
  for (const auto& e : fs::directory_iterator(run.stage_dir("eval"), ec))
    if (e.is_regular_file() && e.path().extension() == ".json") eval_files.push_back(e.path());
  std::sort(eval_files.begin(), eval_files.end());
  for (const auto& f : eval_files)
    files["eval/" + f.filename().string()] = text_entry(MVGSR_TRY(read_file_text(f)));
  for (const auto& rel : report_extra_metrics())
    if (fs::is_regular_file(run.root() / rel, ec))
      files[rel] = text_entry(MVGSR_TRY(read_file_text(run.root() / rel)));

  std::size_t dropped_lines = 0;
  if (fs::is_regular_file(run.progress_jsonl(), ec))
    files["progress.jsonl"] = text_entry(thin_progress(
        MVGSR_TRY(read_file_text(run.progress_jsonl())), o.max_progress_lines, dropped_lines));

  // The model, in the compact format.
  ReportSummary s;
  fs::path model_path = o.model;
  if (model_path.empty()) {
    for (const char* name : {"point_cloud.ply", "latest.ply"})
      if (fs::is_regular_file(run.stage_dir("train") / name, ec)) {
        model_path = run.stage_dir("train") / name;
        break;
      }
  } else if (!fs::is_regular_file(model_path, ec)) {
    return fail(ErrorCode::kNotFound, model_path.string() + ": no such model");
  }
  std::string model_key;
  if (!model_path.empty()) {
    const GaussianSet model = MVGSR_TRY(read_gaussian_ply(model_path));
    s.sh_degree = o.sh_degree < 0 ? model.sh_degree : std::min(o.sh_degree, model.sh_degree);
    const auto compact = MVGSR_TRY(encode_compact_gaussians(model, s.sh_degree));
    model_key = "train/point_cloud" + std::string(kCompactExtension);
    files[model_key] = blob_entry(compact, "application/octet-stream");
    s.gaussians = model.size();
    inputs.push_back(fs::absolute(model_path).string());
  } else {
    log::warn("{}: {} has no model (train/point_cloud.ply); the report shows no splats", ctx.tool,
              run.root().string());
  }

  // The mesh, as it is.
  fs::path mesh_path = o.mesh;
  if (mesh_path.empty()) {
    if (fs::is_regular_file(run.stage_dir("mesh") / "mesh.glb", ec))
      mesh_path = run.stage_dir("mesh") / "mesh.glb";
  } else if (!fs::is_regular_file(mesh_path, ec)) {
    return fail(ErrorCode::kNotFound, mesh_path.string() + ": no such mesh");
  }
  if (!mesh_path.empty()) {
    // Embedded as it is, so it must be a glb the viewer can load: read it once to be sure.
    if (lower_extension(mesh_path) != ".glb")
      return fail(ErrorCode::kUnsupported,
                  mesh_path.string() +
                      ": the report embeds a binary glTF mesh (.glb); convert it with "
                      "mvgsr-convert first");
    const TriangleMesh mesh = MVGSR_TRY(read_mesh_glb(mesh_path));
    if (mesh.vertices.empty())
      return fail(ErrorCode::kParse, mesh_path.string() + ": the mesh has no vertices");
    files["mesh/mesh.glb"] = blob_entry(MVGSR_TRY(read_file_bytes(mesh_path)), "model/gltf-binary");
    s.mesh = true;
    inputs.push_back(fs::absolute(mesh_path).string());
  }

  // Gallery thumbnails: every view's image and the masks shown over it.
  const Json views = json_value_or(scene, "views", Json::array());
  Progress progress("report", views.size(),
                    {.jsonl_path = run.progress_jsonl(), .style = ctx.progress_style});
  for (std::size_t i = 0; i < views.size(); ++i) {
    const std::string name = json_value_or(views[i], "name", std::string());
    if (name.empty()) continue;
    const fs::path image = run.scene().image(name);
    if (fs::is_regular_file(image, ec)) {
      files["scene/images/" + name + ".png"] = blob_entry(
          MVGSR_TRY(thumbnail(image, o.thumb_size, false, o.jpeg_quality)), "image/jpeg");
      ++s.views;
    }
    for (const auto& dir : report_mask_dirs()) {
      const fs::path mask = run.root() / dir / (name + ".png");
      if (fs::is_regular_file(mask, ec))
        files[dir + "/" + name + ".png"] =
            blob_entry(MVGSR_TRY(thumbnail(mask, o.thumb_size, true, o.jpeg_quality)), "image/png");
    }
    progress.update(i + 1, name);
  }
  progress.finish();

  fs::path run_path = fs::absolute(run.root()).lexically_normal();
  if (run_path.filename().empty()) run_path = run_path.parent_path();  // "<run>/"
  Json data{{"format", kReportFormat},
            {"version", kReportVersion},
            {"layout_version", kRunDirLayoutVersion},
            {"run_name", run_path.filename().string()},
            {"created_utc", utc_now()},
            {"tool_version", mvgsr_version()},
            {"model_path", model_key},
            {"files", std::move(files)}};
  const std::string html = MVGSR_TRY(assemble_html(bundle, script_safe_json(data)));

  MVGSR_TRY_VOID(ensure_dir(run.root()));
  auto staging = MVGSR_TRY(StagingDir::create(run.stage_dir("report")));
  MVGSR_TRY_VOID(write_file_atomic(staging.path() / "report.html", html));
  s.html = run.stage_dir("report") / "report.html";
  s.bytes = html.size();
  Manifest m{.stage = "report",
             .tool = ctx.tool,
             .argv = ctx.argv,
             .inputs = inputs,
             .outputs = {"report/report.html"}};
  m.options = {{"web_dir", fs::absolute(bundle.dir).string()},
               {"sh_degree", o.sh_degree},
               {"thumb_size", o.thumb_size},
               {"jpeg_quality", o.jpeg_quality},
               {"max_progress_lines", o.max_progress_lines}};
  m.summary = {{"bytes", s.bytes},         {"gaussians", s.gaussians},
               {"sh_degree", s.sh_degree}, {"views", s.views},
               {"mesh", s.mesh},           {"progress_lines_dropped", dropped_lines}};
  m.elapsed_s = timer.seconds();
  MVGSR_TRY_VOID(write_manifest(staging.path(), m));
  MVGSR_TRY_VOID(staging.commit());
  log::info("{}: {} Gaussians (SH degree {}), {} views{}, {:.1f} MB -> {}", ctx.tool, s.gaussians,
            s.sh_degree, s.views, s.mesh ? ", mesh" : "", static_cast<double>(s.bytes) / 1e6,
            s.html.string());
  return s;
}

}  // namespace mvgsr::tools
