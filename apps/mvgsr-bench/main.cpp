// mvgsr-bench: performance benchmarks. `mvgsr-bench raster`: the differentiable rasterizer's
// forward and backward on Gaussians sampled on the mvgsr-synth ground-truth mesh. `train`: ms per
// training iteration. `densify`: one densification step, the trainer's form vs the stepwise one.
// `adam`: one Adam step per group width, with one step count and with a trained model's many.
#include <algorithm>
#include <fstream>
#include <optional>
#include <sstream>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/splat/bench.h"
#include "mvgsr/splat/cpu_rasterizer.h"
#include "mvgsr/synth/synth.h"
#include "mvgsr/tools/bench_train.h"
#include "mvgsr/tools/cli.h"

namespace {

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown CPU";
}

}  // namespace

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"mvgsr performance benchmarks", "mvgsr-bench"};
  CommonFlags flags;
  add_common_flags(app, flags);
  app.require_subcommand(1);
  app.fallthrough();  // common flags after the subcommand too
  CLI::App* raster =
      app.add_subcommand("raster", "Rasterizer forward/backward time and G evaluations/s");
  splat::RasterBenchOptions o;
  fs::path output;
  std::uint64_t scene_seed = 1;
  int view = 0;
  raster->add_option("--gaussians", o.gaussian_counts, "Gaussian counts")
      ->default_str("100000 300000");
  raster->add_option("--widths", o.widths, "Image widths (4:3)")->default_str("400 800");
  raster->add_option("--threads", o.threads, "Thread counts")->default_str("1 2");
  raster->add_option("--repeats", o.repeats, "Timed runs per row (median)")->default_val(o.repeats);
  raster->add_option("--warmup", o.warmup, "Untimed runs per row")->default_val(o.warmup);
  raster->add_option("--sh-degree", o.sh_degree, "SH degree of the model")
      ->default_val(o.sh_degree);
  raster
      ->add_option("--render-sh-degree", o.render_sh_degree,
                   "Active SH degree of the renders (-1: the model's; the trainer renders the "
                   "L_mv neighbour at 0)")
      ->default_val(o.render_sh_degree);
  bool geometry = true, rgb_only_too = false;
  raster->add_flag("!--no-geometry", geometry, "Render RGB and alpha only (no PGSR geometry maps)");
  raster->add_flag("--rgb-only-too", rgb_only_too, "Also run every row with RGB and alpha only");
  raster->add_option("--seed", o.seed, "Seed of the Gaussian sampling")->default_val(o.seed);
  raster->add_option("--scene.seed", scene_seed, "mvgsr-synth scene seed")->default_val(scene_seed);
  raster->add_option("--scene.view", view, "mvgsr-synth view used as the camera")
      ->default_val(view)
      ->check(CLI::NonNegativeNumber);
  raster->add_option("-o,--output", output, "Also write the tables to this Markdown file");
  bool kernel_reference = true;
  raster->add_flag("!--no-kernel-reference", kernel_reference,
                   "Skip measuring the blend micro-kernel reference");
  CLI::App* train =
      app.add_subcommand("train", "ms per training iteration at OpenSplat's benchmark sizes");
  TrainBenchOptions to;
  train->add_option("--widths", to.widths, "Image widths (4:3)")->default_str("256 512");
  train->add_option("--gaussians", to.gaussians, "Gaussian count (fixed: no densification)")
      ->default_val(to.gaussians);
  train->add_option("--threads", to.threads, "Thread counts")->default_str("1 2");
  train->add_option("--iterations", to.iterations, "Timed iterations (median)")
      ->default_val(to.iterations);
  train->add_option("--warmup", to.warmup, "Untimed iterations")->default_val(to.warmup);
  train
      ->add_option("--terms", to.terms,
                   "Loss terms per row: base (photometric + flattening), normal (+ geometry maps "
                   "and normal consistency: a training after 7k), mv (+ L_mv: mvgsr run's final "
                   "training; needs --run)")
      ->default_str("base");
  train->add_option("--run", to.run_dir,
                    "A real scene: an imported run dir (its training views; with --model)");
  train->add_option("--model", to.model,
                    "A model trained on --run's scene (.ply): its Gaussians are the fixed set");
  train
      ->add_option("--orders", to.orders,
                   "Gaussian orders timed per row: sorted (Morton, the trainer's default), "
                   "stored")
      ->default_str("sorted");
  train
      ->add_option("--bounds", to.bounds,
                   "Rasterizer binning timed per row: tight (opacity bound and per-row ellipse "
                   "test, the default), 3sigma (the whole 3σ box; the same bits)")
      ->default_str("tight");
  train
      ->add_option("--ncc", to.ncc,
                   "Per-point arithmetic of L_mv's NCC timed per mv row: float (the trainer's), "
                   "double (the reference path)")
      ->default_str("float");
  train
      ->add_option("--patch-steps", to.patch_steps,
                   "L_mv patch point spacings timed per mv row: 1 dense (the paper), 2 every "
                   "other pixel over the same footprint")
      ->default_str("1");
  train
      ->add_option("--phases", to.phases,
                   "Training phases timed per row: densify (before --densify-until: statistics "
                   "gathered, L_mv renders its neighbour), refine (after it: neither)")
      ->default_str("densify");
  CLI::App* densify = app.add_subcommand(
      "densify", "One densification step: the trainer's one-gather form vs the stepwise form");
  DensifyBenchOptions dbo;
  densify->add_option("--gaussians", dbo.gaussians, "Gaussian counts")
      ->default_str("280000 445000");
  densify->add_option("--sh-degree", dbo.sh_degree, "SH degree of the model")
      ->default_val(dbo.sh_degree);
  densify->add_option("--threads", dbo.threads, "Thread counts")->default_str("1 2");
  densify->add_option("--repeats", dbo.repeats, "Timed runs per row (median)")
      ->default_val(dbo.repeats);
  CLI::App* adam = app.add_subcommand(
      "adam", "One dense Adam step per parameter-group width, one step count vs many");
  AdamBenchOptions abo;
  adam->add_option("--gaussians", abo.gaussians, "Items")->default_val(abo.gaussians);
  adam->add_option("--strides", abo.strides, "Item widths (entries per Gaussian)")
      ->default_str("48 4 3 1");
  adam->add_option("--creation-steps", abo.creation_steps,
                   "Distinct step counts of the mixed rows (densification steps)")
      ->default_val(abo.creation_steps);
  adam->add_option("--threads", abo.threads, "Threads")->default_val(abo.threads);
  adam->add_option("--repeats", abo.repeats, "Timed steps per row (median)")
      ->default_val(abo.repeats);
  return run_cli(app, argc, argv, flags, [&](const ToolContext& ctx) -> Result<void> {
    if (adam->parsed()) {
      const auto rows = MVGSR_TRY(run_adam_bench(abo));
      std::printf("%s", format_adam_bench(rows, abo).c_str());
      return ok();
    }
    if (densify->parsed()) {
      const auto rows = MVGSR_TRY(run_densify_bench(dbo));
      std::printf("%s", format_densify_bench(rows).c_str());
      return ok();
    }
    if (train->parsed()) {
      const auto rows = MVGSR_TRY(run_train_bench(to));
      // The figures depend on the SIMD form the build chose (README: CPUs without AVX-512).
      log::info("blend kernel {}", splat::CpuRasterizer::kernel_isa());
      std::printf("%s", format_train_bench(rows).c_str());
      return ok();
    }
    o.geometry = {geometry};
    if (rgb_only_too && geometry) o.geometry.push_back(false);
    // The GT mesh and cameras only: tiny images, no sparse points.
    const SynthScene scene =
        MVGSR_TRY(generate_synth(SynthOptions{.seed = scene_seed,
                                              .num_views = std::max(2, view + 1),
                                              .width = 64,
                                              .height = 48,
                                              .supersample = 1,
                                              .sparse_points = 0}));
    log::info("synth mesh: {} triangles; camera view {}; blend kernel {}", scene.mesh.faces.size(),
              view, splat::CpuRasterizer::kernel_isa());
    std::optional<splat::KernelReference> kernel;
    if (kernel_reference) {
      splat::KernelReferenceOptions ko;
      ko.threads = *std::max_element(o.threads.begin(), o.threads.end());
      kernel = MVGSR_TRY(splat::run_kernel_reference(ko));
      log::info(
          "blend micro-kernel reference ({} threads, {} Gaussians per tile, in cache): "
          "{:.2f} G pairs/s forward, {:.2f} G pairs/s forward+backward",
          ko.threads, ko.entries, kernel->forward_rate, kernel->forward_backward_rate);
    }
    const auto rows = MVGSR_TRY(
        splat::run_raster_bench(scene.mesh, scene.cameras[static_cast<std::size_t>(view)], o));
    const std::string tables = splat::format_raster_bench(rows, o, kernel ? &*kernel : nullptr);
    std::printf("%s", tables.c_str());
    if (!output.empty()) {
      std::ostringstream doc;
      doc << "# Rasterizer benchmark\n\nProduced by\n\n```\n";
      for (std::size_t i = 0; i < ctx.argv.size(); ++i) doc << (i ? " " : "") << ctx.argv[i];
      doc << "\n```\n\non " << cpu_model() << " (" << hardware_threads()
          << " hardware threads), blend kernel `" << splat::CpuRasterizer::kernel_isa()
          << "`. Gaussians: flat surface splats sampled on the mvgsr-synth "
          << "ground-truth mesh (scene seed " << scene_seed << ", view " << view
          << "), opacities 0.3–0.999, SH degree " << o.sh_degree
          << "; maps \"all\" = RGB, alpha and the PGSR geometry maps (normal, distance, planar and "
          << "expected depth) rendered and differentiated, \"rgb+α\" = RGB and alpha only. Random "
             "loss gradients on every "
          << "rendered map. Times are medians of " << o.repeats << " runs after " << o.warmup
          << " warm-up.\n\n"
          << tables;
      MVGSR_TRY_VOID(write_file_atomic(output, doc.str()));
      log::info("wrote {}", output.string());
    }
    return ok();
  });
}
