// mvgsr-robustify: DTU-Robust / TnT-Robust style distractors on an imported scene.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/robustify.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"Add random distractors to a fraction of the training images (DTU-Robust protocol)",
               "mvgsr-robustify"};
  CommonFlags flags;
  add_common_flags(app, flags);
  RobustifyOptions o;
  std::string mode = "shapes";
  app.add_option("input", o.input_run, "Input run dir (with scene/)")->required();
  app.add_option("-o,--run-dir", o.output_run, "Output run dir")->required();
  app.add_option("-r,--rate", o.rate,
                 "Fraction of training images with distractors (0.3, 0.5, 0.8, 1.0)")
      ->default_val(0.3);
  app.add_option("--seed", o.seed, "Random seed")->default_val(0);
  app.add_option("--mode", mode, "shapes (DTU-Robust) | sprites (TnT-Robust-like)")
      ->check(CLI::IsMember({"shapes", "sprites"}));
  app.add_option("--shapes.min", o.min_shapes, "Min shapes per image")->default_val(o.min_shapes);
  app.add_option("--shapes.max", o.max_shapes, "Max shapes per image")->default_val(o.max_shapes);
  app.add_option("--shapes.min-size", o.min_size, "Min shape size (fraction of min(w,h))")
      ->default_val(o.min_size);
  app.add_option("--shapes.max-size", o.max_size, "Max shape size (fraction of min(w,h))")
      ->default_val(o.max_size);
  app.add_option("--sprites", o.sprites, "Sprite folder: RGBA images, or image/ + mask/");
  app.add_option("--sprites.min", o.min_sprites, "Min sprites per image")
      ->default_val(o.min_sprites);
  app.add_option("--sprites.max", o.max_sprites, "Max sprites per image")
      ->default_val(o.max_sprites);
  add_threads_option(app, o.threads);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    o.mode = mode == "sprites" ? DistractorMode::kSprites : DistractorMode::kShapes;
    const auto s = MVGSR_TRY(run_robustify(o, ctx));
    log::info("distractors on {}/{} training views; {:.2f} % of training pixels covered",
              s.affected_views, s.train_views, 100 * s.image_coverage);
    if (s.object_coverage >= 0)
      log::info(
          "object pixels covered: {:.2f} % (DTU-Robust: 9.45 % at rate 0.3, 28.34 % at rate 1.0)",
          100 * s.object_coverage);
    return ok();
  });
}
