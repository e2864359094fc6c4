// The blend micro-kernel reference of `mvgsr-bench raster`: a plain 3DGS tile loop (every pixel
// of a 16×16 tile walks the tile's whole list front to back until it stops; no projection, no
// sort, no row skipping) on tile data that stays in cache, forward and backward, RGB and alpha.
// It uses the rasterizer's SIMD layer and numerics, so its rate is the ceiling the full
// rasterizer is compared with, counted the same way (ForwardCounters::traversed).
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <vector>

#include "mvgsr/core/parallel.h"
#include "mvgsr/core/random.h"
#include "mvgsr/splat/bench.h"
#include "mvgsr/splat/rasterizer.h"
#include "simd16.h"

namespace mvgsr::splat {

namespace {

constexpr float kLog2eK = 1.4426950408889634f;
constexpr float kCutoff2K = -4.5f * kLog2eK;
constexpr int kSide = 16;
constexpr int kPixels = kSide * kSide;

/// One tile's Gaussians in structure-of-arrays form (the exponent in log2 units, as in the
/// rasterizer: q = a2·dx² + b2·dx·dy + c2·dy², α = min(0.99, 2^(q + log2 o))).
struct KernelTile {
  int n = 0;
  std::vector<float> u, v, a2, b2, c2, lo, r, g, b;
};

KernelTile random_tile(int n, Rng& rng) {
  KernelTile t;
  t.n = n;
  for (auto* a : {&t.u, &t.v, &t.a2, &t.b2, &t.c2, &t.lo, &t.r, &t.g, &t.b})
    a->resize(static_cast<std::size_t>(n) + kSide);
  for (int i = 0; i < n; ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    t.u[k] = static_cast<float>(rng.uniform(-4, 20));
    t.v[k] = static_cast<float>(rng.uniform(-4, 20));
    // Σ = R diag(s1², s2²) Rᵀ, conic = Σ⁻¹.
    const double s1 = rng.uniform(1.5, 8), s2 = rng.uniform(1.5, 8), th = rng.uniform(0, 3.14159);
    const double c = std::cos(th), s = std::sin(th);
    const double xx = c * c * s1 * s1 + s * s * s2 * s2, yy = s * s * s1 * s1 + c * c * s2 * s2;
    const double xy = c * s * (s1 * s1 - s2 * s2);
    const double det = xx * yy - xy * xy;
    t.a2[k] = static_cast<float>(-0.5 * (yy / det) * kLog2eK);
    t.b2[k] = static_cast<float>(-(-xy / det) * kLog2eK);
    t.c2[k] = static_cast<float>(-0.5 * (xx / det) * kLog2eK);
    t.lo[k] = static_cast<float>(std::log2(rng.uniform(0.02, 0.25)));
    t.r[k] = static_cast<float>(rng.uniform(0, 1));
    t.g[k] = static_cast<float>(rng.uniform(0, 1));
    t.b[k] = static_cast<float>(rng.uniform(0, 1));
  }
  return t;
}

/// Per-pixel forward state the backward needs.
struct KernelPixels {
  alignas(64) std::array<float, kPixels> T, last, rgb_r, rgb_g, rgb_b;
};

/// Forward over one tile; returns the (pixel, Gaussian) pairs walked.
std::uint64_t kernel_forward(const KernelTile& t, KernelPixels& px_out) {
  using namespace simd;
  const F px = set1(0.5f) + iota();
  const F max_alpha = set1(kMaxAlpha), min_alpha = set1(kMinAlpha), min_T = set1(kMinTransmittance);
  std::uint64_t walked = 0;
  for (int row = 0; row < kSide; ++row) {
    const float py = static_cast<float>(row) + 0.5f;
    F T = set1(1.0f), cr = zero(), cg = zero(), cb = zero(), last = zero();
    M active = all_lanes();
    int i = 0;
    for (; i < t.n; ++i) {
      const float dy = t.v[i] - py;
      const F dx = set1(t.u[i]) - px;
      const F pw = fmadd(dx, fmadd(dx, set1(t.a2[i]), set1(t.b2[i] * dy)),
                         set1(t.c2[i] * dy * dy + t.lo[i]));
      const M inside = cmp_ge(pw, set1(kCutoff2K + t.lo[i]));
      const F alpha = min(max_alpha, exp2_masked(inside, pw));
      const M valid = mask_and(cmp_ge(inside, alpha, min_alpha), active);
      const F test_T = fnmadd(T, alpha, T);
      const M ok = cmp_ge(valid, test_T, min_T);
      const M stop = mask_andnot(valid, ok);
      const F w = zero_unless(ok, T - test_T);
      T = select(ok, test_T, T);
      cr = fmadd(w, set1(t.r[i]), cr);
      cg = fmadd(w, set1(t.g[i]), cg);
      cb = fmadd(w, set1(t.b[i]), cb);
      last = select(ok, set1(static_cast<float>(i + 1)), last);
      if (!none(stop)) {
        active = mask_andnot(active, stop);
        walked += static_cast<std::uint64_t>(popcount(stop)) * static_cast<std::uint64_t>(i + 1);
        if (none(active)) break;
      }
    }
    walked += static_cast<std::uint64_t>(popcount(active)) * static_cast<std::uint64_t>(t.n);
    const int base = row * kSide;
    store(px_out.T.data() + base, T);
    store(px_out.last.data() + base, last);
    store(px_out.rgb_r.data() + base, cr);
    store(px_out.rgb_g.data() + base, cg);
    store(px_out.rgb_b.data() + base, cb);
  }
  return walked;
}

/// Backward over one tile, Gaussian-major (each Gaussian's sums stay in registers over the rows
/// and are reduced once): ∂L/∂(u, v, conic, opacity, colour) from ∂L/∂RGB and ∂L/∂alpha.
void kernel_backward(const KernelTile& t, const KernelPixels& fwd, const KernelPixels& grad,
                     std::vector<std::array<float, 16>>& out) {
  using namespace simd;
  alignas(64) std::array<float, kPixels> T = fwd.T, A{};
  const F px = set1(0.5f) + iota();
  const F max_alpha = set1(kMaxAlpha), min_alpha = set1(kMinAlpha), one = set1(1.0f);
  float row_last[kSide];
  int nmax = 0;
  for (int row = 0; row < kSide; ++row) {
    float m = 0;
    for (int l = 0; l < kSide; ++l)
      m = std::max(m, fwd.last[static_cast<std::size_t>(row * kSide + l)]);
    row_last[row] = m;
    nmax = std::max(nmax, static_cast<int>(m));
  }
  for (int i = nmax - 1; i >= 0; --i) {
    const float fi = static_cast<float>(i);
    F acc[9];
    for (auto& a : acc) a = zero();
    for (int row = 0; row < kSide; ++row) {
      if (row_last[row] <= fi) continue;
      const int base = row * kSide;
      const float dy = t.v[i] - (static_cast<float>(row) + 0.5f);
      const F dx = set1(t.u[i]) - px;
      const F B = set1(t.b2[i] * dy);
      const F pw = fmadd(dx, fmadd(dx, set1(t.a2[i]), B), set1(t.c2[i] * dy * dy + t.lo[i]));
      const M inside = cmp_ge(cmp_gt(all_lanes(), load(fwd.last.data() + base), set1(fi)), pw,
                              set1(kCutoff2K + t.lo[i]));
      const F og = exp2_masked(inside, pw);
      const F alpha = min(max_alpha, og);
      const M valid = cmp_ge(inside, alpha, min_alpha);
      const F Tv = load(T.data() + base), Av = load(A.data() + base);
      const F Ti = Tv / (one - alpha);
      const F gR = load(grad.rgb_r.data() + base), gG = load(grad.rgb_g.data() + base),
              gB = load(grad.rgb_b.data() + base);
      F gc = fmadd(gR, set1(t.r[i]), load(grad.T.data() + base));  // grad.T holds ∂L/∂alpha
      gc = fmadd(gG, set1(t.g[i]), gc);
      gc = fmadd(gB, set1(t.b[i]), gc);
      const F dog = zero_unless(cmp_lt(valid, og, max_alpha), Ti * (gc - Av));
      const F dpow = dog * og;
      const F tdx = dpow * dx;
      acc[0] = fmadd(tdx, dx, acc[0]);                                   // ∂/∂a2
      acc[1] = fmadd(tdx, set1(dy), acc[1]);                             // ∂/∂b2
      acc[2] = fmadd(dpow, set1(dy * dy), acc[2]);                       // ∂/∂c2
      acc[3] = fmadd(dpow, fmadd(dx, set1(2.0f * t.a2[i]), B), acc[3]);  // ∂/∂u
      acc[4] = fmadd(dpow, fmadd(dx, set1(t.b2[i]), set1(2.0f * t.c2[i] * dy)), acc[4]);  // ∂/∂v
      acc[5] = acc[5] + dpow;  // ∂/∂log2 o
      const F w = zero_unless(valid, alpha * Ti);
      acc[6] = fmadd(w, gR, acc[6]);
      acc[7] = fmadd(w, gG, acc[7]);
      acc[8] = fmadd(w, gB, acc[8]);
      store(T.data() + base, select(valid, Ti, Tv));
      store(A.data() + base, select(valid, fmadd(alpha, gc - Av, Av), Av));
    }
    F full[16];
    for (int k = 0; k < 16; ++k) full[k] = k < 9 ? acc[k] : zero();
    transpose_sum(full, out[static_cast<std::size_t>(i)].data());
  }
}

}  // namespace

Result<KernelReference> run_kernel_reference(const KernelReferenceOptions& o) {
  if (o.threads < 1 || o.entries < 16 || o.tiles < 1 || o.repeats < 1)
    return fail(ErrorCode::kInvalidArgument,
                "kernel reference: threads >= 1, entries >= 16, tiles >= 1, repeats >= 1");
  using Clock = std::chrono::steady_clock;
  const int threads = o.threads;
  // Per thread: its own tiles, pixel state and gradient sums (all in its cache).
  struct ThreadData {
    std::vector<KernelTile> tiles;
    std::vector<KernelPixels> fwd;
    KernelPixels grad;
    std::vector<std::array<float, 16>> sums;
    double checksum = 0;
  };
  std::vector<ThreadData> data(static_cast<std::size_t>(threads));
  for (int th = 0; th < threads; ++th) {
    ThreadData& d = data[static_cast<std::size_t>(th)];
    Rng rng(o.seed + static_cast<std::uint64_t>(th));
    for (int k = 0; k < o.tiles; ++k) d.tiles.push_back(random_tile(o.entries, rng));
    d.fwd.resize(static_cast<std::size_t>(o.tiles));
    for (std::size_t p = 0; p < kPixels; ++p) {
      d.grad.T[p] = static_cast<float>(rng.uniform(-1, 1));
      d.grad.rgb_r[p] = static_cast<float>(rng.uniform(-1, 1));
      d.grad.rgb_g[p] = static_cast<float>(rng.uniform(-1, 1));
      d.grad.rgb_b[p] = static_cast<float>(rng.uniform(-1, 1));
    }
    d.sums.resize(static_cast<std::size_t>(o.entries));
  }
  std::atomic<std::uint64_t> walked{0};
  const auto forward_all = [&](bool count) {
    parallel_for(threads, threads, [&](std::int64_t th) {
      ThreadData& d = data[static_cast<std::size_t>(th)];
      std::uint64_t w = 0;
      for (int rep = 0; rep < o.repeats; ++rep)
        for (int k = 0; k < o.tiles; ++k)
          w += kernel_forward(d.tiles[static_cast<std::size_t>(k)],
                              d.fwd[static_cast<std::size_t>(k)]);
      if (count) walked += w;
    });
  };
  const auto backward_all = [&]() {
    parallel_for(threads, threads, [&](std::int64_t th) {
      ThreadData& d = data[static_cast<std::size_t>(th)];
      for (int rep = 0; rep < o.repeats; ++rep)
        for (int k = 0; k < o.tiles; ++k) {
          kernel_backward(d.tiles[static_cast<std::size_t>(k)], d.fwd[static_cast<std::size_t>(k)],
                          d.grad, d.sums);
          d.checksum += d.sums[0][0];
        }
    });
  };
  forward_all(false);  // warm-up: caches, thread pool
  backward_all();
  std::vector<double> f_ms, b_ms;
  for (int trial = 0; trial < 5; ++trial) {
    walked = 0;
    const auto t0 = Clock::now();
    forward_all(true);
    const auto t1 = Clock::now();
    backward_all();
    const auto t2 = Clock::now();
    f_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    b_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  std::sort(f_ms.begin(), f_ms.end());
  std::sort(b_ms.begin(), b_ms.end());
  KernelReference r;
  r.walked = walked.load();
  r.forward_ms = f_ms[2];
  r.backward_ms = b_ms[2];
  r.forward_rate = static_cast<double>(r.walked) / (r.forward_ms * 1e6);
  r.forward_backward_rate = static_cast<double>(r.walked) / ((r.forward_ms + r.backward_ms) * 1e6);
  double cs = 0;
  for (const auto& d : data) cs += d.checksum;
  r.checksum = cs;
  return r;
}

}  // namespace mvgsr::splat
