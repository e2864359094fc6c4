#include "mvgsr/tools/bench_train.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <utility>

#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/splat/surface_gaussians.h"
#include "mvgsr/synth/synth.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/train_tool.h"
#include "mvgsr/train/adam.h"
#include "mvgsr/train/model.h"
#include "mvgsr/train/trainer.h"

namespace mvgsr::tools {

namespace {

/// The median of timed repeats (the upper one of an even count).
double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

/// What one row varies (TrainBenchOptions' lists).
struct Variant {
  int threads = 0;
  std::string order, bounds, terms, ncc;
  int patch_step = 1;
  std::string phase = "densify";
};

/// Every variant of the options, terms outermost; orders, bounds, NCC precisions and phases
/// alternate inside each thread count, so that drift of the machine hits every variant.
std::vector<Variant> variants(const TrainBenchOptions& o) {
  std::vector<Variant> out;
  for (const auto& terms : o.terms)
    for (const int threads : o.threads)
      for (const auto& order : o.orders)
        for (const auto& bounds : o.bounds)
          for (const auto& ncc : o.ncc) {
            // The NCC's precision and patch only matter with L_mv.
            const std::vector<int> steps =
                terms == "mv" ? o.patch_steps : std::vector<int>{o.patch_steps.front()};
            for (const int step : steps)
              for (const auto& phase : o.phases)
                out.push_back(
                    {threads, order, bounds, terms, ncc, terms == "mv" ? step : 1, phase});
            if (terms != "mv") break;
          }
  return out;
}

/// One row: `iterations` timed steps after `warmup` untimed ones, Gaussian count fixed.
Result<TrainBenchRow> time_training(std::vector<train::TrainView> views, const GaussianSet& init,
                                    double extent, const Variant& v, const TrainBenchOptions& o) {
  const int threads = v.threads;
  const std::string &order = v.order, &bounds = v.bounds, &terms = v.terms;
  const int w = views.front().camera.intrinsics.width, h = views.front().camera.intrinsics.height;
  train::TrainOptions to;
  to.iterations = o.warmup + o.iterations;
  to.densify_from = to.iterations + 1;            // fixed Gaussian count
  if (v.phase == "refine") to.densify_until = 0;  // no statistics, L_mv's cached depth
  to.normal_from_iteration = terms == "base" ? to.iterations + 1 : 0;
  to.mv_from_iteration = terms == "mv" ? 0 : to.iterations + 1;
  to.mv_prune = train::MvPrune::kOff;
  to.observe_prune_views = 0;
  to.max_sh_degree = init.sh_degree;
  if (!o.model.empty()) to.sh_increase_every = 1;  // the model's degree from iteration 3 on
  to.spatial_sort = order == "sorted";
  to.tight_bounds = bounds == "tight";
  to.mv.double_precision = v.ncc == "double";
  to.mv.patch_step = v.patch_step;
  to.threads = threads;
  auto trainer = MVGSR_TRY(train::Trainer::create(std::move(views), init, extent, to));
  std::vector<double> total, fwd, bwd, upd, mv, mv_render, mv_photo, mv_geo;
  for (int it = 0; it < to.iterations; ++it) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto st = MVGSR_TRY(trainer.step());
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (it < o.warmup) continue;
    total.push_back(ms);
    fwd.push_back(st.forward_ms);
    bwd.push_back(st.backward_ms);
    upd.push_back(st.step_ms);
    mv.push_back(st.mv_ms);
    mv_render.push_back(st.mv_render_ms);
    mv_photo.push_back(st.mv_photometric_ms);
    mv_geo.push_back(st.mv_geometric_ms);
  }
  TrainBenchRow r;
  r.width = w, r.height = h, r.threads = threads, r.order = order, r.terms = terms;
  r.bounds = bounds;
  r.phase = v.phase;
  r.ncc = terms != "mv"       ? "-"
          : v.patch_step == 1 ? v.ncc
                              : v.ncc + ", step " + std::to_string(v.patch_step);
  r.gaussians = trainer.state().size();
  r.ms_per_iteration = median(total), r.forward_ms = median(fwd), r.backward_ms = median(bwd);
  r.update_ms = median(upd), r.mv_ms = median(mv);
  r.mv_render_ms = median(mv_render), r.mv_photometric_ms = median(mv_photo);
  r.mv_geometric_ms = median(mv_geo);
  if (o.model.empty() && w == 256) r.opensplat_ms = 167, r.target_ms = 8;
  if (o.model.empty() && w == 512) r.opensplat_ms = 543, r.target_ms = 27;
  return r;
}

}  // namespace

