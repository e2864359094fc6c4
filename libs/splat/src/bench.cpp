#include "mvgsr/splat/bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>

#include "mvgsr/core/random.h"
#include "mvgsr/splat/cpu_rasterizer.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/splat/surface_gaussians.h"

namespace mvgsr::splat {

namespace {

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

ImageF random_image(int w, int h, int c, std::uint64_t seed) {
  Rng rng(seed);
  ImageF img(w, h, c);
  for (float& v : img.data()) v = static_cast<float>(rng.uniform(-1, 1));
  return img;
}

std::string count_label(std::size_t n) {
  return n % 1000 == 0 ? std::to_string(n / 1000) + "k" : std::to_string(n);
}

std::string maps_label(const RasterBenchRow& r) {
  return r.geometry ? "all" : "rgb+α";
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), f, v);
  return buf;
}

}  // namespace

Result<void> RasterBenchOptions::validate() const {
  const auto bad = [](const char* what) { return fail(ErrorCode::kInvalidArgument, what); };
  if (gaussian_counts.empty() || widths.empty() || threads.empty() || geometry.empty())
    return bad("gaussian counts, widths, threads and map sets must not be empty");
  for (const std::size_t c : gaussian_counts)
    if (c < 1) return bad("gaussian counts must be >= 1");
  for (const int w : widths)
    if (w < 16 || w > 16384) return bad("widths must be 16..16384");
  for (const int t : threads)
    if (t < 1) return bad("thread counts must be >= 1");
  if (repeats < 1) return bad("repeats must be >= 1");
  if (warmup < 0) return bad("warmup must be >= 0");
  if (sh_degree < 0 || sh_degree > 3) return bad("sh_degree must be 0..3");
  if (render_sh_degree < -1 || render_sh_degree > sh_degree)
    return bad("render_sh_degree must be -1..sh_degree");
  if (!(reference_forward > 0) || !(reference_forward_backward > 0))
    return bad("reference figures must be positive");
  return ok();
}

double RasterBenchRow::forward_rate() const {
  return forward_ms > 0 ? static_cast<double>(traversed) / (forward_ms * 1e6) : 0.0;
}

double RasterBenchRow::forward_backward_rate() const {
  const double t = forward_ms + backward_ms;
  return t > 0 ? static_cast<double>(traversed) / (t * 1e6) : 0.0;
}

double RasterBenchRow::forward_evaluation_rate() const {
  return forward_ms > 0 ? static_cast<double>(evaluations) / (forward_ms * 1e6) : 0.0;
}

Result<std::vector<RasterBenchRow>> run_raster_bench(const TriangleMesh& mesh, const Camera& camera,
                                                     const RasterBenchOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  MVGSR_TRY_VOID_CTX(camera.intrinsics.validate(), "benchmark camera");
  std::vector<RasterBenchRow> rows;
  auto rast = MVGSR_TRY(make_rasterizer(Backend::kCpu));
  for (const std::size_t count : options.gaussian_counts) {
    SurfaceGaussianOptions so;
    so.count = count;
    so.seed = options.seed;
    so.sh_degree = options.sh_degree;
    const GaussianSet model = MVGSR_TRY(sample_surface_gaussians(mesh, so));
    for (const int width : options.widths) {
      const int height = static_cast<int>(std::lround(
          static_cast<double>(width) * camera.intrinsics.height / camera.intrinsics.width));
      Camera cam = camera;
      cam.intrinsics = camera.intrinsics.resized(width, height);
      for (const bool geometry : options.geometry) {
        MapGradients mg;
        mg.rgb = random_image(width, height, 3, 1);
        mg.alpha = random_image(width, height, 1, 2);
        if (geometry) {
          mg.normal = random_image(width, height, 3, 3);
          mg.distance = random_image(width, height, 1, 4);
          mg.depth = random_image(width, height, 1, 5);
          mg.expected_depth = random_image(width, height, 1, 6);
        }
        for (const int threads : options.threads) {
          RenderOptions ro;
          ro.threads = threads;
          ro.geometry = geometry;
          ro.sh_degree = options.render_sh_degree;
          ForwardOutput out;
          GaussianGradients grads;
          for (int i = 0; i < options.warmup; ++i) {
            MVGSR_TRY_VOID(rast->forward(model, cam, ro, out));
            MVGSR_TRY_VOID(rast->backward(mg, grads));
          }
          std::vector<double> fwd, bwd, pre, bin, blend, fin, bblend, bred;
          RasterBenchRow row;
          for (int i = 0; i < options.repeats; ++i) {
            const auto t0 = std::chrono::steady_clock::now();
            MVGSR_TRY_VOID(rast->forward(model, cam, ro, out));
            const auto t1 = std::chrono::steady_clock::now();
            MVGSR_TRY_VOID(rast->backward(mg, grads));
            const auto t2 = std::chrono::steady_clock::now();
            fwd.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
            bwd.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
            pre.push_back(out.counters.preprocess_ms);
            bin.push_back(out.counters.binning_ms);
            blend.push_back(out.counters.blend_ms);
            fin.push_back(out.counters.finish_ms);
            bblend.push_back(grads.counters.blend_ms);
            bred.push_back(grads.counters.reduce_ms);
          }
          row.geometry = geometry;
          row.gaussians = count;
          row.width = width;
          row.height = height;
          row.threads = threads;
          row.visible = out.counters.visible;
          row.tile_pairs = out.counters.tile_pairs;
          row.evaluations = out.counters.evaluations;
          row.traversed = out.counters.traversed;
          row.forward_ms = median(fwd);
          row.backward_ms = median(bwd);
          row.preprocess_ms = median(pre);
          row.binning_ms = median(bin);
          row.blend_ms = median(blend);
          row.finish_ms = median(fin);
          row.backward_blend_ms = median(bblend);
          row.backward_reduce_ms = median(bred);
          rows.push_back(row);
        }
      }
    }
  }
  return rows;
}

