// mvgsr-synth: a synthetic object-centric scene with exact ground truth, as a dataset folder.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/synth_tool.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{
      "Generate a synthetic scene with GT mesh, depth and normals (COLMAP + transforms.json)",
      "mvgsr-synth"};
  CommonFlags flags;
  add_common_flags(app, flags);
  SynthToolOptions o;
  auto& s = o.synth;
  app.add_option("-o,--output", o.output, "Dataset folder to write")->required();
  app.add_option("--seed", s.seed, "Random seed")->default_val(s.seed);
  app.add_option("--views", s.num_views, "Number of views")->default_val(s.num_views);
  app.add_option("--width", s.width, "Image width (px)")->default_val(s.width);
  app.add_option("--height", s.height, "Image height (px)")->default_val(s.height);
  app.add_option("--focal-scale", s.focal_scale, "Focal length / image width")
      ->default_val(s.focal_scale);
  app.add_option("--camera-distance", s.camera_distance, "Camera distance from the origin")
      ->default_val(s.camera_distance);
  app.add_option("--min-elevation", s.min_elevation_deg, "Min camera elevation (deg)")
      ->default_val(s.min_elevation_deg);
  app.add_option("--max-elevation", s.max_elevation_deg, "Max camera elevation (deg)")
      ->default_val(s.max_elevation_deg);
  app.add_option("--supersample", s.supersample, "RGB samples per pixel and axis")
      ->default_val(s.supersample);
  app.add_option("--sparse-points", s.sparse_points, "Surface samples before the visibility filter")
      ->default_val(s.sparse_points);
  app.add_option("--background", s.background, "Background grey level 0..1")
      ->default_val(s.background);
  app.add_flag("!--no-gt-maps", o.gt_maps, "Do not write gt/NNNN.npz depth/normal maps");
  app.add_flag("--colmap-binary", o.colmap_binary, "Write the COLMAP model as .bin");
  add_threads_option(app, s.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    const auto r = MVGSR_TRY(run_synth(o, ctx));
    log::info(
        "wrote {} views, {} sparse points, GT mesh of {} triangles to {} (objects cover {:.1f} % "
        "of each view)",
        r.views, r.points, r.triangles, o.output.string(), 100 * r.mean_object_coverage);
    return ok();
  });
}