Result<std::vector<TrainBenchRow>> run_train_bench(const TrainBenchOptions& o) {
  if (o.iterations < 1 || o.warmup < 0)
    return fail(ErrorCode::kInvalidArgument, "--iterations must be ≥ 1 and --warmup ≥ 0");
  if (o.run_dir.empty() != o.model.empty())
    return fail(ErrorCode::kInvalidArgument, "--run and --model go together");
  for (const auto& order : o.orders)
    if (order != "sorted" && order != "stored")
      return fail(ErrorCode::kInvalidArgument,
                  "--orders: \"" + order + "\" is neither \"sorted\" nor \"stored\"");
  for (const auto& bounds : o.bounds)
    if (bounds != "tight" && bounds != "3sigma")
      return fail(ErrorCode::kInvalidArgument,
                  "--bounds: \"" + bounds + "\" is neither \"tight\" nor \"3sigma\"");
  for (const auto& ncc : o.ncc)
    if (ncc != "float" && ncc != "double")
      return fail(ErrorCode::kInvalidArgument,
                  "--ncc: \"" + ncc + "\" is neither \"float\" nor \"double\"");
  if (o.patch_steps.empty() || o.phases.empty())
    return fail(ErrorCode::kInvalidArgument, "--patch-steps and --phases need a value each");
  for (const int step : o.patch_steps)
    if (step < 1) return fail(ErrorCode::kInvalidArgument, "--patch-steps must be >= 1");
  for (const auto& phase : o.phases)
    if (phase != "densify" && phase != "refine")
      return fail(ErrorCode::kInvalidArgument,
                  "--phases: \"" + phase + "\" is neither \"densify\" nor \"refine\"");
  for (const auto& terms : o.terms) {
    if (terms != "base" && terms != "normal" && terms != "mv")
      return fail(ErrorCode::kInvalidArgument,
                  "--terms: \"" + terms + "\" is none of \"base\", \"normal\", \"mv\"");
    if (terms == "mv" && o.model.empty())
      return fail(
          ErrorCode::kInvalidArgument,
          "--terms mv needs --run and --model (the views' neighbours come from the run dir)");
  }
  std::vector<TrainBenchRow> rows;
  if (!o.model.empty()) {
    const RunDir run(o.run_dir);
    const Scene scene = MVGSR_TRY(load_scene(run));
    const auto views = MVGSR_TRY(load_train_views(run, scene, TrainMasks::kNone, 0));
    const GaussianSet model = MVGSR_TRY(read_gaussian_ply(o.model));
    for (const Variant& v : variants(o))
      rows.push_back(
          MVGSR_TRY(time_training(views, model, scene.normalization.camera_radius, v, o)));
    return rows;
  }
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
    for (const Variant& v : variants(o)) {
      std::vector<train::TrainView> views;
      for (std::size_t i = 0; i < scene.cameras.size(); ++i)
        views.push_back({scene.cameras[i], scene.images[i], std::nullopt});
      rows.push_back(MVGSR_TRY(time_training(std::move(views), init, 1.0, v, o)));
    }
  }
  return rows;
}

