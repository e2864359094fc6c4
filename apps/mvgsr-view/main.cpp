// mvgsr-view: inspect a model or a run (floaters, distractor remnants, multi-view contribution)
// in a window, follow a running job (--watch), or take headless EGL screenshots (--headless).
#include <fmt/core.h>

#include <sstream>

#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/view/session.h"
#include "window.h"

namespace {
mvgsr::Result<std::pair<int, int>> parse_size(const std::string& s) {
  int w = 0, h = 0;
  char x = 0;
  std::istringstream in(s);
  if (!(in >> w >> x >> h) || x != 'x' || w <= 0 || h <= 0 || w > 16384 || h > 16384)
    return mvgsr::fail(mvgsr::ErrorCode::kInvalidArgument,
                       "--size must be WIDTHxHEIGHT (e.g. 800x600), got '" + s + "'");
  return std::pair{w, h};
}
}  // namespace

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"View a Gaussian model or a run: live while training runs, or headless screenshots",
               "mvgsr-view"};
  CommonFlags flags;
  add_common_flags(app, flags);
  std::filesystem::path target, run, screenshot, save;
  std::string size, mode = "rgb", path = "auto", background = "0,0,0", crop, crop_keep = "inside";
  bool headless = false, watch = false, cameras = false, mesh = false, splats = true,
       mesh_grey = false;
  int view = -1, frames = 0, bench = 0, threads = 0;
  double orbit = 0;
  std::size_t max_gaussians = 0;
  float floater_radius = 0, contribution_cap = 2;
  app.add_option("target", target, "A model (.ply, .splat) or a run directory")->required();
  app.add_option("--run", run, "Run directory whose cameras go with a model file");
  app.add_flag("--headless", headless, "Render offscreen through surfaceless EGL (no window)");
  app.add_option("--screenshot", screenshot, "Write the frame as PNG (headless, or with --frames)");
  app.add_option("--size", size,
                 "WIDTHxHEIGHT (headless default: the view's size; window 1280x720)");
  app.add_option("--view", view, "Camera: training-view index (default: the orbit)");
  app.add_option("--orbit", orbit, "Camera: degrees along mvgsr-render's orbit (headless)");
  app.add_option("--mode", mode, "rgb | depth | normal | opacity | size | contribution | floaters");
  app.add_option("--path", path,
                 "Splat path: auto (window and --bench: measure, take the faster; headless "
                 "screenshots: cpu, the rasterizer's exact image) | gl | cpu")
      ->check(CLI::IsMember({"auto", "gl", "cpu"}));
  app.add_option("--background", background, "Background colour r,g,b in 0..1");
  app.add_flag("--cameras", cameras, "Draw the training cameras (headless)");
  app.add_flag("--mesh", mesh, "Draw the run's newest mesh (headless)");
  app.add_flag("--mesh-grey", mesh_grey, "Shade the mesh in grey (judge the geometry)");
  add_on_off_flag(app, "splats", splats, "Draw the Gaussians (headless; default on)");
  app.add_option("--floater-radius", floater_radius,
                 "floaters mode: distance to a camera centre that flags a Gaussian (0: 0.15 x the "
                 "mean camera distance)");
  app.add_option("--contribution-cap", contribution_cap,
                 "contribution mode: view count shown as 'many' (blue); 1 view is red")
      ->default_val(contribution_cap);
  app.add_option("--crop", crop, "Box minx,miny,minz,maxx,maxy,maxz: keep or delete (--crop-keep)");
  app.add_option("--crop-keep", crop_keep, "inside | outside")
      ->check(CLI::IsMember({"inside", "outside"}));
  app.add_option("--save", save, "Write the (cropped) model as .ply");
  app.add_option("--bench", bench, "Headless: time this many frames in each path and print them");
  app.add_option("--max-gaussians", max_gaussians, "Keep an evenly strided subset of this size");
  app.add_flag("--watch", watch, "Window: follow the run (reload latest.ply, plot progress.jsonl)");
  app.add_option("--frames", frames, "Window: exit after this many frames");
  add_threads_option(app, threads, "CPU rasterizer threads");
  return run_cli(app, argc, argv, flags, [&](const ToolContext&) -> Result<void> {
    const view::RenderMode m = MVGSR_TRY(view::parse_render_mode(mode));
    if (!headless) {
      view::WindowOptions wo;
      wo.target = target;
      wo.scene_run = run;
      if (!size.empty()) std::tie(wo.width, wo.height) = MVGSR_TRY(parse_size(size));
      wo.path = path;
      wo.mode = mode;
      wo.watch = watch;
      wo.frames = frames;
      wo.screenshot = screenshot;
      wo.view = view;
      wo.threads = threads;
      if (!screenshot.empty() && frames <= 0)
        return fail(ErrorCode::kInvalidArgument,
                    "--screenshot in a window needs --frames N (or use --headless)");
      return view::run_window(wo);
    }
    view::HeadlessOptions o;
    o.target = target;
    o.scene_run = run;
    o.screenshot = screenshot;
    if (!size.empty()) std::tie(o.width, o.height) = MVGSR_TRY(parse_size(size));
    o.view = view;
    o.orbit_degrees = orbit;
    o.mode = m;
    o.path = path;
    o.bench_frames = bench;
    o.show_cameras = cameras;
    o.show_mesh = mesh;
    o.show_splats = splats;
    o.mesh_grey = mesh_grey;
    o.max_gaussians = max_gaussians;
    o.floater_radius = floater_radius;
    o.contribution_cap = std::max(contribution_cap, 1.f);
    o.threads = threads;
    o.save = save;
    float bg[3];
    if (std::sscanf(background.c_str(), "%f,%f,%f", &bg[0], &bg[1], &bg[2]) != 3)
      return fail(ErrorCode::kInvalidArgument,
                  "--background must be r,g,b, got '" + background + "'");
    o.background = {bg[0], bg[1], bg[2]};
    if (!crop.empty()) {
      float c[6];
      if (std::sscanf(crop.c_str(), "%f,%f,%f,%f,%f,%f", &c[0], &c[1], &c[2], &c[3], &c[4],
                      &c[5]) != 6)
        return fail(ErrorCode::kInvalidArgument,
                    "--crop must be minx,miny,minz,maxx,maxy,maxz, got '" + crop + "'");
      o.crop = std::pair{Eigen::Vector3f(c[0], c[1], c[2]), Eigen::Vector3f(c[3], c[4], c[5])};
      o.crop_keep_inside = crop_keep == "inside";
    }
    if (screenshot.empty() && bench <= 0 && save.empty())
      return fail(ErrorCode::kInvalidArgument,
                  "--headless needs --screenshot, --bench or --save (nothing to do)");
    const view::HeadlessSummary s = MVGSR_TRY(view::run_headless(o));
    if (o.crop) log::info("crop removed {} Gaussians", s.removed);
    if (bench > 0 && s.gl_ms && s.cpu_ms)
      fmt::print(
          "{}x{}, {} Gaussians, {}: gl {:.1f} ms/frame ({:.1f} fps), cpu {:.1f} ms/frame "
          "({:.1f} fps) -> {}\n",
          s.width, s.height, s.gaussians, s.renderer, *s.gl_ms, 1000.0 / *s.gl_ms, *s.cpu_ms,
          1000.0 / *s.cpu_ms, view::to_string(s.path));
    if (!screenshot.empty())
      log::info("{} path, {}x{}, {} Gaussians -> {}", to_string(s.path), s.width, s.height,
                s.gaussians, screenshot.string());
    return ok();
  });
}