std::string format_raster_bench(const std::vector<RasterBenchRow>& rows,
                                const RasterBenchOptions& o, const KernelReference* measured) {
  std::string s;
  s += "| Gaussians | image | maps | threads | visible | tile pairs | pairs (M) | forward ms | "
       "backward ms | fwd G pairs/s | fwd ratio | fwd+bwd G pairs/s | fwd+bwd ratio |";
  if (measured) s += " fwd / measured kernel | fwd+bwd / measured kernel |";
  s += "\n|---:|---:|:--|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|";
  if (measured) s += "---:|---:|";
  s += "\n";
  for (const auto& r : rows) {
    s += "| " + count_label(r.gaussians) + " | " + std::to_string(r.width) + "×" +
         std::to_string(r.height) + " | " + maps_label(r) + " | " + std::to_string(r.threads) +
         " | " + std::to_string(r.visible) + " | " + std::to_string(r.tile_pairs) + " | " +
         fmt("%.1f", static_cast<double>(r.traversed) * 1e-6) + " | " + fmt("%.2f", r.forward_ms) +
         " | " + fmt("%.2f", r.backward_ms) + " | " + fmt("%.2f", r.forward_rate()) + " | " +
         fmt("%.2f", r.forward_rate() / o.reference_forward) + " | " +
         fmt("%.2f", r.forward_backward_rate()) + " | " +
         fmt("%.2f", r.forward_backward_rate() / o.reference_forward_backward) + " |";
    if (measured) {
      // Appended piecewise: `" " + std::string` trips GCC 12's -Wrestrict false positive.
      s += ' ';
      s += fmt("%.2f", r.forward_rate() / measured->forward_rate);
      s += " | ";
      s += fmt("%.2f", r.forward_backward_rate() / measured->forward_backward_rate);
      s += " |";
    }
    s += "\n";
  }
  s +=
      "\nPairs = (pixel, Gaussian) pairs a plain 3DGS tile loop walks (every pixel of a tile "
      "visits "
      "the tile's list front to back until it stops), the count a blend micro-kernel's rate is in. "
      "Ratios: to " +
      fmt("%.1f", o.reference_forward) + " G/s forward and " +
      fmt("%.2f", o.reference_forward_backward) +
      " G/s forward+backward (the issue's hand-tuned AVX-512 micro-kernel, 2 threads)";
  if (measured)
    s += ", and to the micro-kernel measured in this run (`run_kernel_reference`: " +
         fmt("%.2f", measured->forward_rate) + " G/s forward, " +
         fmt("%.2f", measured->forward_backward_rate) + " G/s forward+backward)";
  s += ". The kernel skips the tile rows outside each Gaussian's 3σ y-extent, so it computes "
       "fewer exponents than it walks: \"evaluated\" below counts those it computes.\n\n"
       "Stage medians (ms): forward = preprocess + binning + blend + per-Gaussian max weight; "
       "backward = reverse blend + per-Gaussian reduction and chain rule.\n\n";
  s += "| Gaussians | image | maps | threads | preprocess | binning | blend | max weight | bwd "
       "blend | bwd reduce | evaluated (M) | evaluated/s fwd (G) |\n";
  s += "|---:|---:|:--|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& r : rows) {
    s += "| " + count_label(r.gaussians) + " | " + std::to_string(r.width) + "×" +
         std::to_string(r.height) + " | " + maps_label(r) + " | " + std::to_string(r.threads) +
         " | " + fmt("%.2f", r.preprocess_ms) + " | " + fmt("%.2f", r.binning_ms) + " | " +
         fmt("%.2f", r.blend_ms) + " | " + fmt("%.2f", r.finish_ms) + " | " +
         fmt("%.2f", r.backward_blend_ms) + " | " + fmt("%.2f", r.backward_reduce_ms) + " | " +
         fmt("%.1f", static_cast<double>(r.evaluations) * 1e-6) + " | " +
         fmt("%.2f", r.forward_evaluation_rate()) + " |\n";
  }
  return s;
}

}  // namespace mvgsr::splat
