// CPU rasterizer. Forward: SIMD preprocess (16 Gaussians per vector) → depth sort and tile lists
// → per-tile SIMD blend (16 pixels of a tile row per vector). Backward: per-tile reverse traversal
// into (tile, Gaussian) slots → per-Gaussian fixed-order sums → SIMD chain rule to the
// parameters. See cpu_rasterizer.h for the determinism argument.
#include "mvgsr/splat/cpu_rasterizer.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "gaussian_batch.h"
#include "mvgsr/core/parallel.h"
#include "simd16.h"

namespace mvgsr::splat {

namespace {

/// Splits `w` interleaved triples (RGB, normal xyz) of an image row into three planes.
inline void deinterleave3(const float* src, int w, float* a, float* b, float* c) {
  for (int l = 0; l < w; ++l) {
    a[l] = src[3 * l];
    b[l] = src[3 * l + 1];
    c[l] = src[3 * l + 2];
  }
}

using detail::Batch;
using detail::CameraF;
using Clock = std::chrono::steady_clock;

constexpr float kLog2e = 1.4426950408889634f;
/// The 3σ ellipse cut-off, in the log2 units of the stored exponent: −½·9·log2(e).
constexpr float kCutoff2 = -4.5f * kLog2e;
constexpr int kTilePixels = kTileSize * kTileSize;
/// Slack of the opacity bound, in the log2 units of the kernel's exponent: far above the
/// rounding of the exponent (~1e-5) and of the degree-5 exp2 (relative 1.6e-7), so a pixel the
/// kernel would blend is never outside the bound.
constexpr float kBoundSlack = 0.01f;
/// Slack of the per-row interval test in pixels (float rounding of the roots).
constexpr float kRowSlackPx = 0.01f;

/// The Mahalanobis distance² inside which a Gaussian of opacity o can pass the kernel's α test:
/// o·G ≥ 1/255 with G = exp(−½ t) ⇔ t ≤ 2·ln(255·o), capped by the 3σ ellipse (t ≤ 9); ≤ 0 when
/// no pixel can pass (o < 1/255). In log2 units, as the kernel computes it:
/// t = 2·ln 2·(log2 o − log2(1/255) + slack).
inline simd::F bound_t2(const simd::F& opacity) {
  using namespace simd;
  const float ln2 = 0.6931471805599453f;
  const F l2o = log2(max(opacity, set1(1e-30f)));
  return min(set1(9.0f), set1(2.0f * ln2) * (l2o - set1(std::log2(kMinAlpha)) + set1(kBoundSlack)));
}
constexpr int kBatch = simd::kLanes;  // Gaussians per preprocess/chain-rule vector
static_assert(kTileSize == simd::kLanes, "a tile row is one SIMD vector");

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// What the blend kernels read per Gaussian: one 64-byte cache line. The exponent in log2 units
/// is q = a2·dx² + b2·dx·dy + c2·dy² with dx = u − px, dy = v − py (q = −½ dᵀΣ2d⁻¹d · log2 e); the
/// pair is inside the 3σ ellipse when q ≥ kCutoff2, and α = min(0.99, 2^(q + log2 o)).
struct alignas(64) Record {
  float u, v;
  float a2, b2, c2;  // −½·a·log2e, −b·log2e, −½·c·log2e for the conic [[a, b], [b, c]]
  float log2_opacity;  // folded into the exponent: o·G = 2^(exponent + log2 o)
  float r, g, b;
  float nx, ny, nz;
  float dist, depth;
  float ext_y;  // 3σ half-extent in y: rows with |v − py| > ext_y are outside the ellipse
  float pad;    // in a tile's gathered copy: float(entry index + 1), for the last-contributor map
};
static_assert(sizeof(Record) == 64);

/// The per-(tile, Gaussian) backward sums: one vector, one cache line.
struct alignas(64) SlotLine {
  float v[16];
};

/// Slot layout of the per-(tile, Gaussian) backward sums (16 floats, one vector).
enum Slot : int {
  kSdx,
  kSdy,
  kSxx,
  kSxy,
  kSyy,
  kAbsU,
  kAbsV,
  kDog,
  kCr,
  kCg,
  kCb,
  kNx,
  kNy,
  kNz,
  kDist,
  kDepth
};

CameraF to_camera_f(const Camera& camera) {
  CameraF c;
  for (int r = 0; r < 3; ++r) {
    for (int k = 0; k < 3; ++k) c.R[3 * r + k] = static_cast<float>(camera.cam_from_world.R(r, k));
    c.t[r] = static_cast<float>(camera.cam_from_world.t[r]);
  }
  const Vec3 centre = camera.center_in_world();
  for (int r = 0; r < 3; ++r) c.center[r] = static_cast<float>(centre[r]);
  const auto& k = camera.intrinsics;
  c.fx = static_cast<float>(k.fx);
  c.fy = static_cast<float>(k.fy);
  c.cx = static_cast<float>(k.cx);
  c.cy = static_cast<float>(k.cy);
  c.width = k.width;
  c.height = k.height;
  c.lim_x_neg = static_cast<float>((k.cx + 0.15 * k.width) / k.fx);
  c.lim_x_pos = static_cast<float>((k.width - k.cx + 0.15 * k.width) / k.fx);
  c.lim_y_neg = static_cast<float>((k.cy + 0.15 * k.height) / k.fy);
  c.lim_y_pos = static_cast<float>((k.height - k.cy + 0.15 * k.height) / k.fy);
  return c;
}

void ensure_image(ImageF& img, int w, int h, int c) {
  if (img.width() != w || img.height() != h || img.channels() != c || img.empty())
    img = ImageF(w, h, c);
}

/// Splits [0, n) into `chunks` nearly equal ranges; returns the start of chunk c.
std::size_t chunk_begin(std::size_t n, int chunks, int c) {
  return n * static_cast<std::size_t>(c) / static_cast<std::size_t>(chunks);
}

/// Stable LSD radix sort of (key, value) by 32-bit key, parallel over chunks (per-chunk
/// histograms, offsets in digit-major / chunk-minor order). Only the bits in which the keys differ
/// are sorted: the keys are offset by their minimum, and `range` (max − min) decides the passes
/// (1 × ≤ 12 bits, 2 × ≤ 12 bits, or 3 × 11 bits). Camera depths of one view share their top bits,
/// so a frame usually needs 2 passes, not 3. A stable sort has one result, so neither the chunk
/// count nor the pass split changes the output.
void radix_sort(std::vector<std::uint32_t>& keys, std::vector<std::uint32_t>& vals,
                std::vector<std::uint32_t>& tmp_keys, std::vector<std::uint32_t>& tmp_vals,
                std::vector<std::uint32_t>& hist, std::uint32_t min_key, std::uint32_t range,
                int threads) {
  const std::size_t n = keys.size();
  if (n < 2 || range == 0) return;
  tmp_keys.resize(n);
  tmp_vals.resize(n);
  const int bits = 32 - __builtin_clz(range);
  const int passes = bits <= 12 ? 1 : bits <= 24 ? 2 : 3;
  const int digit = (bits + passes - 1) / passes;
  const std::uint32_t buckets = 1u << digit;
  const int chunks = n < 8192 ? 1 : 2 * threads;
  hist.resize(static_cast<std::size_t>(chunks) * buckets);
  for (int pass = 0; pass < passes; ++pass) {
    const int shift = pass * digit;
    const std::uint32_t mask = buckets - 1;
    parallel_for(chunks, threads, [&](std::int64_t c) {
      std::uint32_t* h = &hist[static_cast<std::size_t>(c) * buckets];
      std::fill(h, h + buckets, 0u);
      const std::size_t e = chunk_begin(n, chunks, static_cast<int>(c) + 1);
      for (std::size_t i = chunk_begin(n, chunks, static_cast<int>(c)); i < e; ++i)
        ++h[((keys[i] - min_key) >> shift) & mask];
    });
    std::uint32_t sum = 0;
    for (std::uint32_t d = 0; d < buckets; ++d)
      for (int c = 0; c < chunks; ++c) {
        std::uint32_t& h = hist[static_cast<std::size_t>(c) * buckets + d];
        const std::uint32_t t = h;
        h = sum;
        sum += t;
      }
    parallel_for(chunks, threads, [&](std::int64_t c) {
      std::uint32_t* h = &hist[static_cast<std::size_t>(c) * buckets];
      const std::size_t e = chunk_begin(n, chunks, static_cast<int>(c) + 1);
      for (std::size_t i = chunk_begin(n, chunks, static_cast<int>(c)); i < e; ++i) {
        const std::uint32_t pos = h[((keys[i] - min_key) >> shift) & mask]++;
        tmp_keys[pos] = keys[i];
        tmp_vals[pos] = vals[i];
      }
    });
    keys.swap(tmp_keys);
    vals.swap(tmp_vals);
  }
}

/// Tile rectangle of a Gaussian, inclusive, packed in 64 bits.
struct Rect {
  std::uint16_t x0, y0, x1, y1;
  [[nodiscard]] int width() const { return x1 - x0 + 1; }
};

struct TileGeom {
  int x0, y0;  // first pixel
  int w, h;    // pixels inside the image (≤ 16)
};

/// Per-thread scratch of the tile kernels.
struct TileScratch {
  std::vector<Record> records;      // the tile's records, front to back
  std::vector<std::uint16_t> rows;  // per entry: bit r = tile row r meets the 3σ y-extent
  std::vector<std::uint32_t> list;  // capacity + 16: the entries meeting the current row
  std::vector<float>
      entry_max;  // 16 × capacity: per entry, per column max of T·α (or of T, kObserve)
  // Structure-of-arrays copies for the per-row scalars of the forward kernel (capacity + 16 each).
  std::vector<float> v, b2, c2, lo, row_b, row_c;
  std::size_t capacity = 0;

