#pragma once
/// `mvgsr-report`: one self-contained HTML page about a run, `<run>/report/report.html`.
///
/// The page is the web app of `web/` (built by `web/scripts/build.sh` into `web/dist/`: an
/// `index.html` and one classic script `app.js`) with the run's data embedded, so it opens from
/// file:// on any machine without a server: the app script is inlined and one
/// `<script type="application/json" id="mvgsr-report">` element replaces the data placeholder of
/// index.html. The JSON holds a virtual copy of the run directory that the app reads exactly as
/// it reads a folder opened in the browser:
///   {"format": "mvgsr-report", "version": 1, "layout_version": 1, "run_name", "created_utc",
///    "model_path", "files": {"<run-relative path>": {"text": "..."} |
///                                                   {"base64": "...", "mime": "..."}}}
/// Embedded: every stage's manifest.json, eval/*.json and masks/metrics.json, scene/scene.json,
/// progress.jsonl (thinned
/// to `max_progress_lines`), the model in the compact format below (`model_path`,
/// "train/point_cloud.mvgs"), mesh/mesh.glb when it exists, and per view a JPEG thumbnail
/// (standing in for scene/images/<name>.png) and PNG thumbnails of its masks (report_mask_dirs).
///
/// Compact Gaussians (".mvgs", little-endian), about 79 bytes per Gaussian at SH degree 3
/// against 248 in the PLY:
///   0  char[4] "MVGS"   4  u32 version (1)   8  u32 count N   12  u32 sh_degree D, K = (D+1)²
///   16 f32 rest_step[3(K−1)]: dequantisation step of rest coefficient (k, c) at (k−1)·3 + c
///   then sections, each starting at a multiple of 4 bytes (zero padding between them):
///   f32 position[3N]; f16 log_scale[3N]; f16 rotation[4N] (unit quaternion w x y z);
///   f16 opacity[N] (sigmoid, not the logit); f16 sh_dc[3N];
///   i8 sh_rest[3(K−1)N] in GaussianSet order (per Gaussian k = 1..K−1, c = 0..2), value =
///   q · rest_step, rest_step = max |coefficient| / 127 over all Gaussians.
/// The web app decodes it in src/model.js; `decode_compact_gaussians` is the C++ inverse.
///
/// Writing: the report folder is built in a StagingDir and swapped in with its manifest.json
/// last; a failing run leaves the previous report or nothing.

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/mesh.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

/// Must match web/src/formats.json ("report", "compact"); tests/tools/report_test.cpp checks.
inline constexpr std::string_view kReportFormat = "mvgsr-report";
inline constexpr int kReportVersion = 1;
inline constexpr std::string_view kReportDataElementId = "mvgsr-report";
/// The comment in web/dist/index.html that the data element replaces.
inline constexpr std::string_view kReportDataPlaceholder = "<!--MVGSR_REPORT_DATA-->";
/// The app script of the bundle; index.html loads it as `<script src="app.js"></script>`.
inline constexpr std::string_view kReportAppScript = "app.js";
inline constexpr std::string_view kCompactMagic = "MVGS";
inline constexpr std::uint32_t kCompactVersion = 1;
inline constexpr std::size_t kCompactHeaderBytes = 16;
inline constexpr std::string_view kCompactExtension = ".mvgs";

struct ReportOptions {
  std::filesystem::path run_dir;
  /// Folders that may hold the built web bundle (index.html + app.js), tried in order; the first
  /// that has both is used. mvgsr-report passes --web-dir, else $MVGSR_WEB_DIR,
  /// <bin>/../share/mvgsr/web and the source tree's web/dist.
  std::vector<std::filesystem::path> web_dirs;
  /// Gaussian model; empty: <run>/train/point_cloud.ply, else <run>/train/latest.ply.
  std::filesystem::path model;
  /// Mesh (.glb); empty: <run>/mesh/mesh.glb when it exists (no mesh otherwise).
  std::filesystem::path mesh;
  /// SH degree kept in the embedded model, 0..3; −1 = the model's. Lower = smaller page
  /// (degree 0: 29 bytes per Gaussian, 3: 79).
  int sh_degree = -1;
  /// Longest side of the gallery thumbnails in pixels (16..4096); smaller views are kept as they
  /// are.
  int thumb_size = 320;
  /// JPEG quality of the view thumbnails, 1..100.
  int jpeg_quality = 85;
  /// progress.jsonl lines kept (≥ 10): a longer file is thinned evenly within each stage,
  /// keeping every stage's first and last line.
  std::size_t max_progress_lines = 20000;

  /// Errors: kInvalidArgument naming the field.
  [[nodiscard]] Result<void> validate() const;
};

struct ReportSummary {
  std::filesystem::path html;  ///< <run>/report/report.html
  std::size_t bytes = 0;       ///< size of report.html
  std::size_t gaussians = 0;   ///< 0 when the run has no model
  int sh_degree = 0;           ///< of the embedded model
  std::size_t views = 0;       ///< thumbnails in the gallery
  bool mesh = false;
};

/// Writes <run>/report/report.html and report/manifest.json. Needs <run>/scene/scene.json; the
/// model, mesh, eval and other stages are embedded when present. Errors: kNotFound for the run's
/// scene.json or an explicitly given model/mesh that does not exist, and for a missing web bundle
/// (the message lists the folders tried and says to run web/scripts/build.sh); kParse for a
/// bundle whose index.html lacks the placeholder or the app script tag, or whose app.js contains
/// "</script"; errors of the readers (PLY, glb, JSON, images) naming the file, the mesh being read
/// with read_mesh_glb before it is embedded (kUnsupported for a mesh that is not .glb); kIo.
/// Where the built bundle is looked for when none is given: $MVGSR_WEB_DIR, then
/// <bin>/../share/mvgsr/web next to the running binary, then the source tree's web/dist.
[[nodiscard]] std::vector<std::filesystem::path> default_web_dirs();

[[nodiscard]] Result<ReportSummary> run_report(const ReportOptions& options,
                                               const ToolContext& ctx);

/// The compact format above. Errors: kInvalidArgument for sh_degree outside 0..3 or above the
/// model's, or inconsistent arrays.
[[nodiscard]] Result<std::vector<std::uint8_t>> encode_compact_gaussians(const GaussianSet& model,
                                                                         int sh_degree);
/// Decodes the compact format into a GaussianSet (logits and logs restored). Errors: kParse for a
/// wrong magic or version or a size that does not match the header; `source` names the data.
[[nodiscard]] Result<GaussianSet> decode_compact_gaussians(std::span<const std::uint8_t> bytes,
                                                           std::string_view source);

/// Run-relative mask folders whose <view>.png the gallery draws over the thumbnails: the scene's
/// distractor_gt and ignore masks and the masks stage's Mask_mv / Mask_sam (mvgsr-mask).
[[nodiscard]] std::vector<std::string> report_mask_dirs();
/// Metrics files embedded besides eval/*.json (the masks stage's metrics.json).
[[nodiscard]] std::vector<std::string> report_extra_metrics();

/// Standard base64 (RFC 4648, with padding).
[[nodiscard]] std::string base64_encode(std::span<const std::uint8_t> bytes);

/// IEEE 754 binary16 conversion (round to nearest even; overflow → ±inf), as the page decodes it.
[[nodiscard]] std::uint16_t float_to_half(float value);
[[nodiscard]] float half_to_float(std::uint16_t half);

}  // namespace mvgsr::tools
