// mvgsr-import: COLMAP / NeuS / transforms.json → a run directory's normalised scene.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/import.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"Import a COLMAP, NeuS/IDR or transforms.json dataset into a run directory",
               "mvgsr-import"};
  CommonFlags flags;
  add_common_flags(app, flags);
  ImportOptions o;
  std::string format = "auto";
  app.add_option("input", o.input, "Dataset folder (or transforms.json)")->required();
  app.add_option("-o,--run-dir", o.run_dir, "Run directory to create/update")->required();
  app.add_option("--format", format, "auto | colmap | neus | transforms")
      ->check(CLI::IsMember({"auto", "colmap", "neus", "transforms"}));
  app.add_option("--colmap.images", o.colmap_images,
                 "COLMAP images folder (default <input>/images)");
  app.add_option("--colmap.sparse", o.colmap_sparse,
                 "COLMAP model folder (default <input>/sparse/0)");
  app.add_option("--downscale", o.downscale, "Integer downscale factor (area averaging)")
      ->default_val(1);
  app.add_option("--ignore-masks", o.ignore_masks,
                 "Folder of ignore masks (255 = ignore), matched by file stem");
  app.add_option("--object-masks", o.object_masks,
                 "Folder of object masks, overriding the dataset's");
  app.add_flag("!--no-alpha-mask", o.alpha_as_object_mask,
               "Do not use RGBA alpha as the object mask");
  app.add_option("--split.test-every", o.split.test_every,
                 "Every N-th view is a test view (0: none)")
      ->default_val(8);
  app.add_option("--split.test-offset", o.split.test_offset,
                 "Index of the first test view within each block")
      ->default_val(7);
  app.add_option("--neighbors.max", o.neighbors.max_neighbors, "Neighbours per view")
      ->default_val(8);
  app.add_option("--neighbors.max-angle", o.neighbors.max_angle_deg,
                 "Max angle between view directions (deg)")
      ->default_val(60.0);
  app.add_option("--neighbors.min-distance", o.neighbors.min_distance,
                 "Min camera-centre distance (normalised)")
      ->default_val(0.01);
  app.add_option("--neighbors.max-distance", o.neighbors.max_distance,
                 "Max camera-centre distance (normalised)")
      ->default_val(1.5);
  app.add_option("--neus.calib-width", o.neus.calib_width, "NeuS calibration width (0: infer)");
  app.add_option("--neus.calib-height", o.neus.calib_height, "NeuS calibration height (0: infer)");
  add_threads_option(app, o.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    o.format = format == "colmap"       ? InputFormat::kColmap
               : format == "neus"       ? InputFormat::kNeus
               : format == "transforms" ? InputFormat::kTransforms
                                        : InputFormat::kAuto;
    const auto s = MVGSR_TRY(run_import(o, ctx));
    log::info(
        "imported {} views ({}) at {}x{}: {} train / {} test (every {}th), camera radius {:.3f}, "
        "{} sparse points, {:.1f} neighbours/view",
        s.views, s.kind, s.width, s.height, s.train, s.test, o.split.test_every, s.camera_radius,
        s.points, s.mean_neighbors);
    log::info("scene written to {}", (o.run_dir / "scene").string());
    return ok();
  });
}