  void reserve(std::size_t n) {
    if (n <= capacity) return;
    capacity = n;
    records.resize(n);
    rows.resize(n);
    list.resize(n + 16);
    entry_max.resize(16 * n);
    for (auto* a : {&v, &b2, &c2, &lo, &row_b, &row_c}) a->resize(n + 16);
  }
};

/// Copies the records of a tile's Gaussians into the contiguous scratch buffer (they are scattered
/// over the model; the blend loops then stream through L1/L2) and computes each entry's row mask:
/// row r is evaluated iff |v − (y0 + r + ½)| ≤ ext_y (outside that, the row misses the 3σ
/// ellipse) and, with `tight`, iff the row's stretch of the ellipse the entry can blend in
/// (q ≥ max(3σ cut-off, log2(1/255) − log2 o), bound_t2) reaches one of the tile's pixel centres
/// in that row. Forward and backward both use these masks, so they visit the same pairs.
void gather_tile(const Record* records, const std::uint32_t* list, int n, const TileGeom& tg,
                 bool tight, TileScratch& s) {
  using namespace simd;
  constexpr int kAhead = 16;
  for (int i = 0; i < std::min(n, kAhead); ++i) __builtin_prefetch(&records[list[i]]);
  const F row_y = set1(static_cast<float>(tg.y0) + 0.5f) + iota();
  const M rows_in = first_lanes(tg.h);
  // The tile's first and last pixel centre in x, widened by kRowSlackPx.
  const F px_first = set1(static_cast<float>(tg.x0) + 0.5f - kRowSlackPx);
  const F px_last = set1(static_cast<float>(tg.x0 + tg.w) - 0.5f + kRowSlackPx);
  const float log2_min_alpha = std::log2(kMinAlpha);
  for (int i = 0; i < n; ++i) {
    if (i + kAhead < n) __builtin_prefetch(&records[list[i + kAhead]]);
    const Record& r = records[list[i]];
    s.records[i] = r;
    s.records[i].pad = static_cast<float>(i + 1);  // the entry's 1-based index, for `last`
    const F dy = set1(r.v) - row_y;
    M m = cmp_le(rows_in, abs(dy), set1(r.ext_y));
    if (tight && r.a2 < 0.0f) {
      // Per row (dy fixed) the exponent is q(dx) = a2·dx² + (b2·dy)·dx + c2·dy² with a2 < 0,
      // dx = u − px: q ≥ q_min on the interval of dx between the roots of
      // a2·dx² + B·dx + (c2·dy² − q_min), empty where the discriminant is negative.
      const float q_min = std::max(kCutoff2, log2_min_alpha - r.log2_opacity) - kBoundSlack;
      const F B = set1(r.b2) * dy;
      const F disc = fmadd(B, B, set1(-4.0f * r.a2) * fmadd(set1(r.c2), dy * dy, set1(-q_min)));
      const F root = sqrt(max(disc, zero()));
      const F inv = set1(-0.5f / r.a2);  // 1 / (2·|a2|)
      // dx ∈ [(B − root)·inv, (B + root)·inv]; the pixel centres px = u − dx it spans:
      const F px_min = set1(r.u) - (B + root) * inv, px_max = set1(r.u) - (B - root) * inv;
      m = mask_and(m, mask_and(cmp_ge(disc, zero()),
                               mask_and(cmp_ge(px_max, px_first), cmp_le(px_min, px_last))));
    }
    s.rows[i] = static_cast<std::uint16_t>(mask_bits(m));
    s.v[i] = r.v;
    s.b2[i] = r.b2;
    s.c2[i] = r.c2;
    s.lo[i] = r.log2_opacity;
  }
}

/// For one tile row at pixel-centre height py: per entry the row's scalars of the exponent,
/// B = b2·dy and C = c2·dy² + log2 o with dy = v − py, computed 16 entries per vector. The kernels
/// compute the same products in the same order, so forward and backward see the same bits.
void row_scalars(TileScratch& s, int n, float py) {
  using namespace simd;
  for (int i = 0; i < n; i += 16) {
    const F dy = load(&s.v[i]) - set1(py);
    store(&s.row_b[i], load(&s.b2[i]) * dy);
    store(&s.row_c[i], fmadd(load(&s.c2[i]), dy * dy, load(&s.lo[i])));
  }
}

/// Pointers a forward tile kernel writes to.
struct ForwardTileIo {
  const TileScratch* scratch;
  int n;
  float* pair_weight;  // per pair (Gaussian order): max T·α (or T), written at pair_q[entry]
  const std::uint32_t* pair_q;  // n: the pair index (Gaussian order) of each tile entry
  // Tile-major per-pixel state for backward (256 each).
  float* final_T;
  float* last;
  float* inv_den;
  float* pdepth;
  ForwardOutput* out;
  const CameraF* cam;
  Eigen::Vector3f bg;
  // RenderOptions::statistic_ignore (row-major, image width), or null.
  const ImageU8* stat_ignore = nullptr;
  std::uint64_t evaluations = 0;
  std::uint64_t traversed = 0;
};

// kStat: the per-entry statistic of ForwardOutput::max_weight (RenderOptions::max_weights).
// kObserve: it is the transmittance in front of the entry at the pixels it blends into
// (RenderOptions::max_transmittance) instead of T·α. kMaskStat: pixels of io.stat_ignore do not
// count towards it (RenderOptions::statistic_ignore).
template <bool kGeom, bool kStat, bool kObserve, bool kMaskStat>
void forward_tile(const TileGeom& tg, ForwardTileIo& io, TileScratch& scratch) {
  using namespace simd;
  static_assert(kStat || (!kObserve && !kMaskStat));
  const int n = io.n;
  // Per-entry running maximum of T·α, one lane per pixel column (reduced once per tile).
  float* const entry_max = scratch.entry_max.data();
  if constexpr (kStat) std::memset(entry_max, 0, sizeof(float) * 16 * static_cast<std::size_t>(n));
  const F px = set1(static_cast<float>(tg.x0) + 0.5f) + iota();
  const M in_image = first_lanes(tg.w);
  const F max_alpha = set1(kMaxAlpha);
  const F min_alpha = set1(kMinAlpha);
  const F min_T = set1(kMinTransmittance);
  const Record* const rec = scratch.records.data();
  const float* const row_b = scratch.row_b.data();
  const float* const row_c = scratch.row_c.data();
  const CameraF& cam = *io.cam;
  std::uint64_t evals = 0, traversed = 0;
  alignas(64) float o_T[16], o_r[16], o_g[16], o_b[16], o_nx[16], o_ny[16], o_nz[16], o_d[16],
      o_z[16], o_last[16];
  for (int row = 0; row < tg.h; ++row) {
    const float py = static_cast<float>(tg.y0 + row) + 0.5f;
    row_scalars(scratch, n, py);
    F T = set1(1.0f);
    F cr = zero(), cg = zero(), cb = zero();
    F nx = zero(), ny = zero(), nz = zero(), dd = zero(), zz = zero();
    F last = zero();
    M active = in_image;
    M counted = in_image;  // the pixels whose blend weights the statistic takes
    if constexpr (kMaskStat) {
      const std::uint8_t* ig = io.stat_ignore->row(tg.y0 + row).data() + tg.x0;
      std::uint32_t bits = 0;
      for (int l = 0; l < tg.w; ++l) bits |= static_cast<std::uint32_t>(ig[l] == 0) << l;
      counted = mask_from_bits(bits);
    }
    // The row's candidates, front to back.
    std::uint32_t* list = scratch.list.data();
    const int m = compress_indices(scratch.rows.data(), n, row, 1u, list);
    for (int k = 0; k < m; ++k) {
      const int i = static_cast<int>(list[k]);
      const Record& r = rec[i];
      const F dx = set1(r.u) - px;
      // Exponent with log2(o) folded in (see Record); the cut-off moves by the same constant.
      const F pw = fmadd(dx, fmadd(dx, set1(r.a2), set1(row_b[i])), set1(row_c[i]));
      const M inside =
          cmp_ge(pw, set1(kCutoff2 + r.log2_opacity));  // not masked by `active`: off the T chain
      const F alpha = min(max_alpha, exp2_masked(inside, pw));
      const M valid = mask_and(cmp_ge(inside, alpha, min_alpha), active);
      const F test_T = fnmadd(T, alpha, T);
      const M ok = cmp_ge(valid, test_T, min_T);
      const M stop = mask_andnot(valid, ok);
      const F w = zero_unless(ok, T - test_T);  // = T·α, on the add pipe
      [[maybe_unused]] F stat = w;
      if constexpr (kObserve) stat = zero_unless(ok, T);
      if constexpr (kMaskStat) stat = zero_unless(counted, stat);
      T = select(ok, test_T, T);
      cr = fmadd(w, set1(r.r), cr);
      cg = fmadd(w, set1(r.g), cg);
      cb = fmadd(w, set1(r.b), cb);
      if constexpr (kGeom) {
        nx = fmadd(w, set1(r.nx), nx);
        ny = fmadd(w, set1(r.ny), ny);
        nz = fmadd(w, set1(r.nz), nz);
        dd = fmadd(w, set1(r.dist), dd);
        zz = fmadd(w, set1(r.depth), zz);
      }
      last = select(ok, set1(r.pad), last);  // pad holds float(i + 1)
      if constexpr (kStat) {
        float* em = entry_max + 16 * static_cast<std::size_t>(i);
        store(em, max(load(em), stat));
      }
      if (!none(stop)) {  // rare: at most 16 times per row
        active = mask_andnot(active, stop);
        // A stopped pixel evaluated the row's candidates 0..k and traversed the entries 0..i.
        const auto c = static_cast<std::uint64_t>(popcount(stop));
        evals += c * static_cast<std::uint64_t>(k + 1);
        traversed += c * static_cast<std::uint64_t>(i + 1);
        if (none(active)) break;
      }
    }
    // Pixels still active evaluated all the row's candidates and traversed all n entries.
    evals += static_cast<std::uint64_t>(popcount(active)) * static_cast<std::uint64_t>(m);
    traversed += static_cast<std::uint64_t>(popcount(active)) * static_cast<std::uint64_t>(n);
    store(o_T, T);
    store(o_r, cr);
    store(o_g, cg);
    store(o_b, cb);
    store(o_last, last);
    const int base = row * kTileSize;
    std::memcpy(io.final_T + base, o_T, sizeof(o_T));
    std::memcpy(io.last + base, o_last, sizeof(o_last));
    ForwardOutput& out = *io.out;
    const int y = tg.y0 + row;
    float* rgb = out.rgb.row(y).data() + 3 * tg.x0;
    float* alpha = out.alpha.row(y).data() + tg.x0;
    for (int l = 0; l < tg.w; ++l) {
      rgb[3 * l] = o_r[l] + o_T[l] * io.bg[0];
      rgb[3 * l + 1] = o_g[l] + o_T[l] * io.bg[1];
      rgb[3 * l + 2] = o_b[l] + o_T[l] * io.bg[2];
      alpha[l] = 1.0f - o_T[l];
    }
    if constexpr (kGeom) {
      store(o_nx, nx);
      store(o_ny, ny);
      store(o_nz, nz);
      store(o_d, dd);
      store(o_z, zz);
      float* nrm = out.normal.row(y).data() + 3 * tg.x0;
      float* dist = out.distance.row(y).data() + tg.x0;
      float* depth = out.depth.row(y).data() + tg.x0;
      float* ez = out.expected_depth.row(y).data() + tg.x0;
      const float ry = (py - cam.cy) / cam.fy;
      for (int l = 0; l < tg.w; ++l) {
        nrm[3 * l] = o_nx[l];
        nrm[3 * l + 1] = o_ny[l];
        nrm[3 * l + 2] = o_nz[l];
        dist[l] = o_d[l];
        ez[l] = o_z[l];
        const float rx = (static_cast<float>(tg.x0 + l) + 0.5f - cam.cx) / cam.fx;
        const float den = -(o_nx[l] * rx + o_ny[l] * ry + o_nz[l]);
        const bool dok = den > kMinDepthDenominator;
        const float inv = dok ? 1.0f / den : 0.0f;
        depth[l] = dok ? o_d[l] * inv : 0.0f;
        io.inv_den[base + l] = inv;
        io.pdepth[base + l] = depth[l];
      }
    }
  }
  if constexpr (kStat)
    for (int i = 0; i < n; ++i)
      io.pair_weight[io.pair_q[i]] = reduce_max(load(entry_max + 16 * static_cast<std::size_t>(i)));
  io.evaluations = evals;
  io.traversed = traversed;
}

template <bool kGeom>
void forward_tile_dispatch(const RenderOptions& o, const TileGeom& tg, ForwardTileIo& io,
                           TileScratch& scratch) {
  const bool masked = io.stat_ignore != nullptr;
  if (!o.max_weights)
    forward_tile<kGeom, false, false, false>(tg, io, scratch);
  else if (o.max_transmittance)
    masked ? forward_tile<kGeom, true, true, true>(tg, io, scratch)
           : forward_tile<kGeom, true, true, false>(tg, io, scratch);
  else
    masked ? forward_tile<kGeom, true, false, true>(tg, io, scratch)
           : forward_tile<kGeom, true, false, false>(tg, io, scratch);
}

/// Per-pixel inputs of a backward tile kernel (tile-major, 256 each; geometry ones may be null).
struct BackwardTileIo {
  const float* final_T;
  const float* last;
  const float* inv_den;
  const float* pdepth;
  const MapGradients* grads;
  const CameraF* cam;
  Eigen::Vector3f bg;
  SlotLine* slots;              // per pair (Gaussian order), written at pair_q[entry]
  const std::uint32_t* pair_q;  // per tile entry
  int n;                        // tile entries
};

// kAbs: the two sums of GaussianGradients::mean2d_abs (RenderOptions::abs_gradients); without
// them they stay zero and every other sum keeps its bits.
template <bool kGeom, bool kAbs>
void backward_tile(const TileGeom& tg, BackwardTileIo& io, const TileScratch& scratch) {
  using namespace simd;
  alignas(64) float T[kTilePixels], A[kTilePixels], L[kTilePixels];
  alignas(64) float Gr[kTilePixels], Gg[kTilePixels], Gb[kTilePixels], Ga[kTilePixels];
  alignas(64) float Gnx[kTilePixels], Gny[kTilePixels], Gnz[kTilePixels], Gd[kTilePixels],
      Gz[kTilePixels];
  float row_last[kTileSize];
  const MapGradients& mg = *io.grads;
  const CameraF& cam = *io.cam;
  int nmax = 0;
  std::memcpy(T, io.final_T, sizeof(T));
  std::memset(L, 0, sizeof(L));
  for (float* g : {Gr, Gg, Gb, Ga, Gnx, Gny, Gnz, Gd, Gz})
    std::memset(g, 0, sizeof(float) * kTilePixels);
  const float bg0 = io.bg[0], bg1 = io.bg[1], bg2 = io.bg[2];
  for (int row = 0; row < kTileSize; ++row) {
    float rl = 0;
    const int base = row * kTileSize;
    if (row < tg.h) {
      const int y = tg.y0 + row;
      const int w = tg.w;
      for (int l = 0; l < w; ++l) L[base + l] = io.last[base + l];
      if (!mg.rgb.empty()) {
        deinterleave3(mg.rgb.row(y).data() + 3 * tg.x0, w, Gr + base, Gg + base, Gb + base);
      }
      if (!mg.alpha.empty())
        std::memcpy(Ga + base, mg.alpha.row(y).data() + tg.x0, sizeof(float) * w);
      if constexpr (kGeom) {
        if (!mg.normal.empty()) {
          deinterleave3(mg.normal.row(y).data() + 3 * tg.x0, w, Gnx + base, Gny + base, Gnz + base);
        }
        if (!mg.distance.empty())
          std::memcpy(Gd + base, mg.distance.row(y).data() + tg.x0, sizeof(float) * w);
        if (!mg.expected_depth.empty())
          std::memcpy(Gz + base, mg.expected_depth.row(y).data() + tg.x0, sizeof(float) * w);
        if (!mg.depth.empty()) {
          // depth = D / den, den = −N·r: ∂/∂D = 1/den, ∂/∂N = depth/den · r.
          const float* src = mg.depth.row(y).data() + tg.x0;
          const float ry = (static_cast<float>(y) + 0.5f - cam.cy) / cam.fy;
          for (int l = 0; l < w; ++l) {
            const int p = base + l;
            const float g = src[l];
            const float inv = io.inv_den[p];
            const float sc = g * io.pdepth[p] * inv;
            const float rx = (static_cast<float>(tg.x0 + l) + 0.5f - cam.cx) / cam.fx;
            Gd[p] += g * inv;
            Gnx[p] += sc * rx;
            Gny[p] += sc * ry;
            Gnz[p] += sc;
          }
        }
      }
      for (int l = 0; l < w; ++l) rl = std::max(rl, L[base + l]);
    }
    for (int l = 0; l < kTileSize; ++l)
      A[base + l] = Gr[base + l] * bg0 + Gg[base + l] * bg1 + Gb[base + l] * bg2;
    row_last[row] = rl;
    nmax = std::max(nmax, static_cast<int>(rl));
  }

  const F px = set1(static_cast<float>(tg.x0) + 0.5f) + iota();
  const F row_y = set1(static_cast<float>(tg.y0) + 0.5f) + iota();
  const F max_alpha = set1(kMaxAlpha);
  const F min_alpha = set1(kMinAlpha);
  const F one = set1(1.0f);
  const Record* const rec = scratch.records.data();
  for (int i = nmax - 1; i >= 0; --i) {
    const Record& r = rec[i];
    float* slot = io.slots[io.pair_q[i]].v;
    const float fi = static_cast<float>(i);
    const F inv_opacity = set1(std::exp2(-r.log2_opacity));
    // The forward's row scalars for this entry, all 16 rows at once (same products and order as
    // row_scalars, so the exponent and every decision match bit for bit).
    alignas(64) float rb[16], rc[16];
    {
      const F dyv = set1(r.v) - row_y;
      store(rb, set1(r.b2) * dyv);
      store(rc, fmadd(set1(r.c2), dyv * dyv, set1(r.log2_opacity)));
    }
    unsigned bits = scratch.rows[i];
    F acc[16];
    bool touched = false;
    while (bits) {
      const int row = __builtin_ctz(bits);
      bits &= bits - 1;
      if (row_last[row] <= fi) continue;
      const float py = static_cast<float>(tg.y0 + row) + 0.5f;
      const float dy = r.v - py;
      const int base = row * kTileSize;
      const F Lv = load(L + base);
      const F dx = set1(r.u) - px;
      // Exactly the forward's exponent and decisions (see forward_tile).
      const F pw = fmadd(dx, fmadd(dx, set1(r.a2), set1(rb[row])), set1(rc[row]));
      const M inside =
          cmp_ge(cmp_gt(all_lanes(), Lv, set1(fi)), pw, set1(kCutoff2 + r.log2_opacity));
      if (none(inside)) continue;
      const F og = exp2_masked(inside, pw);  // o·G
      const F G = og * inv_opacity;
      const F alpha = min(max_alpha, og);
      const M valid = cmp_ge(inside, alpha, min_alpha);
      if (none(valid)) continue;
      if (!touched) {
        for (auto& a : acc) a = zero();
        touched = true;
      }
      const F Tv = load(T + base);
      const F Av = load(A + base);
      const F Ti = Tv / (one - alpha);
      const F gR = load(Gr + base), gG = load(Gg + base), gB = load(Gb + base);
      F gc = fmadd(gR, set1(r.r), load(Ga + base));
      gc = fmadd(gG, set1(r.g), gc);
      gc = fmadd(gB, set1(r.b), gc);
      F gNx, gNy, gNz, gD, gZ;
      if constexpr (kGeom) {
        gNx = load(Gnx + base);
        gNy = load(Gny + base);
        gNz = load(Gnz + base);
        gD = load(Gd + base);
        gZ = load(Gz + base);
        gc = fmadd(gNx, set1(r.nx), gc);
        gc = fmadd(gNy, set1(r.ny), gc);
        gc = fmadd(gNz, set1(r.nz), gc);
        gc = fmadd(gD, set1(r.dist), gc);
        gc = fmadd(gZ, set1(r.depth), gc);
      }
      const F dalpha = Ti * (gc - Av);
      const F dog = zero_unless(cmp_lt(valid, og, max_alpha), dalpha);
      const F dpow = dog * og;  // ∂L/∂power (natural units): ∂G/∂power = G
      const F dyv = set1(dy);
      const F t = dpow * dx;
      acc[kSdx] = acc[kSdx] + t;
      acc[kSdy] = fmadd(dpow, dyv, acc[kSdy]);
      acc[kSxx] = fmadd(t, dx, acc[kSxx]);
      acc[kSxy] = fmadd(t, dyv, acc[kSxy]);
      acc[kSyy] = fmadd(dpow, set1(dy * dy), acc[kSyy]);
      if constexpr (kAbs) {
        acc[kAbsU] = acc[kAbsU] + abs(dpow * fmadd(dx, set1(2.0f * r.a2), set1(rb[row])));
        acc[kAbsV] = acc[kAbsV] + abs(dpow * fmadd(dx, set1(r.b2), set1(2.0f * r.c2 * dy)));
      }
      acc[kDog] = fmadd(dog, G, acc[kDog]);
      const F w = zero_unless(valid, alpha * Ti);
      acc[kCr] = fmadd(w, gR, acc[kCr]);
      acc[kCg] = fmadd(w, gG, acc[kCg]);
      acc[kCb] = fmadd(w, gB, acc[kCb]);
      if constexpr (kGeom) {
        acc[kNx] = fmadd(w, gNx, acc[kNx]);
        acc[kNy] = fmadd(w, gNy, acc[kNy]);
        acc[kNz] = fmadd(w, gNz, acc[kNz]);
        acc[kDist] = fmadd(w, gD, acc[kDist]);
        acc[kDepth] = fmadd(w, gZ, acc[kDepth]);
      }
      store(T + base, select(valid, Ti, Tv));
      store(A + base, select(valid, fmadd(alpha, gc - Av, Av), Av));
    }
    if (touched) {
      alignas(64) float sum[16];
      transpose_sum(acc, sum);
      stream(slot, load(sum));
    } else {
      stream(slot, zero());
    }
  }
  // Entries behind every pixel's last contributor get zero sums.
  for (int i = nmax; i < io.n; ++i) stream(io.slots[io.pair_q[i]].v, zero());
  stream_fence();
}

}  // namespace

struct CpuRasterizer::Workspace {
  // State of the last forward, for backward.
  bool have_forward = false;
  bool tight_bounds = true;  // the forward's RenderOptions::tight_bounds, for its backward
  const GaussianSet* model = nullptr;
  std::size_t model_size = 0;
  CameraF cam{};
  RenderOptions options;
  int degree = 0;
  int width = 0, height = 0, tiles_x = 0, tiles_y = 0;

