// mvgsr-eval: image metrics on the clean test views, geometry metrics against a GT mesh.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/render_eval.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{
      "Evaluate a reconstruction: images (PSNR/SSIM on test views) or geometry (Chamfer/F1)",
      "mvgsr-eval"};
  CommonFlags flags;
  add_common_flags(app, flags);
  app.require_subcommand(1);
  app.fallthrough();  // common flags after the subcommand too
  EvalImagesOptions io;
  auto* images = app.add_subcommand(
      "images", "PSNR and SSIM of the test views -> eval/images.csv, eval/images.json");
  images->add_option("run_dir", io.run_dir, "Run directory")->required();
  images->add_option("--model", io.model,
                     "Model .ply (default <run>/<model-stage>/point_cloud.ply)");
  images->add_option("--model-stage", io.model_stage, "Stage folder holding point_cloud.ply")
      ->default_val(io.model_stage);
  std::string image_views = "test";
  images
      ->add_option("--views", image_views,
                   "test | train | all (train/all: eval/images_train.*, eval/images_all.*)")
      ->check(CLI::IsMember({"train", "test", "all"}))
      ->default_val(image_views);
  images->add_option("--reference", io.reference,
                     "Run dir whose photos are the GT, by view name (the clean import of a "
                     "robustified scene, to score its training views)");
  images
      ->add_option("--sh-degree", io.sh_degree,
                   "SH degree of the renders (-1: the model's; lower ones show how much the "
                   "view-dependent colour helps or overfits)")
      ->check(CLI::Range(-1, 3))
      ->default_val(io.sh_degree);
  add_threads_option(*images, io.threads);
  EvalGeometryOptions go;
  auto* geometry = app.add_subcommand(
      "geometry", "Chamfer distance and F1 of a mesh against the GT mesh -> eval/geometry.json");
  geometry->add_option("run_dir", go.run_dir, "Run directory")->required();
  geometry->add_option("--mesh", go.mesh, "Mesh to evaluate (.ply/.glb)")->required();
  geometry->add_option("--gt", go.gt, "GT mesh (default <run>/scene/gt/mesh.ply)");
  geometry->add_option("--spacing", go.spacing, "Surface sampling spacing")
      ->default_val(go.spacing);
  geometry->add_option("--max-distance", go.max_distance, "Distance clamp")
      ->default_val(go.max_distance);
  geometry->add_option("--tau", go.f1_threshold, "F1 threshold")->default_val(go.f1_threshold);
  add_threads_option(*geometry, go.threads);
  EvalConsistencyOptions co;
  auto* consistency = app.add_subcommand(
      "consistency",
      "Multi-view depth consistency (forward-backward reprojection error between training views "
      "and their neighbours) -> eval/consistency.json; for scenes without a GT mesh");
  consistency->add_option("run_dir", co.run_dir, "Run directory")->required();
  consistency->add_option("--model", co.model,
                          "Model .ply (default <run>/<model-stage>/point_cloud.ply)");
  consistency->add_option("--model-stage", co.model_stage, "Stage folder holding point_cloud.ply")
      ->default_val(co.model_stage);
  consistency->add_option("--neighbors", co.neighbors, "Neighbours per training view")
      ->default_val(co.neighbors);
  add_on_off_flag(*consistency, "object-masks", co.object_masks,
                  "Only pixels inside the views' object masks (where they have one)");
  add_threads_option(*consistency, co.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    if (images->parsed()) {
      io.views = image_views == "train" ? ViewSet::kTrain
                 : image_views == "all" ? ViewSet::kAll
                                        : ViewSet::kTest;
      return run_eval_images(io, ctx).map([](auto&&) {});
    }
    if (consistency->parsed()) return run_eval_consistency(co, ctx).map([](auto&&) {});
    return run_eval_geometry(go, ctx).map([](auto&&) {});
  });
}
