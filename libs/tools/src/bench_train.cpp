#include "mvgsr/tools/bench_train.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "mvgsr/splat/surface_gaussians.h"
#include "mvgsr/synth/synth.h"
#include "mvgsr/train/trainer.h"

namespace mvgsr::tools {

Result<std::vector<TrainBenchRow>> run_train_bench(const TrainBenchOptions& o) {
  std::vector<TrainBenchRow> rows;
  for (const int w : o.widths) {
    const int h = w * 3 / 4;
    SynthOptions so;
    so.num_views = 16;
    so.width = w;
    so.height = h;
    so.sparse_points = 0;
    const SynthScene scene = MVGSR_TRY(generate_synth(so));
    splat::SurfaceGaussianOptions go;
    go.count = o.gaussians;
    const GaussianSet init = MVGSR_TRY(splat::sample_surface_gaussians(scene.mesh, go));
    for (const int threads : o.threads) {
      std::vector<train::TrainView> views;
      for (std::size_t i = 0; i < scene.cameras.size(); ++i)
        views.push_back({scene.cameras[i], scene.images[i], std::nullopt});
      train::TrainOptions to;
      to.iterations = o.warmup + o.iterations;
      to.densify_from = to.iterations + 1;  // fixed Gaussian count
      to.normal_from_iteration = to.iterations + 1;
      to.threads = threads;
      auto trainer = MVGSR_TRY(train::Trainer::create(std::move(views), init, 1.0, to));
      std::vector<double> total, fwd, bwd, upd;
      for (int it = 0; it < to.iterations; ++it) {
        const auto t0 = std::chrono::steady_clock::now();
        const auto st = MVGSR_TRY(trainer.step());
        const double ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
        if (it < o.warmup) continue;
        total.push_back(ms);
        fwd.push_back(st.forward_ms);
        bwd.push_back(st.backward_ms);
        upd.push_back(st.step_ms);
      }
      const auto median = [](std::vector<double> v) {
        std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
        return v[v.size() / 2];
      };
      TrainBenchRow r{w,           h,           threads,    trainer.state().size(), median(total),
                      median(fwd), median(bwd), median(upd)};
      if (w == 256) r.opensplat_ms = 167, r.target_ms = 8;
      if (w == 512) r.opensplat_ms = 543, r.target_ms = 27;
      rows.push_back(r);
    }
  }
  return rows;
}

std::string format_train_bench(const std::vector<TrainBenchRow>& rows) {
  std::string out =
      "| size | Gaussians | threads | ms/iteration | forward ms | loss + backward ms | update ms "
      "| OpenSplat --cpu ms | speed-up | target ms |\n"
      "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    char line[256];
    std::snprintf(
        line, sizeof line, "| %dx%d | %zu | %d | %.2f | %.2f | %.2f | %.2f | %s | %s | %s |\n",
        r.width, r.height, r.gaussians, r.threads, r.ms_per_iteration, r.forward_ms, r.backward_ms,
        r.update_ms,
        r.opensplat_ms > 0 ? std::to_string(static_cast<int>(r.opensplat_ms)).c_str() : "-",
        r.opensplat_ms > 0
            ? (std::to_string(r.opensplat_ms / r.ms_per_iteration).substr(0, 5) + "x").c_str()
            : "-",
        r.target_ms > 0 ? std::to_string(static_cast<int>(r.target_ms)).c_str() : "-");
    out += line;
  }
  if (std::any_of(rows.begin(), rows.end(), [](const auto& r) { return r.opensplat_ms > 0; }))
    out +=
        "\nOpenSplat --cpu figures: measured on the 2-core AVX-512 development machine of issue 4; "
        "on another CPU the speed-up column compares across machines.\n";
  return out;
}

}  // namespace mvgsr::tools