  // Per Gaussian (model order).
  std::vector<Record> records;
  std::vector<Rect> rects;                 // tile rectangle (valid when tile_counts > 0)
  std::vector<std::uint32_t> tile_counts;  // tiles covered (0: not visible)
  std::vector<std::uint32_t> depth_keys;   // float bits of camera z
  std::vector<std::uint32_t> pair_offset;  // n + 1: first pair (Gaussian order) of each Gaussian
  // Per visible Gaussian, in depth order.
  std::vector<std::uint32_t> sort_keys, sort_vals, tmp_keys, tmp_vals;
  // Tiles and pairs.
  std::vector<Rect> sorted_rects;              // per visible Gaussian, depth order
  std::vector<std::uint32_t> sorted_q;         // per visible Gaussian, depth order: its first pair
  std::vector<std::uint32_t> tile_start;       // tiles + 1
  std::vector<std::uint32_t> hist;             // radix sort: chunks × buckets
  std::vector<std::uint32_t> tile_hist;        // chunks × tiles: counts, then write cursors
  std::vector<std::uint64_t> chunk_counts;     // 2 × (chunks + 1): visible and pair prefix sums
  std::vector<std::uint32_t> chunk_key_range;  // 2 × chunks: min and max depth key
  std::vector<std::uint32_t> tile_list;        // pairs: Gaussian index, per tile front to back
  // Pairs are numbered in Gaussian order (Gaussian g owns [pair_offset[g], pair_offset[g + 1]),
  // its tiles row-major), so per-Gaussian sums read them sequentially in a fixed order.
  std::vector<std::uint32_t> pair_q;  // pairs, tile_list order: the pair's Gaussian-order index
  std::vector<float> pair_weight;     // pairs (Gaussian order): max T·α per (tile, Gaussian)
  std::vector<SlotLine> pair_slots;   // pairs (Gaussian order): backward sums
  std::vector<std::uint64_t> tile_evals, tile_traversed;
  std::vector<TileScratch> scratch;  // per thread
  // Tile-major per-pixel state (tiles × 256).
  std::vector<float> final_T, last, inv_den, pdepth;

