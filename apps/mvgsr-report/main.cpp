// mvgsr-report: one self-contained HTML page about a run (splats, mesh, metrics, curves, views).
#include <filesystem>
#include <vector>

#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/report.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{
      "Write <run>/report/report.html: the web viewer with the run's model, mesh, metrics, "
      "curves and views embedded (opens from file://)",
      "mvgsr-report"};
  CommonFlags flags;
  add_common_flags(app, flags);
  ReportOptions o;
  std::filesystem::path web_dir;
  app.add_option("run_dir", o.run_dir, "Run directory")->required();
  app.add_option("--web-dir", web_dir,
                 "Built web bundle (index.html + app.js; default $MVGSR_WEB_DIR, "
                 "<bin>/../share/mvgsr/web, then the source tree's web/dist)");
  app.add_option("--model", o.model, "Gaussian .ply (default <run>/train/point_cloud.ply)");
  app.add_option("--mesh", o.mesh, "Mesh .glb (default <run>/mesh/mesh.glb when present)");
  app.add_option("--sh-degree", o.sh_degree, "SH degree kept in the page (-1: the model's)")
      ->default_val(o.sh_degree);
  app.add_option("--thumb-size", o.thumb_size, "Longest side of the view thumbnails (px)")
      ->default_val(o.thumb_size);
  app.add_option("--jpeg-quality", o.jpeg_quality, "JPEG quality of the thumbnails")
      ->default_val(o.jpeg_quality);
  app.add_option("--max-progress-lines", o.max_progress_lines,
                 "progress.jsonl lines kept (thinned evenly per stage)")
      ->default_val(o.max_progress_lines);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    o.web_dirs = web_dir.empty() ? default_web_dirs() : std::vector{web_dir};
    const auto s = MVGSR_TRY(run_report(o, ctx));
    log::info("report: {}", s.html.string());
    return ok();
  });
}