std::string format_train_bench(const std::vector<TrainBenchRow>& rows) {
  std::string out =
      "| size | Gaussians | order | bounds | terms | phase | NCC | threads | ms/iteration | "
      "forward ms | "
      "loss + backward ms | of which L_mv ms (render + NCC + geometric) | update ms | OpenSplat "
      "--cpu ms | speed-up | "
      "target ms |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    char mv[96] = "-";
    if (r.terms == "mv")
      std::snprintf(mv, sizeof mv, "%.2f (%.1f + %.1f + %.1f)", r.mv_ms, r.mv_render_ms,
                    r.mv_photometric_ms, r.mv_geometric_ms);
    char line[320];
    std::snprintf(
        line, sizeof line,
        "| %dx%d | %zu | %s | %s | %s | %s | %s | %d | %.2f | %.2f | %.2f | %s | %.2f | %s | %s | "
        "%s |\n",
        r.width, r.height, r.gaussians, r.order.c_str(), r.bounds.c_str(), r.terms.c_str(),
        r.phase.c_str(), r.ncc.c_str(), r.threads, r.ms_per_iteration, r.forward_ms, r.backward_ms,
        mv, r.update_ms,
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

Result<std::vector<DensifyBenchRow>> run_densify_bench(const DensifyBenchOptions& o) {
  if (o.repeats < 1)
    return fail(ErrorCode::kInvalidArgument, "densify bench: --repeats must be >= 1");
  using Clock = std::chrono::steady_clock;
  train::DensifyOptions dopt;
  dopt.percent_dense = 0.01f;  // random_train_state's scales: clones and splits both occur
  std::vector<DensifyBenchRow> rows;
  for (const std::size_t n : o.gaussians) {
    const train::TrainState model = train::random_train_state(n, o.sh_degree, 1);
    std::vector<std::uint32_t> identity(n);
    std::iota(identity.begin(), identity.end(), 0u);
    for (const int threads : o.threads) {
      DensifyBenchRow row{n, 0, threads};
      std::vector<double> stepwise, gather;
      for (int r = 0; r < o.repeats; ++r) {
        for (const bool fused : {false, true}) {
          train::TrainState s = model;
          // Arrays as the trainer holds them after its first sort: gathered into huge pages.
          train::reorder(s, identity, threads);
          Rng rng(2);
          const auto t0 = Clock::now();
          if (fused)
            (void)train::densify_and_prune(s, dopt, 1.0, true, rng, true, threads);
          else
            (void)train::densify_and_prune_stepwise(s, dopt, 1.0, true, rng, true);
          const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
          (fused ? gather : stepwise).push_back(ms);
          row.after = s.size();
        }
      }
      row.stepwise_ms = median(stepwise);
      row.gather_ms = median(gather);
      rows.push_back(row);
    }
  }
  return rows;
}

std::string format_densify_bench(const std::vector<DensifyBenchRow>& rows) {
  std::string out =
      "| Gaussians before | after | threads | stepwise ms | one gather ms | speed-up |\n"
      "|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    char line[160];
    std::snprintf(line, sizeof line, "| %zu | %zu | %d | %.1f | %.1f | %.2fx |\n", r.gaussians,
                  r.after, r.threads, r.stepwise_ms, r.gather_ms, r.stepwise_ms / r.gather_ms);
    out += line;
  }
  return out;
}

Result<std::vector<AdamBenchRow>> run_adam_bench(const AdamBenchOptions& o) {
  if (o.repeats < 1 || o.gaussians < 1 || o.creation_steps < 1 || o.threads < 0)
    return fail(ErrorCode::kInvalidArgument,
                "adam bench: --repeats, --gaussians and --creation-steps must be >= 1, "
                "--threads >= 0");
  using Clock = std::chrono::steady_clock;
  std::vector<AdamBenchRow> rows;
  for (const int stride : o.strides) {
    if (stride < 1) return fail(ErrorCode::kInvalidArgument, "adam bench: strides must be >= 1");
    const auto S = static_cast<std::size_t>(stride);
    std::vector<float> p(o.gaussians * S, 0.5f), g(o.gaussians * S);
    for (std::size_t i = 0; i < g.size(); ++i) g[i] = 1e-3f * static_cast<float>(i % 97);
    std::vector<float> columns(S, 0.05f);  // SH rest at 1/20 of the DC rate
    for (std::size_t k = 0; k < std::min<std::size_t>(3, S); ++k) columns[k] = 1.f;
    AdamBenchRow row{stride};
    for (const bool mixed : {false, true}) {
      train::AdamState a;
      a.resize(o.gaussians, S);
      const auto creations = static_cast<std::size_t>(o.creation_steps);
      for (std::size_t i = 0; i < o.gaussians; ++i)
        a.steps[i] =
            mixed ? static_cast<std::uint32_t>(15000 + 100 * ((i * 7919) % creations)) : 100;
      std::vector<double> ms;
      for (int r = 0; r < o.repeats + 1; ++r) {  // the first step is untimed (first touch)
        const auto t0 = Clock::now();
        train::adam_step(p, g, a, 1e-3f, {}, {}, stride, columns, o.threads);
        if (r > 0)
          ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
      (mixed ? row.mixed_ms : row.equal_ms) = median(std::move(ms));
    }
    rows.push_back(row);
  }
  return rows;
}

std::string format_adam_bench(const std::vector<AdamBenchRow>& rows, const AdamBenchOptions& o) {
  std::string out = "Adam, " + std::to_string(o.gaussians) + " items, " +
                    std::to_string(o.threads) + " threads, median of " + std::to_string(o.repeats) +
                    " steps\n\n| item width | one step count ms | " +
                    std::to_string(o.creation_steps) + " creation times ms |\n|---|---|---|\n";
  double equal = 0, mixed = 0;
  for (const auto& r : rows) {
    char line[128];
    std::snprintf(line, sizeof line, "| %d | %.2f | %.2f |\n", r.stride, r.equal_ms, r.mixed_ms);
    out += line;
    equal += r.equal_ms, mixed += r.mixed_ms;
  }
  char line[128];
  std::snprintf(line, sizeof line, "| all | %.2f | %.2f |\n", equal, mixed);
  return out + line;
}

}  // namespace mvgsr::tools