  /// Sizes each thread's scratch for the longest tile list (grows only).
  void prepare_scratch(int threads, int num_tiles) {
    std::size_t longest = 1;
    for (int t = 0; t < num_tiles; ++t)
      longest = std::max<std::size_t>(longest, tile_start[t + 1] - tile_start[t]);
    if (scratch.size() < static_cast<std::size_t>(threads))
      scratch.resize(static_cast<std::size_t>(threads));
    for (auto& s : scratch) s.reserve(longest);
  }
};

CpuRasterizer::CpuRasterizer() : ws_(std::make_unique<Workspace>()) {}
CpuRasterizer::~CpuRasterizer() = default;

const char* CpuRasterizer::kernel_isa() {
  return simd::kIsa;
}

namespace {

Result<void> check_model(const GaussianSet& m) {
  const std::size_t n = m.size();
  if (m.sh_degree < 0 || m.sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument,
                "model SH degree must be 0..3, got " + std::to_string(m.sh_degree));
  if (m.means.size() != 3 * n || m.log_scales.size() != 3 * n || m.quats.size() != 4 * n ||
      m.sh.size() != n * static_cast<std::size_t>(m.coeffs()) * 3)
    return fail(ErrorCode::kInconsistent, "Gaussian arrays disagree in size (means " +
                                              std::to_string(m.means.size()) + ", opacities " +
                                              std::to_string(n) + ")");
  if (n >= std::numeric_limits<std::uint32_t>::max() / 2)
    return fail(ErrorCode::kInvalidArgument, "too many Gaussians");
  return ok();
}

Result<void> check_map(const ImageF& img, int w, int h, int c, const char* name) {
  if (img.empty()) return ok();
  if (img.width() != w || img.height() != h || img.channels() != c)
    return fail(ErrorCode::kInconsistent,
                std::string("gradient of ") + name + " is " + std::to_string(img.width()) + "x" +
                    std::to_string(img.height()) + "x" + std::to_string(img.channels()) +
                    ", expected " + std::to_string(w) + "x" + std::to_string(h) + "x" +
                    std::to_string(c));
  return ok();
}

/// Stores lanes [0, count) of x, y, z as consecutive triples at p.
void store_stride3(float* p, int count, const simd::F& x, const simd::F& y, const simd::F& z) {
  alignas(64) float a[16], b[16], c[16];
  simd::store(a, x);
  simd::store(b, y);
  simd::store(c, z);
  for (int l = 0; l < count; ++l) {
    p[3 * l] = a[l];
    p[3 * l + 1] = b[l];
    p[3 * l + 2] = c[l];
  }
}

}  // namespace

Result<void> CpuRasterizer::forward(const GaussianSet& model, const Camera& camera,
                                    const RenderOptions& options, ForwardOutput& out) {
  using namespace simd;
  MVGSR_TRY_VOID_CTX(camera.intrinsics.validate(), "camera");
  MVGSR_TRY_VOID_CTX(options.validate(camera.intrinsics.width, camera.intrinsics.height),
                     "render options");
  MVGSR_TRY_VOID(check_model(model));
  const int degree = options.sh_degree < 0 ? model.sh_degree : options.sh_degree;
  if (degree > model.sh_degree)
    return fail(ErrorCode::kInvalidArgument, "active SH degree " + std::to_string(degree) +
                                                 " exceeds the model's " +
                                                 std::to_string(model.sh_degree));
  if (camera.intrinsics.width > 65535 || camera.intrinsics.height > 65535)
    return fail(ErrorCode::kInvalidArgument, "image too large for the tile rectangles");
  Workspace& ws = *ws_;
  ws.have_forward = false;
  ws.tight_bounds = options.tight_bounds;
  const int threads = resolve_threads(options.threads);
  const std::size_t n = model.size();
  const int W = camera.intrinsics.width, H = camera.intrinsics.height;
  const int tiles_x = (W + kTileSize - 1) / kTileSize, tiles_y = (H + kTileSize - 1) / kTileSize;
  const int num_tiles = tiles_x * tiles_y;
  const CameraF cam = to_camera_f(camera);
  const bool geom = options.geometry;

  // Outputs.
  ensure_image(out.rgb, W, H, 3);
  ensure_image(out.alpha, W, H, 1);
  if (geom) {
    ensure_image(out.normal, W, H, 3);
    ensure_image(out.distance, W, H, 1);
    ensure_image(out.depth, W, H, 1);
    ensure_image(out.expected_depth, W, H, 1);
  } else {
    out.normal = {};
    out.distance = {};
    out.depth = {};
    out.expected_depth = {};
  }
  out.radius.resize(n);
  out.visible.resize(n);
  const bool stat = options.max_weights;
  if (stat)
    out.max_weight.resize(n);
  else
    out.max_weight.clear();
  out.counters = {};

  // 1. Preprocess, 16 Gaussians per vector.
  auto t0 = Clock::now();
  ws.records.resize(n);
  ws.rects.resize(n);
  ws.tile_counts.resize(n);
  ws.depth_keys.resize(n);
  ws.pair_offset.resize(n + 1);
  const float near_plane = options.near_plane;
  const bool tight = options.tight_bounds;
  const std::size_t batches = (n + kBatch - 1) / kBatch;
  constexpr std::size_t kBatchesPerTask = 64;
  parallel_for(
      static_cast<std::int64_t>((batches + kBatchesPerTask - 1) / kBatchesPerTask), threads,
      [&](std::int64_t task) {
        const std::size_t b_end =
            std::min(batches, static_cast<std::size_t>(task + 1) * kBatchesPerTask);
        Batch b;
        for (std::size_t bi = static_cast<std::size_t>(task) * kBatchesPerTask; bi < b_end; ++bi) {
          const std::size_t i0 = bi * kBatch;
          const int count = static_cast<int>(std::min<std::size_t>(kBatch, n - i0));
          detail::project_geometry(model, i0, count, cam, near_plane, b);
          // 3σ box in pixels and 3DGS's radius.
          const F ex = set1(3.0f) * sqrt(b.A), ey = set1(3.0f) * sqrt(b.C);
          const F lo_w = set1(-1.0f), hi_w = set1(static_cast<float>(W)),
                  hi_h = set1(static_cast<float>(H));
          const F half = set1(0.5f);
          const F x_lo = ceil(min(max(b.u - ex - half, lo_w), hi_w));
          const F x_hi = floor(min(max(b.u + ex - half, lo_w), hi_w));
          const F y_lo = ceil(min(max(b.v - ey - half, lo_w), hi_h));
          const F y_hi = floor(min(max(b.v + ey - half, lo_w), hi_h));
          // The binned box: the 3σ one, or with tight_bounds the tight box of the pixels
          // whose α can pass the 1/255 test (t = bound_t2 of the Mahalanobis distance²).
          F bx = ex, by = ey;
          M reach = all_lanes();
          if (tight) {
            const F t = bound_t2(b.opacity);
            reach = cmp_gt(t, zero());
            const F tt = max(t, zero());
            bx = sqrt(tt * b.A), by = sqrt(tt * b.C);
          }
          const F bx_lo = ceil(min(max(b.u - bx - half, lo_w), hi_w));
          const F bx_hi = floor(min(max(b.u + bx - half, lo_w), hi_w));
          const F by_lo = ceil(min(max(b.v - by - half, lo_w), hi_h));
          const F by_hi = floor(min(max(b.v + by - half, lo_w), hi_h));
          const F det = b.A * b.C - b.B * b.B;
          const F mid = half * (b.A + b.C);
          const F lambda1 = mid + sqrt(max(set1(0.1f), mid * mid - det));
          const F radius = ceil(set1(3.0f) * sqrt(lambda1));
          alignas(64) float a_xlo[16], a_xhi[16], a_ylo[16], a_yhi[16], a_rad[16], a_tz[16];
          alignas(64) float a_bxlo[16], a_bxhi[16], a_bylo[16], a_byhi[16];
          store(a_xlo, x_lo);
          store(a_xhi, x_hi);
          store(a_ylo, y_lo);
          store(a_yhi, y_hi);
          store(a_bxlo, bx_lo);
          store(a_bxhi, bx_hi);
          store(a_bylo, by_lo);
          store(a_byhi, by_hi);
          store(a_rad, radius);
          store(a_tz, b.tz);
          // The footprint of each lane first; a batch with no Gaussian on the image (about half
          // of them in a spatially sorted model) skips the colour and the records.
          std::uint32_t on_image = 0;
          for (int l = 0; l < count; ++l) {
            const std::size_t i = i0 + static_cast<std::size_t>(l);
            ws.tile_counts[i] = 0;
            out.radius[i] = 0;
            out.visible[i] = 0;
            if (stat) out.max_weight[i] = 0;
            if (!lane_set(b.valid, l)) continue;
            const int xl = std::max(0, static_cast<int>(a_xlo[l])),
                      xh = std::min(W - 1, static_cast<int>(a_xhi[l]));
            const int yl = std::max(0, static_cast<int>(a_ylo[l])),
                      yh = std::min(H - 1, static_cast<int>(a_yhi[l]));
            if (xl > xh || yl > yh) continue;
            // Visible (and its radius) by the 3σ box whatever the binned box: the trainer's
            // statistics and regularisers read them.
            out.radius[i] = a_rad[l];
            out.visible[i] = 1;
            const int bxl = std::max(0, static_cast<int>(a_bxlo[l])),
                      bxh = std::min(W - 1, static_cast<int>(a_bxhi[l]));
            const int byl = std::max(0, static_cast<int>(a_bylo[l])),
                      byh = std::min(H - 1, static_cast<int>(a_byhi[l]));
            if (!lane_set(reach, l) || bxl > bxh || byl > byh) continue;  // no pixel to blend
            const Rect rc{static_cast<std::uint16_t>(bxl / kTileSize),
                          static_cast<std::uint16_t>(byl / kTileSize),
                          static_cast<std::uint16_t>(bxh / kTileSize),
                          static_cast<std::uint16_t>(byh / kTileSize)};
            ws.rects[i] = rc;
            ws.tile_counts[i] = static_cast<std::uint32_t>(rc.width() * (rc.y1 - rc.y0 + 1));
            std::memcpy(&ws.depth_keys[i], &a_tz[l], sizeof(float));
            on_image |= 1u << l;
          }
          if (on_image == 0) continue;
          detail::project_colour(model, i0, count, cam, degree, b);
          // Records: 16 fields × 16 lanes, transposed into one cache line per Gaussian.
          const F l2e = set1(kLog2e);
          const F log2_opacity = log2(max(b.opacity, set1(1e-30f)));
          F rec[16] = {b.u,
                       b.v,
                       -(half * b.ca * l2e),
                       -(b.cb * l2e),
                       -(half * b.cc * l2e),
                       log2_opacity,
                       b.color[0],
                       b.color[1],
                       b.color[2],
                       b.n[0],
                       b.n[1],
                       b.n[2],
                       b.dist,
                       b.tz,
                       by,
                       zero()};
          transpose16(rec);
          for (int l = 0; l < count; ++l) {
            if ((on_image >> l & 1u) == 0) continue;
            alignas(64) float line[16];
            store(line, rec[l]);
            std::memcpy(&ws.records[i0 + static_cast<std::size_t>(l)], line, sizeof(Record));
          }
        }
      },
      1);
  out.counters.preprocess_ms = ms_since(t0);

  // 2. Depth order and tile lists.
  t0 = Clock::now();
  // (a) Visible Gaussians in model order, and pair numbering in Gaussian order. All steps are
  // chunked for threads; every array they produce is independent of the chunk count.
  const int chunks = n < 8192 ? 1 : 2 * threads;
  ws.chunk_counts.assign(2 * static_cast<std::size_t>(chunks) + 2, 0);
  ws.chunk_key_range.assign(2 * static_cast<std::size_t>(chunks), 0);
  parallel_for(chunks, threads, [&](std::int64_t c) {
    std::uint64_t vis = 0, pr = 0;
    std::uint32_t kmin = std::numeric_limits<std::uint32_t>::max(), kmax = 0;
    const std::size_t e = chunk_begin(n, chunks, static_cast<int>(c) + 1);
    for (std::size_t i = chunk_begin(n, chunks, static_cast<int>(c)); i < e; ++i) {
      const std::uint32_t tc = ws.tile_counts[i];
      vis += tc != 0;
      pr += tc;
      const std::uint32_t k = ws.depth_keys[i];
      kmin = tc != 0 ? std::min(kmin, k) : kmin;
      kmax = tc != 0 ? std::max(kmax, k) : kmax;
    }
    ws.chunk_counts[2 * static_cast<std::size_t>(c) + 2] = vis;
    ws.chunk_counts[2 * static_cast<std::size_t>(c) + 3] = pr;
    ws.chunk_key_range[2 * static_cast<std::size_t>(c)] = kmin;
    ws.chunk_key_range[2 * static_cast<std::size_t>(c) + 1] = kmax;
  });
  std::uint32_t key_min = std::numeric_limits<std::uint32_t>::max(), key_max = 0;
  for (int c = 0; c < chunks; ++c) {
    ws.chunk_counts[2 * static_cast<std::size_t>(c) + 2] +=
        ws.chunk_counts[2 * static_cast<std::size_t>(c)];
    ws.chunk_counts[2 * static_cast<std::size_t>(c) + 3] +=
        ws.chunk_counts[2 * static_cast<std::size_t>(c) + 1];
    key_min = std::min(key_min, ws.chunk_key_range[2 * static_cast<std::size_t>(c)]);
    key_max = std::max(key_max, ws.chunk_key_range[2 * static_cast<std::size_t>(c) + 1]);
  }
  const std::size_t visible = ws.chunk_counts[2 * static_cast<std::size_t>(chunks)];
  const std::uint64_t pairs = ws.chunk_counts[2 * static_cast<std::size_t>(chunks) + 1];
  if (pairs >= std::numeric_limits<std::uint32_t>::max())
    return fail(ErrorCode::kInvalidArgument, "too many (tile, Gaussian) pairs");
  ws.sort_keys.resize(visible);
  ws.sort_vals.resize(visible);
  parallel_for(chunks, threads, [&](std::int64_t c) {
    std::uint64_t vis = ws.chunk_counts[2 * static_cast<std::size_t>(c)];
    std::uint64_t pr = ws.chunk_counts[2 * static_cast<std::size_t>(c) + 1];
    const std::size_t e = chunk_begin(n, chunks, static_cast<int>(c) + 1);
    for (std::size_t i = chunk_begin(n, chunks, static_cast<int>(c)); i < e; ++i) {
      ws.pair_offset[i] = static_cast<std::uint32_t>(pr);
      if (ws.tile_counts[i] == 0) continue;
      pr += ws.tile_counts[i];
      ws.sort_keys[vis] = ws.depth_keys[i];
      ws.sort_vals[vis] = static_cast<std::uint32_t>(i);
      ++vis;
    }
  });
  ws.pair_offset[n] = static_cast<std::uint32_t>(pairs);
  out.counters.tile_pairs = pairs;
  out.counters.visible = static_cast<std::uint32_t>(visible);
  // (b) Front-to-back order (stable: equal depths keep model order).
  radix_sort(ws.sort_keys, ws.sort_vals, ws.tmp_keys, ws.tmp_vals, ws.hist, key_min,
             visible == 0 ? 0 : key_max - key_min, threads);
  ws.sorted_rects.resize(visible);
  ws.sorted_q.resize(visible);
  // (c) Per-chunk tile histograms of the sorted sequence, then each chunk's write cursors.
  const int tchunks = visible < 8192 ? 1 : 2 * threads;
  const std::size_t T = static_cast<std::size_t>(num_tiles);
  ws.tile_hist.assign(static_cast<std::size_t>(tchunks) * T, 0);
  parallel_for(tchunks, threads, [&](std::int64_t c) {
    std::uint32_t* h = &ws.tile_hist[static_cast<std::size_t>(c) * T];
    const std::size_t e = chunk_begin(visible, tchunks, static_cast<int>(c) + 1);
    for (std::size_t j = chunk_begin(visible, tchunks, static_cast<int>(c)); j < e; ++j) {
      if (j + 16 < e) {
        __builtin_prefetch(&ws.rects[ws.sort_vals[j + 16]]);
        __builtin_prefetch(&ws.pair_offset[ws.sort_vals[j + 16]]);
      }
      const std::uint32_t g = ws.sort_vals[j];
      const Rect rc = ws.rects[g];
      ws.sorted_rects[j] = rc;
      ws.sorted_q[j] = ws.pair_offset[g];
      for (int ty = rc.y0; ty <= rc.y1; ++ty)
        for (int tx = rc.x0; tx <= rc.x1; ++tx) ++h[static_cast<std::size_t>(ty * tiles_x + tx)];
    }
  });
  ws.tile_start.resize(T + 1);
  std::uint32_t sum = 0;
  for (std::size_t t = 0; t < T; ++t) {
    ws.tile_start[t] = sum;
    for (int c = 0; c < tchunks; ++c) {
      std::uint32_t& h = ws.tile_hist[static_cast<std::size_t>(c) * T + t];
      const std::uint32_t v = h;
      h = sum;
      sum += v;
    }
  }
  ws.tile_start[T] = sum;
  // (d) Scatter into the tile lists, front to back within each tile; a Gaussian's pairs are
  // numbered over its rectangle, row-major.
  ws.tile_list.resize(pairs);
  ws.pair_q.resize(pairs);
  parallel_for(tchunks, threads, [&](std::int64_t c) {
    std::uint32_t* cursor = &ws.tile_hist[static_cast<std::size_t>(c) * T];
    const std::size_t e = chunk_begin(visible, tchunks, static_cast<int>(c) + 1);
    for (std::size_t j = chunk_begin(visible, tchunks, static_cast<int>(c)); j < e; ++j) {
      const std::uint32_t g = ws.sort_vals[j];
      const Rect rc = ws.sorted_rects[j];
      std::uint32_t q = ws.sorted_q[j];
      for (int ty = rc.y0; ty <= rc.y1; ++ty)
        for (int tx = rc.x0; tx <= rc.x1; ++tx) {
          const std::uint32_t pos = cursor[static_cast<std::size_t>(ty * tiles_x + tx)]++;
          ws.tile_list[pos] = g;
          ws.pair_q[pos] = q++;
        }
    }
  });
  out.counters.binning_ms = ms_since(t0);

  // 3. Blend.
  t0 = Clock::now();
  const std::size_t state_size = static_cast<std::size_t>(num_tiles) * kTilePixels;
  if (stat) ws.pair_weight.resize(pairs);
  ws.final_T.resize(state_size);
  ws.last.resize(state_size);
  if (geom) {
    ws.inv_den.resize(state_size);
    ws.pdepth.resize(state_size);
  }
  ws.tile_evals.resize(static_cast<std::size_t>(num_tiles));
  ws.tile_traversed.resize(static_cast<std::size_t>(num_tiles));
  ws.prepare_scratch(threads, num_tiles);
  parallel_for(
      num_tiles, threads,
      [&](std::int64_t t) {
        const int tx = static_cast<int>(t % tiles_x), ty = static_cast<int>(t / tiles_x);
        const TileGeom tg{tx * kTileSize, ty * kTileSize, std::min(kTileSize, W - tx * kTileSize),
                          std::min(kTileSize, H - ty * kTileSize)};
        const std::uint32_t start = ws.tile_start[static_cast<std::size_t>(t)];
        const std::uint32_t end = ws.tile_start[static_cast<std::size_t>(t) + 1];
        const int count = static_cast<int>(end - start);
        const std::size_t st = static_cast<std::size_t>(t) * kTilePixels;
        TileScratch& scratch = ws.scratch[static_cast<std::size_t>(omp_get_thread_num())];
        gather_tile(ws.records.data(), ws.tile_list.data() + start, count, tg, ws.tight_bounds,
                    scratch);
        ForwardTileIo io{&scratch,
                         count,
                         ws.pair_weight.data(),
                         ws.pair_q.data() + start,
                         ws.final_T.data() + st,
                         ws.last.data() + st,
                         geom ? ws.inv_den.data() + st : nullptr,
                         geom ? ws.pdepth.data() + st : nullptr,
                         &out,
                         &cam,
                         options.background};
        // Pixels of the tile outside the image keep T = 1 and last = 0.
        std::fill(io.final_T, io.final_T + kTilePixels, 1.0f);
        std::fill(io.last, io.last + kTilePixels, 0.0f);
        io.stat_ignore = options.statistic_ignore;
        if (geom)
          forward_tile_dispatch<true>(options, tg, io, scratch);
        else
          forward_tile_dispatch<false>(options, tg, io, scratch);
        ws.tile_evals[static_cast<std::size_t>(t)] = io.evaluations;
        ws.tile_traversed[static_cast<std::size_t>(t)] = io.traversed;
      },
      1);
  for (int t = 0; t < num_tiles; ++t) {
    out.counters.evaluations += ws.tile_evals[static_cast<std::size_t>(t)];
    out.counters.traversed += ws.tile_traversed[static_cast<std::size_t>(t)];
  }
  out.counters.blend_ms = ms_since(t0);

  // 4. Per-Gaussian maximum weight (max is exact in any order).
  t0 = Clock::now();
  if (stat)
    parallel_for(
        static_cast<std::int64_t>((n + 4095) / 4096), threads,
        [&](std::int64_t chunk) {
          const std::size_t end = std::min(n, static_cast<std::size_t>(chunk + 1) * 4096);
          for (std::size_t i = static_cast<std::size_t>(chunk) * 4096; i < end; ++i) {
            float m = 0;
            for (std::uint32_t q = ws.pair_offset[i]; q < ws.pair_offset[i + 1]; ++q)
              m = std::max(m, ws.pair_weight[q]);
            out.max_weight[i] = m;
          }
        },
        1);
  out.counters.finish_ms = ms_since(t0);

  ws.have_forward = true;
  ws.model = &model;
  ws.model_size = n;
  ws.cam = cam;
  ws.options = options;
  ws.degree = degree;
  ws.width = W;
  ws.height = H;
  ws.tiles_x = tiles_x;
  ws.tiles_y = tiles_y;
  return ok();
}

Result<void> CpuRasterizer::backward(const MapGradients& grads, GaussianGradients& out) {
  using namespace simd;
  Workspace& ws = *ws_;
  if (!ws.have_forward)
    return fail(ErrorCode::kInvalidArgument, "backward() needs a forward() first");
  const GaussianSet& model = *ws.model;
  if (model.size() != ws.model_size)
    return fail(ErrorCode::kInconsistent, "the model changed size since forward()");
  const int W = ws.width, H = ws.height;
  MVGSR_TRY_VOID(check_map(grads.rgb, W, H, 3, "rgb"));
  MVGSR_TRY_VOID(check_map(grads.alpha, W, H, 1, "alpha"));
  MVGSR_TRY_VOID(check_map(grads.normal, W, H, 3, "normal"));
  MVGSR_TRY_VOID(check_map(grads.distance, W, H, 1, "distance"));
  MVGSR_TRY_VOID(check_map(grads.depth, W, H, 1, "depth"));
  MVGSR_TRY_VOID(check_map(grads.expected_depth, W, H, 1, "expected_depth"));
  const bool geom = ws.options.geometry;
  if (!geom && (!grads.normal.empty() || !grads.distance.empty() || !grads.depth.empty() ||
                !grads.expected_depth.empty()))
    return fail(ErrorCode::kInvalidArgument,
                "geometry map gradients given, but the forward ran without geometry");
  const int threads = resolve_threads(ws.options.threads);
  const std::size_t n = model.size();
  const int tiles_x = ws.tiles_x, num_tiles = ws.tiles_x * ws.tiles_y;
  const std::size_t pairs = ws.tile_list.size();

  // 1. Reverse traversal per tile into (tile, Gaussian) slots.
  const bool abs_sums = ws.options.abs_gradients;
  auto t0 = Clock::now();
  ws.pair_slots.resize(pairs);
  ws.prepare_scratch(threads, num_tiles);
  parallel_for(
      num_tiles, threads,
      [&](std::int64_t t) {
        const int tx = static_cast<int>(t % tiles_x), ty = static_cast<int>(t / tiles_x);
        const TileGeom tg{tx * kTileSize, ty * kTileSize, std::min(kTileSize, W - tx * kTileSize),
                          std::min(kTileSize, H - ty * kTileSize)};
        const std::uint32_t start = ws.tile_start[static_cast<std::size_t>(t)];
        const std::size_t st = static_cast<std::size_t>(t) * kTilePixels;
        // Entries past the largest last-contributor index are never read: gather only those.
        std::uint32_t nmax = 0;
        for (int p = 0; p < kTilePixels; ++p)
          nmax = std::max(nmax, static_cast<std::uint32_t>(ws.last[st + p]));
        TileScratch& scratch = ws.scratch[static_cast<std::size_t>(omp_get_thread_num())];
        gather_tile(ws.records.data(), ws.tile_list.data() + start, static_cast<int>(nmax), tg,
                    ws.tight_bounds, scratch);
        BackwardTileIo io{ws.final_T.data() + st,
                          ws.last.data() + st,
                          geom ? ws.inv_den.data() + st : nullptr,
                          geom ? ws.pdepth.data() + st : nullptr,
                          &grads,
                          &ws.cam,
                          ws.options.background,
                          ws.pair_slots.data(),
                          ws.pair_q.data() + start,
                          static_cast<int>(ws.tile_start[static_cast<std::size_t>(t) + 1] - start)};
        if (geom)
          abs_sums ? backward_tile<true, true>(tg, io, scratch)
                   : backward_tile<true, false>(tg, io, scratch);
        else
          abs_sums ? backward_tile<false, true>(tg, io, scratch)
                   : backward_tile<false, false>(tg, io, scratch);
      },
      1);
  out.counters.blend_ms = ms_since(t0);

  // 2. Per Gaussian: fixed-order sum of its slots (tiles row-major), then the chain rule, 16
  // Gaussians per vector.
  t0 = Clock::now();
  const int K = model.coeffs();
  const int stride = 3 * K;
  out.means.resize(3 * n);
  out.log_scales.resize(3 * n);
  out.quats.resize(4 * n);
  out.opacity_logits.resize(n);
  out.sh.resize(n * static_cast<std::size_t>(stride));
  out.mean2d.resize(2 * n);
  out.mean2d_abs.resize(2 * n);
  const F inv_log2e = set1(1.0f / kLog2e);
  const std::size_t batches = (n + kBatch - 1) / kBatch;
  constexpr std::size_t kBatchesPerTask = 32;
  parallel_for(
      static_cast<std::int64_t>((batches + kBatchesPerTask - 1) / kBatchesPerTask), threads,
      [&](std::int64_t task) {
        const std::size_t b_end =
            std::min(batches, static_cast<std::size_t>(task + 1) * kBatchesPerTask);
        Batch b;
        detail::BatchGrads gr;
        for (std::size_t bi = static_cast<std::size_t>(task) * kBatchesPerTask; bi < b_end; ++bi) {
          const std::size_t i0 = bi * kBatch;
          const int count = static_cast<int>(std::min<std::size_t>(kBatch, n - i0));
          // Gaussians that touched no tile get exactly zero (their lanes may still be "valid");
          // a batch without any (about half of them in a spatially sorted model) is written as
          // zeros without projecting it.
          std::uint32_t touched = 0;
          for (int l = 0; l < count; ++l)
            if (ws.tile_counts[i0 + static_cast<std::size_t>(l)] != 0) touched |= 1u << l;
          if (touched == 0) {
            const auto zero_rows = [&](std::vector<float>& v, std::size_t width) {
              std::fill_n(v.begin() + static_cast<std::ptrdiff_t>(width * i0),
                          width * static_cast<std::size_t>(count), 0.0f);
            };
            zero_rows(out.means, 3);
            zero_rows(out.log_scales, 3);
            zero_rows(out.quats, 4);
            zero_rows(out.opacity_logits, 1);
            zero_rows(out.sh, static_cast<std::size_t>(stride));
            zero_rows(out.mean2d, 2);
            zero_rows(out.mean2d_abs, 2);
            continue;
          }
          F sums[16];
          for (int l = 0; l < 16; ++l) {
            sums[l] = zero();
            if (l >= count) continue;
            const std::size_t g = i0 + static_cast<std::size_t>(l);
            F acc = zero();
            for (std::uint32_t q = ws.pair_offset[g]; q < ws.pair_offset[g + 1]; ++q)
              acc = acc + load(ws.pair_slots[q].v);
            sums[l] = acc;
          }
          transpose16(sums);
          detail::BatchSums s{sums[kSdx],
                              sums[kSdy],
                              sums[kSxx],
                              sums[kSxy],
                              sums[kSyy],
                              sums[kAbsU] * inv_log2e,
                              sums[kAbsV] * inv_log2e,
                              sums[kDog],
                              {sums[kCr], sums[kCg], sums[kCb]},
                              {sums[kNx], sums[kNy], sums[kNz]},
                              sums[kDist],
                              sums[kDepth]};
          detail::project_batch(model, i0, count, ws.cam, ws.options.near_plane, ws.degree, b);
          b.valid = mask_and(b.valid, mask_from_bits(touched));
          detail::backward_batch(ws.cam, ws.degree, b, s, gr);
          store_stride3(&out.means[3 * i0], count, gr.mean[0], gr.mean[1], gr.mean[2]);
          store_stride3(&out.log_scales[3 * i0], count, gr.log_scale[0], gr.log_scale[1],
                        gr.log_scale[2]);
          alignas(64) float q[4][16], m2[4][16];
          for (int c = 0; c < 4; ++c) store(q[c], gr.quat[c]);
          store(m2[0], gr.mean2d[0]);
          store(m2[1], gr.mean2d[1]);
          store(m2[2], gr.mean2d_abs[0]);
          store(m2[3], gr.mean2d_abs[1]);
          for (int l = 0; l < count; ++l) {
            const std::size_t g = i0 + static_cast<std::size_t>(l);
            for (int c = 0; c < 4; ++c) out.quats[4 * g + c] = q[c][l];
            out.mean2d[2 * g] = m2[0][l];
            out.mean2d[2 * g + 1] = m2[1][l];
            out.mean2d_abs[2 * g] = m2[2][l];
            out.mean2d_abs[2 * g + 1] = m2[3][l];
          }
          store_first(&out.opacity_logits[i0], gr.logit, count);
          float* sh_out = out.sh.data() + i0 * static_cast<std::size_t>(stride);
          for (int b0 = 0; b0 < stride; b0 += 16) {
            F m[16];
            for (int jj = 0; jj < 16; ++jj) m[jj] = b0 + jj < stride ? gr.sh[b0 + jj] : zero();
            transpose16(m);
            const int width = std::min(16, stride - b0);
            for (int l = 0; l < count; ++l)
              store_first(sh_out + static_cast<std::size_t>(l) * stride + b0, m[l], width);
          }
        }
      },
      1);
  out.counters.reduce_ms = ms_since(t0);
  return ok();
}

}  // namespace mvgsr::splat
