// mvgsr-render: RGB, depth, normal and alpha images of a trained model.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/render_eval.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{
      "Render a trained model (RGB, alpha, normal, depth PNG + float TIFF) for train/test/all "
      "views or an orbit",
      "mvgsr-render"};
  CommonFlags flags;
  add_common_flags(app, flags);
  RenderToolOptions o;
  std::string views = "test";
  app.add_option("run_dir", o.run_dir, "Run directory")->required();
  app.add_option("--model", o.model, "Model .ply (default <run>/<model-stage>/point_cloud.ply)");
  app.add_option("--model-stage", o.model_stage, "Stage folder holding point_cloud.ply")
      ->default_val(o.model_stage);
  app.add_option("--out-stage", o.out_stage, "Output folder in the run dir")
      ->default_val(o.out_stage);
  app.add_option("--views", views, "train | test | all | orbit")
      ->check(CLI::IsMember({"train", "test", "all", "orbit"}));
  app.add_option("--orbit-frames", o.orbit_frames, "Frames of the orbit")
      ->default_val(o.orbit_frames);
  app.add_option("--sh-degree", o.sh_degree, "SH degree of the renders (-1: the model's)")
      ->check(CLI::Range(-1, 3))
      ->default_val(o.sh_degree);
  add_threads_option(app, o.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    o.views = views == "train"   ? ViewSet::kTrain
              : views == "all"   ? ViewSet::kAll
              : views == "orbit" ? ViewSet::kOrbit
                                 : ViewSet::kTest;
    const auto s = MVGSR_TRY(run_render(o, ctx));
    log::info("rendered {} frames ({:.1f} ms each) into {}", s.frames, s.ms_per_frame,
              (o.run_dir / o.out_stage).string());
    return ok();
  });
}
