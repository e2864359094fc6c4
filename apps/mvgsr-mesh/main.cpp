// mvgsr-mesh: TSDF fusion of a trained model's planar depth -> marching cubes -> mesh.ply/.glb.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/mesh_tool.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{
      "Extract a mesh from a trained model: render planar depth of the training views, fuse a "
      "sparse TSDF, marching cubes, keep the largest components",
      "mvgsr-mesh"};
  CommonFlags flags;
  add_common_flags(app, flags);
  MeshToolOptions o;
  std::string views = "train";
  app.add_option("run_dir", o.run_dir, "Run directory with scene/ and a trained model")->required();
  app.add_option("--model", o.model, "Model .ply (default <run>/<model-stage>/point_cloud.ply)");
  app.add_option("--model-stage", o.model_stage, "Stage folder holding point_cloud.ply")
      ->default_val(o.model_stage);
  app.add_option("--stage", o.out_stage, "Output folder inside the run dir")
      ->default_val(o.out_stage);
  app.add_option("--views", views, "train | all")->check(CLI::IsMember({"train", "all"}));
  app.add_flag("--object-masks", o.object_masks,
               "Fuse only pixels inside the scene's object masks (where a view has one)");
  app.add_option("--voxel", o.voxel, "Voxel size (normalised units)")->default_val(o.voxel);
  app.add_option("--sdf-trunc", o.sdf_trunc, "Truncation distance (0: 4 x voxel)")
      ->default_val(o.sdf_trunc);
  app.add_option("--depth-trunc", o.depth_trunc, "Ignore depths beyond this (normalised units)")
      ->default_val(o.depth_trunc);
  app.add_option("--min-alpha", o.min_alpha, "Drop pixels with rendered alpha below this")
      ->default_val(o.min_alpha);
  app.add_option("--components", o.components, "Largest connected components to keep (0: all)")
      ->default_val(o.components);
  add_threads_option(app, o.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    o.all_views = views == "all";
    const auto s = MVGSR_TRY(run_mesh(o, ctx));
    log::info(
        "{} views fused in {:.1f} s (render {:.1f} s, fuse {:.1f} s, extract {:.1f} s): {} "
        "vertices, {} faces ({} components before filtering); TSDF {} blocks, {:.1f} MB; peak "
        "memory {:.1f} MB -> {}",
        s.views, s.seconds, s.render_s, s.fuse_s, s.extract_s, s.vertices, s.faces, s.components,
        s.blocks, s.volume_bytes / 1e6, s.peak_rss_bytes / 1e6,
        (o.run_dir / o.out_stage / "mesh.ply").string());
    return ok();
  });
}
