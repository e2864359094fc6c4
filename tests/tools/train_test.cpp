// Trainer behaviour on the sample scene at 64x48: learning, determinism, masks, checkpoints,
// SIGKILL.
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <numeric>
#include <thread>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/splat/surface_gaussians.h"
#include "mvgsr/tools/bench_train.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/train_tool.h"
#include "mvgsr/train/trainer.h"
#include "test_util.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {

std::string bin(const char* tool) {
  return (test::bin_dir() / tool).string();
}

/// The sample imported at 64x48 once per test process (ctest runs test cases as parallel
/// processes, so the folder is per process).
const fs::path& small_run() {
  static const test::ScratchDir scratch("train_sample64-" + std::to_string(::getpid()));
  static const fs::path dir = [] {
    const fs::path d = scratch.path() / "run";
    fs::remove_all(d);
    tools::ImportOptions o;
    o.input = test::source_dir() / "data" / "sample";
    o.run_dir = d;
    o.downscale = 4;
    REQUIRE(
        tools::run_import(o, {.tool = "test", .progress_style = ProgressOptions::Style::kSilent}));
    return d;
  }();
  return dir;
}

struct Setup {
  std::vector<train::TrainView> views;
  GaussianSet init;
  double extent = 1;
};

Setup make_setup() {
  const RunDir run(small_run());
  const auto scene = tools::load_scene(run).value();
  Setup s;
  const auto train_idx = scene.indices(Split::kTrain);
  const auto neighbors = load_neighbors(run, scene).value();
  for (const auto idx : train_idx) {
    const auto& v = scene.view(idx);
    s.views.push_back(
        {v.camera, read_image(run.scene().image(v.name)).value().rgb, std::nullopt, {}});
    for (const ViewIdx nb : neighbors[idx.value()]) {
      const auto pos = std::find(train_idx.begin(), train_idx.end(), nb);
      if (pos != train_idx.end())
        s.views.back().neighbors.push_back(static_cast<std::size_t>(pos - train_idx.begin()));
    }
  }
  s.init = train::init_from_points(scene.points, {}).value();
  s.extent = scene.normalization.camera_radius;
  return s;
}

/// The setup's cameras with a CPU rasterizer and options (SH degree 0) for the per-Gaussian
/// statistics over the training views (observation counts, blend weights).
struct ViewPasses {
  std::vector<Camera> cameras;
  std::unique_ptr<splat::Rasterizer> raster = splat::make_rasterizer(splat::Backend::kCpu).value();
  splat::ForwardOutput scratch;
  splat::RenderOptions options;
  explicit ViewPasses(const Setup& s) {
    for (const auto& v : s.views) cameras.push_back(v.camera);
    options.sh_degree = 0;
  }
};

/// Every learning rate zero: a step leaves the parameters as they are.
void freeze_learning_rates(train::TrainOptions& o) {
  o.lr_position_init = o.lr_position_final = o.lr_sh_dc = o.lr_sh_rest = o.lr_opacity =
      o.lr_scaling = o.lr_rotation = 0;
}

train::TrainOptions quick_options(int iterations) {
  train::TrainOptions o;
  o.iterations = iterations;
  o.densify_from = 20;
  o.densify_every = 20;
  o.densify_until = iterations;
  o.opacity_reset_every = 1000000;
  o.normal_from_iteration = iterations / 2;
  o.mv_from_iteration = iterations / 2;  // the multi-view terms take part in every test below
  o.mv_geometric_weight = 0.03;
  o.mv.patch_size = 5;  // 11×11 patches barely fit 64×48 images
  o.sh_increase_every = 25;
  o.threads = 2;
  return o;
}

GaussianSet train_for(Setup s, const train::TrainOptions& o, double* first_psnr = nullptr,
                      double* last_psnr = nullptr) {
  auto t = train::Trainer::create(std::move(s.views), std::move(s.init), s.extent, o).value();
  double first = 0, last = 0;
  for (int i = 0; i < o.iterations; ++i) {
    const auto st = t.step().value();
    if (i < 20) first += st.psnr / 20;
    if (i >= o.iterations - 20) last += st.psnr / 20;
  }
  if (first_psnr) *first_psnr = first;
  if (last_psnr) *last_psnr = last;
  return t.model();
}

/// A trainer of make_setup() stepped `steps` times and checkpointed to `file`, and a fresh one
/// that loaded the checkpoint.
std::pair<train::Trainer, train::Trainer> checkpoint_and_reload(const train::TrainOptions& o,
                                                                int steps, const fs::path& file) {
  auto s1 = make_setup();
  auto t1 = train::Trainer::create(std::move(s1.views), std::move(s1.init), s1.extent, o).value();
  for (int i = 0; i < steps; ++i) REQUIRE(t1.step());
  REQUIRE(t1.save_checkpoint(file));
  auto s2 = make_setup();
  auto t2 = train::Trainer::create(std::move(s2.views), std::move(s2.init), s2.extent, o).value();
  REQUIRE(t2.load_checkpoint(file));
  return {std::move(t1), std::move(t2)};
}

/// A converged-looking surface (3000 opaque flat Gaussians on the GT mesh, large enough to
/// dominate 64×48 pixels) plus, last, a small opaque Gaussian 0.25 units in front of view 0: a
/// floater that fewer views see than see most of the surface.
GaussianSet surface_with_floater(const Setup& setup) {
  const RunDir run(small_run());
  splat::SurfaceGaussianOptions so;
  so.count = 3000;
  so.min_opacity = 0.9f;
  GaussianSet model =
      splat::sample_surface_gaussians(read_mesh_ply(run.scene().gt_mesh_ply()).value(), so).value();
  const std::size_t f = model.size();
  model.resize(f + 1);
  const Camera& cam = setup.views[0].camera;
  const Vec3 p = cam.center_in_world() + 0.25 * cam.view_dir_in_world();
  for (int a = 0; a < 3; ++a) {
    model.means[3 * f + static_cast<std::size_t>(a)] = static_cast<float>(p[a]);
    model.log_scales[3 * f + static_cast<std::size_t>(a)] = std::log(0.005f);
  }
  model.quats[4 * f] = 1;
  model.opacity_logits[f] = 6;  // opacity 0.9975
  return model;
}

}  // namespace

TEST_CASE("train/trainer: it learns the sample scene and densifies") {
  double first = 0, last = 0;
  const auto setup = make_setup();
  const std::size_t n0 = setup.init.size();
  const auto model = train_for(setup, quick_options(200), &first, &last);
  MESSAGE("train PSNR first 20 its " << first << " dB, last 20 its " << last << " dB; Gaussians "
                                     << n0 << " -> " << model.size());
  CHECK(last > first + 3.0);
  CHECK(model.size() != n0);
}

TEST_CASE("train/trainer: deterministic for a seed and bit-identical after a checkpoint resume") {
  const auto o = quick_options(80);
  const auto a = train_for(make_setup(), o);
  const auto b = train_for(make_setup(), o);
  CHECK(a == b);
  test::ScratchDir dir("ckpt");
  auto [t1, t2] = checkpoint_and_reload(o, 50, dir / "c.bin");
  CHECK(t2.iteration() == 50);
  CHECK(t2.state() == t1.state());
  while (t2.iteration() < o.iterations) REQUIRE(t2.step());
  CHECK(t2.model() == a);
  // Checkpoints written before the per-item step counts held one count per entry: rewrite c.bin
  // in that layout (every array is a u64 count and 4-byte values; the Adam step arrays are the
  // 3rd of each group's m, v, steps after the 5 parameter arrays, and the last one: exposure's).
  {
    const auto cur = read_file_bytes(dir / "c.bin").value();
    const std::size_t sh_entries = static_cast<std::size_t>(t1.model().coeffs()) * 3;
    const std::map<int, std::size_t> steps_stride = {{7, 3},  {10, 3},          {13, 4},
                                                     {16, 1}, {19, sh_entries}, {27, 2}};
    std::vector<std::uint8_t> old(cur.begin(), cur.begin() + 20);
    std::size_t at = 20;
    for (int k = 0; at < cur.size(); ++k) {
      std::uint64_t n = 0;
      std::memcpy(&n, cur.data() + at, 8);
      const std::uint8_t* data = cur.data() + at + 8;
      at += 8 + 4 * n;
      const auto it = steps_stride.find(k);
      const std::uint64_t rep = it == steps_stride.end() ? 1 : it->second;
      const std::uint64_t out_n = n * rep;
      const auto* np = reinterpret_cast<const std::uint8_t*>(&out_n);
      old.insert(old.end(), np, np + 8);
      for (std::uint64_t i = 0; i < n; ++i)
        for (std::uint64_t r = 0; r < rep; ++r)
          old.insert(old.end(), data + 4 * i, data + 4 * i + 4);
    }
    REQUIRE(at == cur.size());
    REQUIRE(write_file_atomic(dir / "old.bin", old));
    auto s3 = make_setup();
    auto t3 = train::Trainer::create(std::move(s3.views), std::move(s3.init), s3.extent, o).value();
    const auto loaded = t3.load_checkpoint(dir / "old.bin");
    REQUIRE_MESSAGE(loaded, loaded.error().what());
    CHECK(t3.state() == t1.state());
    // An item whose entries disagree fits neither layout: refused. (The first group's first
    // item: its three step counts follow the 5 parameter arrays and its m and v.)
    std::size_t pos = 20;
    for (int k = 0; k < 7; ++k) {
      std::uint64_t n = 0;
      std::memcpy(&n, old.data() + pos, 8);
      pos += 8 + 4 * n;
    }
    old[pos + 8 + 4] ^= 1;  // entry 1 of item 0
    REQUIRE(write_file_atomic(dir / "old_bad.bin", old));
    CHECK_FALSE(t3.load_checkpoint(dir / "old_bad.bin"));
  }
  // A damaged checkpoint is refused with the file named.
  auto bytes = read_file_bytes(dir / "c.bin").value();
  bytes.resize(bytes.size() / 2);
  REQUIRE(write_file_atomic(dir / "bad.bin", bytes));
  const auto r = t2.load_checkpoint(dir / "bad.bin");
  REQUIRE_FALSE(r);
  CHECK(r.error().what().find("bad.bin") != std::string::npos);
}

TEST_CASE(
    "train/trainer: the cached neighbour depth is checkpointed, changes the run, and is "
    "off with the geometric term and while densifying") {
  auto o = quick_options(80);
  o.mv_geometric_weight = 0;
  o.mv_cached_neighbour_depth = true;
  o.densify_until = 40;  // depths are cached only after densification
  const auto a = train_for(make_setup(), o);
  // Resumed after the multi-view terms began (iteration 40): the cache travels in the checkpoint.
  test::ScratchDir dir("ckpt_depth_cache");
  auto t2 = checkpoint_and_reload(o, 60, dir / "c.bin").second;
  while (t2.iteration() < o.iterations) REQUIRE(t2.step());
  CHECK(t2.model() == a);
  // Without the cache the neighbours are rendered afresh: a different run.
  auto fresh = o;
  fresh.mv_cached_neighbour_depth = false;
  CHECK_FALSE(train_for(make_setup(), fresh) == a);
  // With the geometric term (which needs the neighbour's own render) the option does nothing.
  auto geo = o;
  geo.mv_geometric_weight = 0.03;
  auto geo_fresh = geo;
  geo_fresh.mv_cached_neighbour_depth = false;
  CHECK(train_for(make_setup(), geo) == train_for(make_setup(), geo_fresh));
  // Densifying to the end, the option does nothing either.
  auto dens = o, dens_fresh = fresh;
  dens.densify_until = dens_fresh.densify_until = o.iterations;
  CHECK(train_for(make_setup(), dens) == train_for(make_setup(), dens_fresh));
}

TEST_CASE(
    "train/trainer: a neighbour that renders no geometry of its own is not taken from the depth "
    "cache") {
  // Only view 0 has a neighbour (view 1), view 1 none and the normal term is off: view 1 never
  // renders with geometry in its own iterations, so a cached depth of it would be written once and
  // then frozen. It must be rendered afresh: the cached and the uncached runs are the same.
  auto asymmetric = [] {
    auto s = make_setup();
    REQUIRE(s.views.size() >= 2);
    for (auto& v : s.views) v.neighbors.clear();
    s.views[0].neighbors = {1};
    return s;
  };
  auto o = quick_options(80);
  o.mv_geometric_weight = 0;
  o.normal_weight = 0;
  o.mv_cached_neighbour_depth = true;
  o.densify_until = 40;
  auto fresh = o;
  fresh.mv_cached_neighbour_depth = false;
  CHECK(train_for(asymmetric(), o) == train_for(asymmetric(), fresh));
  // With the normal term on, view 1 refreshes its own depth and the cache is used: a different run.
  o.normal_weight = fresh.normal_weight = 0.015;
  CHECK_FALSE(train_for(asymmetric(), o) == train_for(asymmetric(), fresh));
}

TEST_CASE("train/trainer: a checkpoint whose cached depths do not fit the views is refused") {
  auto o = quick_options(80);
  o.mv_geometric_weight = 0;
  o.mv_cached_neighbour_depth = true;
  o.densify_until = 40;
  test::ScratchDir dir("ckpt_depth_size");
  auto s1 = make_setup();
  auto t1 = train::Trainer::create(std::move(s1.views), std::move(s1.init), s1.extent, o).value();
  for (int i = 0; i < 60; ++i) REQUIRE(t1.step());
  REQUIRE(t1.save_checkpoint(dir / "c.bin"));
  // The same scene cropped by 2 pixels on the right and at the bottom.
  auto s2 = make_setup();
  for (auto& v : s2.views) {
    const int w = v.image.width() - 2, h = v.image.height() - 2;
    ImageF cropped(w, h, 3);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c) cropped.at(x, y, c) = v.image.at(x, y, c);
    v.image = std::move(cropped);
    v.camera.intrinsics.width = w;
    v.camera.intrinsics.height = h;
  }
  auto t2 = train::Trainer::create(std::move(s2.views), std::move(s2.init), s2.extent, o).value();
  const auto r = t2.load_checkpoint(dir / "c.bin");
  REQUIRE_FALSE(r);
  CHECK(r.error().what().find("c.bin") != std::string::npos);
  CHECK(r.error().what().find("cached depth") != std::string::npos);
}

namespace {
/// make_setup() with every view's pixels [10, 50) × [8, 40) ignored.
auto masked_setup() {
  auto base = make_setup();
  for (auto& v : base.views) {
    ImageU8 m(v.image.width(), v.image.height(), 1);
    for (int y = 8; y < 40; ++y)
      for (int x = 10; x < 50; ++x) m.at(x, y) = 255;
    v.ignore_mask = m;
  }
  return base;
}

/// `setup` with the photos inverted inside the masked box, `inset` px in from its edges.
template <typename Setup>
Setup invert_inside_mask(Setup setup, int inset) {
  for (auto& v : setup.views)
    for (int y = 8 + inset; y < 40 - inset; ++y)
      for (int x = 10 + inset; x < 50 - inset; ++x)
        for (int c = 0; c < 3; ++c) v.image.at(x, y, c) = 1.0f - v.image.at(x, y, c);
  return setup;
}
}  // namespace

TEST_CASE("train/trainer: the spatial sort changes only the order of the Gaussians") {
  // Without densification (whose split offsets are drawn in Gaussian order) a sorted training is
  // the unsorted one permuted: each Gaussian's gradient is a fixed-order sum over its pixels,
  // pixels blend in depth order, Adam is element-wise. The one exception: two overlapping
  // Gaussians at exactly the same float depth blend in model order (here first in iteration 21),
  // after which the two runs differ by rounding, and the difference grows (from 1.5e-4 at
  // iteration 21 to a few parameters at 1e-2 by iteration 40; how fast depends on the trajectory,
  // which every change to the loss's arithmetic moves). A wrong permutation would differ by O(1)
  // almost everywhere.
  auto o = quick_options(40);
  o.densify_from = o.iterations + 1;
  // The dense patch: NCC over the 9 points of a 5×5 patch at step 2 amplifies the tie's rounding
  // to 0.15 by iteration 40 (25 points: 0.05, 160 parameters above 1e-3), a trajectory property,
  // not the sort's.
  o.mv.patch_step = 1;
  auto s1 = make_setup(), s2 = make_setup();
  const auto order = morton_order(s1.init);
  bool reordered = false;
  for (std::size_t k = 0; k < order.size(); ++k) reordered = reordered || order[k] != k;
  CHECK(reordered);
  o.spatial_sort = false;
  auto stored = train::Trainer::create(std::move(s1.views), std::move(s1.init), s1.extent, o);
  o.spatial_sort = true;
  auto sorted = train::Trainer::create(std::move(s2.views), std::move(s2.init), s2.extent, o);
  REQUIRE(stored);
  REQUIRE(sorted);
  GaussianSet expected;
  for (int it = 1; it <= o.iterations; ++it) {
    REQUIRE(stored->step());
    REQUIRE(sorted->step());
    expected = stored->model();
    permute_gaussians(expected, order);
    if (it <= 20) {
      CAPTURE(it);
      REQUIRE(sorted->model() == expected);
    }
  }
  const GaussianSet& m = sorted->model();
  float worst = 0;
  std::size_t above = 0, total = 0;
  for (const auto& [a, b] : {std::pair{&m.means, &expected.means},
                             {&m.log_scales, &expected.log_scales},
                             {&m.quats, &expected.quats},
                             {&m.opacity_logits, &expected.opacity_logits},
                             {&m.sh, &expected.sh}})
    for (std::size_t k = 0; k < a->size(); ++k) {
      const float d = std::abs((*a)[k] - (*b)[k]);
      worst = std::max(worst, d);
      above += d > 1e-3f;
      ++total;
    }
  MESSAGE("after 40 iterations: largest parameter difference " << worst << ", " << above << " of "
                                                               << total << " above 1e-3");
  CHECK(worst < 0.1f);
  CHECK(above < total / 200);
}

TEST_CASE("train/trainer: the tight bounds change no bit of a training") {
  // Densification, an opacity reset (many Gaussians near 0.01, below the 0.35 where the bound
  // starts to bite), MV-Prune, the observation trim, the normal and multi-view terms: the
  // rasterizer's tight bounds only drop pairs that never blend, so the models stay equal bit
  // for bit (ForwardOutput::visible and radius keep the 3σ box for the statistics).
  auto o = quick_options(120);
  o.opacity_reset_every = 60;
  o.mv_prune = train::MvPrune::kReset;
  o.mv_prune_from = 40;
  o.mv_prune_every = 40;
  o.mv_prune_views = 1;
  o.observe_prune_views = 1;
  o.observe_prune_every = 50;
  std::vector<GaussianSet> models;
  for (const bool bounds : {false, true}) {
    auto s = make_setup();
    o.tight_bounds = bounds;
    auto t = train::Trainer::create(std::move(s.views), std::move(s.init), s.extent, o).value();
    std::size_t low = 0;
    for (int it = 1; it <= o.iterations; ++it) {
      REQUIRE(t.step());
      if (it == 61)
        for (const float logit : t.model().opacity_logits) low += logit < -1.0f;  // o < 0.27
    }
    CHECK(low > t.model().size() / 2);
    models.push_back(t.model());
  }
  CHECK(models[0].size() == models[1].size());
  CHECK(models[0] == models[1]);
}

TEST_CASE("train/trainer: SH bands above the active degree keep zero moments and values") {
  // The invariant behind stepping only the active SH columns in Adam (tested bit for bit in
  // train/adam): a band above the active degree has had no gradient, so its moments are zero
  // and its coefficients those of the initialisation (zero), through clones, splits and sorts.
  auto o = quick_options(80);  // degree 0 to 24, 1 to 49, 2 to 74, then 3
  auto s = make_setup();
  auto t = train::Trainer::create(std::move(s.views), std::move(s.init), s.extent, o).value();
  int checked = 0;
  for (int it = 1; it <= o.iterations; ++it) {
    const auto st = t.step().value();
    const int degree = t.active_sh_degree();
    CHECK(degree == std::min(3, it / 25));
    const std::size_t S = static_cast<std::size_t>(t.model().coeffs()) * 3;
    const std::size_t active = 3 * static_cast<std::size_t>((degree + 1) * (degree + 1));
    bool zero = true, moved = false;
    for (std::size_t i = 0; i < t.state().sh.m.size(); ++i) {
      if (i % S < active) {
        moved = moved || t.state().sh.m[i] != 0;
        continue;
      }
      zero = zero && t.state().sh.m[i] == 0 && t.state().sh.v[i] == 0 && t.model().sh[i] == 0;
    }
    CAPTURE(it);
    CHECK(zero);
    CHECK(moved);
    checked += st.densified && st.densified->cloned + st.densified->split > 0 && degree < 3;
  }
  CHECK(checked > 0);  // densification happened while some bands were inactive
}

TEST_CASE("tools/bench: mvgsr-bench train times a real scene's model in both orders") {
  const auto setup = make_setup();
  test::ScratchDir dir("bench_real");
  REQUIRE(write_gaussian_ply(dir / "model.ply", setup.init));
  tools::TrainBenchOptions o;
  o.run_dir = small_run();
  o.model = dir / "model.ply";
  o.threads = {1};
  o.iterations = 2;
  o.warmup = 3;
  o.orders = {"stored", "sorted"};
  const auto rows = tools::run_train_bench(o);
  REQUIRE(rows);
  REQUIRE(rows->size() == 2);
  for (const auto& r : *rows) {
    CHECK(r.width == 64);
    CHECK(r.height == 48);
    CHECK(r.gaussians == setup.init.size());
    CHECK(r.ms_per_iteration > 0);
    CHECK(r.opensplat_ms == 0);  // no reference figure for a real scene
  }
  CHECK((*rows)[0].order == "stored");
  CHECK((*rows)[1].order == "sorted");
  CHECK(tools::format_train_bench(*rows).find("| stored |") != std::string::npos);
  // A two-valued list gives two rows, in its order, and the table shows the first value.
  const auto two_rows = [&](auto field, const char* first, const char* second,
                            const char* table_cells) {
    const auto r = tools::run_train_bench(o);
    REQUIRE(r);
    REQUIRE(r->size() == 2);
    CHECK((*r)[0].*field == first);
    CHECK((*r)[1].*field == second);
    CHECK(tools::format_train_bench(*r).find(table_cells) != std::string::npos);
    return *r;
  };
  o.orders = {"sorted"};
  o.bounds = {"3sigma", "tight"};
  two_rows(&tools::TrainBenchRow::bounds, "3sigma", "tight", "| sorted | 3sigma |");
  o.bounds = {"opacity"};
  CHECK_FALSE(tools::run_train_bench(o));
  o.bounds = {"tight"};
  o.terms = {"base", "normal", "mv"};
  const auto terms = tools::run_train_bench(o);
  REQUIRE(terms);
  REQUIRE(terms->size() == 3);
  CHECK((*terms)[0].mv_ms == 0);
  CHECK((*terms)[2].terms == "mv");
  CHECK((*terms)[2].mv_ms > 0);  // L_mv ran on the neighbours of the run dir
  // The NCC precision varies the mv rows only.
  o.terms = {"base", "mv"};
  o.ncc = {"double", "float"};
  const auto ncc = tools::run_train_bench(o);
  REQUIRE(ncc);
  REQUIRE(ncc->size() == 3);
  CHECK((*ncc)[0].ncc == "-");
  CHECK((*ncc)[1].ncc == "double");
  CHECK((*ncc)[2].ncc == "float");
  CHECK((*ncc)[2].mv_photometric_ms > 0);
  CHECK(tools::format_train_bench(*ncc).find("| mv | densify | double |") != std::string::npos);
  // Each phase is a row of its own; after densification L_mv reuses cached neighbour depths.
  o.terms = {"mv"};
  o.ncc = {"float"};
  o.warmup = 12;
  o.phases = {"densify", "refine"};
  const auto phases =
      two_rows(&tools::TrainBenchRow::phase, "densify", "refine", "| mv | refine | float |");
  CHECK(phases[0].mv_render_ms > 0);  // before densify_until the neighbour is rendered
  o.phases = {"late"};
  CHECK(!tools::run_train_bench(o));
  o.phases = {"densify"};
  o.warmup = 3;
  o.terms = {"base", "mv"};
  o.ncc = {"half"};
  CHECK(!tools::run_train_bench(o));
  o.ncc = {"float"};
  o.terms = {"ncc"};
  CHECK(!tools::run_train_bench(o));
  o.terms = {"base"};
  o.orders = {"random"};
  const auto bad = tools::run_train_bench(o);
  REQUIRE(!bad);
  CHECK(bad.error().message().find("random") != std::string::npos);
  o.orders = {"sorted"};
  o.model.clear();
  CHECK(!tools::run_train_bench(o));  // --run without --model
}

TEST_CASE("tools/bench: mvgsr-bench adam times each width with one and with many step counts") {
  tools::AdamBenchOptions o;
  o.gaussians = 2000;
  o.strides = {48, 3};
  o.repeats = 3;
  o.threads = 2;
  const auto rows = tools::run_adam_bench(o);
  REQUIRE(rows);
  REQUIRE(rows->size() == 2);
  CHECK((*rows)[0].stride == 48);
  CHECK((*rows)[1].stride == 3);
  for (const auto& r : *rows) {
    CHECK(r.equal_ms > 0);
    CHECK(r.mixed_ms > 0);
  }
  const std::string table = tools::format_adam_bench(*rows, o);
  CHECK(table.find("| 48 |") != std::string::npos);
  CHECK(table.find("| all |") != std::string::npos);
  o.strides = {0};
  CHECK(!tools::run_adam_bench(o));
  o.strides = {3};
  o.repeats = 0;
  CHECK(!tools::run_adam_bench(o));
}

TEST_CASE("train/trainer: pixels under an ignore mask give no gradient") {
  // Changing the target deep inside ignored regions (beyond the 5 px SSIM window and the 1 px
  // normal-loss stencil of any counted pixel) must not change a single bit of the trained model.
  const auto base = masked_setup();
  auto o = quick_options(60);
  o.ssim_fill_masked = false;
  CHECK(train_for(base, o) == train_for(invert_inside_mask(base, 6), o));
}

TEST_CASE("train/trainer: with ssim_fill_masked, masked pixels next to counted ones do not leak") {
  // Without the fill, the SSIM windows of counted pixels read masked photo pixels up to 5 px
  // inside the mask; with it they read the render there, so the target may change everywhere
  // inside the mask but its 1 px rim (the edge-aware normal weight's stencil).
  const auto base = masked_setup();
  const auto changed = invert_inside_mask(base, 1);
  auto o = quick_options(60);
  o.ssim_fill_masked = true;
  CHECK(train_for(base, o) == train_for(changed, o));
  o.ssim_fill_masked = false;
  CHECK_FALSE(train_for(base, o) == train_for(changed, o));
}

TEST_CASE("train/trainer: densify_masked_centres skips the views where a centre is masked") {
  // One step on the masked sample, with and without the option: the same view and the same
  // forward pass, so the densification statistics differ exactly at the visible Gaussians whose
  // centre projects into the masked box.
  auto o = quick_options(10);
  o.densify_from = o.iterations + 1;
  const auto one_step = [&](bool skip) {
    o.densify_masked_centres = skip;
    auto s = masked_setup();
    const auto cams = s.views;
    auto t = train::Trainer::create(std::move(s.views), std::move(s.init), s.extent, o).value();
    const GaussianSet before = t.state().params;  // after the spatial sort
    const auto st = t.step().value();
    return std::tuple{before, t.state().denom, st.view, cams[st.view].camera};
  };
  const auto [model, off, view, cam] = one_step(false);
  const auto [model_on, on, view_on, cam_on] = one_step(true);
  REQUIRE(model == model_on);
  REQUIRE(view == view_on);  // the same view, so cam_on is cam
  REQUIRE(off.size() == on.size());
  std::size_t skipped = 0, counted = 0;
  for (std::size_t i = 0; i < off.size(); ++i) {
    const Vec3 q =
        cam.project(Vec3(model.means[3 * i], model.means[3 * i + 1], model.means[3 * i + 2]));
    const bool in_box = q.z() > 0 && q.x() >= 10 && q.x() < 50 && q.y() >= 8 && q.y() < 40;
    if (off[i] == 0) {
      CHECK(on[i] == 0);
      continue;
    }
    CHECK(on[i] == (in_box ? 0u : 1u));
    skipped += in_box;
    counted += !in_box;
  }
  CHECK(skipped > 10);
  CHECK(counted > 10);
}

TEST_CASE("train/trainer: the multi-view terms run on the view's neighbours and reach the model") {
  auto setup = make_setup();
  std::size_t with_neighbours = 0;
  for (const auto& v : setup.views) with_neighbours += !v.neighbors.empty();
  REQUIRE(with_neighbours == setup.views.size());
  auto o = quick_options(240);
  o.mv_from_iteration = 40;
  auto t = train::Trainer::create(setup.views, setup.init, setup.extent, o).value();
  double early = 0, late = 0;
  int n_early = 0, n_late = 0;
  std::size_t samples = 0;
  for (int i = 0; i < o.iterations; ++i) {
    const auto st = t.step().value();
    if (st.iteration <= o.mv_from_iteration) {
      CHECK(st.mv == 0);
      CHECK_FALSE(st.neighbor);
      continue;
    }
    REQUIRE(st.neighbor);
    CHECK(*st.neighbor != st.view);
    CHECK(std::find(setup.views[st.view].neighbors.begin(), setup.views[st.view].neighbors.end(),
                    *st.neighbor) != setup.views[st.view].neighbors.end());
    samples += st.mv_samples;
    if (st.iteration <= o.mv_from_iteration + 40) early += st.mv / o.mv_weight, ++n_early;
    if (st.iteration > o.iterations - 40) late += st.mv / o.mv_weight, ++n_late;
  }
  early /= n_early;
  late /= n_late;
  MESSAGE("L_mv (unweighted) first 40 its " << early << ", last 40 its " << late << "; "
                                            << samples / (o.iterations - o.mv_from_iteration)
                                            << " samples per iteration");
  CHECK(samples > 0);
  // The terms reach the model: the same run without them ends elsewhere.
  auto off = o;
  off.mv_weight = 0;
  off.mv_geometric_weight = 0;
  CHECK_FALSE(train_for(setup, off) == t.model());
}

TEST_CASE(
    "train/trainer: MV-Prune counts views per Gaussian; retain drops a near-camera floater, reset "
    "lowers the well-seen ones") {
  auto setup = make_setup();
  const GaussianSet model = surface_with_floater(setup);
  const std::size_t f = model.size() - 1;
  auto o = quick_options(1);
  o.mv_prune_from = 1;
  o.mv_prune_every = 1;
  o.densify_from = 1000;  // no other structural change in this step
  freeze_learning_rates(o);
  auto t0 = train::Trainer::create(setup.views, model, setup.extent, o).value();
  const auto counts = t0.multiview_contribution().value();
  REQUIRE(counts.size() == model.size());
  std::vector<std::uint32_t> surface(counts.begin(), counts.begin() + static_cast<long>(f));
  std::sort(surface.begin(), surface.end());
  const std::uint32_t median = surface[f / 2], p90 = surface[f * 9 / 10], top = surface.back();
  MESSAGE("floater dominant in " << counts[f] << " of " << setup.views.size()
                                 << " views; surface Gaussians: median " << median << ", 90th "
                                 << p90 << ", max " << top);
  CHECK(counts[f] >= 1);  // it covers pixels of view 0
  CHECK(top <= setup.views.size());
  CHECK(counts[f] < top);
  // kRetain with δ_prune = the floater's count: the floater goes, those above it stay.
  o.mv_prune = train::MvPrune::kRetain;
  o.mv_prune_views = static_cast<int>(counts[f]);
  std::size_t above = 0;
  for (std::size_t i = 0; i < f; ++i) above += counts[i] > counts[f];
  auto t = train::Trainer::create(setup.views, model, setup.extent, o).value();
  const auto st = t.step().value();
  REQUIRE(st.mv_pruned);
  CHECK(st.mv_pruned->above == above);
  CHECK(st.mv_pruned->removed == model.size() - above);
  CHECK(t.model().size() == above);
  // kReset keeps every Gaussian and lowers only the opacity of those above δ_prune.
  o.mv_prune = train::MvPrune::kReset;
  auto t2 = train::Trainer::create(setup.views, model, setup.extent, o).value();
  const auto st2 = t2.step().value();
  REQUIRE(st2.mv_pruned);
  CHECK(st2.mv_pruned->reset == above);
  CHECK(t2.model().size() == model.size());
  CHECK(t2.model().opacity_logits[f] > 5);  // the floater is not above δ_prune: untouched
  std::size_t lowered = 0;
  for (std::size_t i = 0; i < f; ++i) lowered += t2.model().opacity_logits[i] < -4;
  CHECK(lowered == above);
}

TEST_CASE("train/trainer: the observation trim removes the Gaussians too few views see") {
  auto setup = make_setup();
  const GaussianSet model = surface_with_floater(setup);
  const std::size_t f = model.size() - 1;
  ViewPasses passes(setup);
  const auto counts = splat::count_observing_views(*passes.raster, model, passes.cameras,
                                                   passes.options, 0.5f, passes.scratch)
                          .value();
  std::vector<std::uint32_t> surface(counts.begin(), counts.begin() + static_cast<long>(f));
  std::sort(surface.begin(), surface.end());
  MESSAGE("floater seen in " << counts[f] << " of " << passes.cameras.size()
                             << " views; surface Gaussians: median " << surface[f / 2]);
  CHECK(counts[f] >= 1);
  CHECK(counts[f] < surface[f / 2]);
  auto o = quick_options(1);
  o.observe_prune_every = 1;
  o.observe_prune_views = static_cast<int>(counts[f]) + 1;
  o.densify_until = 10;   // the trim runs while densifying
  o.densify_from = 1000;  // no other structural change in this step
  freeze_learning_rates(o);
  std::size_t below = 0;
  for (const auto c : counts) below += c < static_cast<std::uint32_t>(o.observe_prune_views);
  auto t = train::Trainer::create(setup.views, model, setup.extent, o).value();
  const auto st = t.step().value();
  REQUIRE(st.observe_pruned);
  CHECK(*st.observe_pruned == below);
  CHECK(t.model().size() == model.size() - below);
  // The floater is gone: no Gaussian of the trimmed model sits at its position.
  bool floater_left = false;
  for (std::size_t i = 0; i < t.model().size(); ++i)
    floater_left |= t.model().means[3 * i] == model.means[3 * f] &&
                    t.model().means[3 * i + 1] == model.means[3 * f + 1];
  CHECK_FALSE(floater_left);
  // After densifying has stopped the trim runs only up to --trim.until (default: densify_until).
  {
    auto late = o;
    late.densify_until = 1;  // this step (iteration 1) is past densifying
    auto t1 = train::Trainer::create(setup.views, model, setup.extent, late).value();
    CHECK_FALSE(t1.step().value().observe_pruned);
    CHECK(t1.model().size() == model.size());
    late.observe_prune_until = 5;
    auto t2 = train::Trainer::create(setup.views, model, setup.extent, late).value();
    const auto st2 = t2.step().value();
    REQUIRE(st2.observe_pruned);
    CHECK(*st2.observe_pruned == below);
    CHECK(t2.model().size() == model.size() - below);
    late.observe_prune_until = -1;
    CHECK_FALSE(train::Trainer::create(setup.views, model, setup.extent, late));
  }
  // Off: nothing is trimmed.
  o.observe_prune_views = 0;
  auto t0 = train::Trainer::create(setup.views, model, setup.extent, o).value();
  CHECK_FALSE(t0.step().value().observe_pruned);
  CHECK(t0.model().size() == model.size());
  o.observe_transmittance = 1;
  CHECK_FALSE(train::Trainer::create(setup.views, model, setup.extent, o));
}

TEST_CASE("train/trainer: the weight prune removes the Gaussians no training pixel needs") {
  auto setup = make_setup();
  const GaussianSet model = surface_with_floater(setup);
  ViewPasses passes(setup);
  const auto largest = splat::largest_blend_weights(*passes.raster, model, passes.cameras,
                                                    passes.options, passes.scratch)
                           .value();
  // A threshold between two of the scores, about a fifth of the model below it.
  std::vector<float> sorted = largest;
  std::sort(sorted.begin(), sorted.end());
  const std::size_t k = sorted.size() / 5;
  REQUIRE(sorted[k - 1] < sorted[k]);
  auto o = quick_options(2);
  o.weight_prune_at = 2;
  o.weight_prune_min = 0.5 * (sorted[k - 1] + sorted[k]);
  o.densify_from = 1000;   // no other structural change
  o.spatial_sort = false;  // the model's order, to compare with
  freeze_learning_rates(o);
  auto t = train::Trainer::create(setup.views, model, setup.extent, o).value();
  CHECK_FALSE(t.step().value().weight_pruned);  // not yet
  CHECK(t.model().size() == model.size());
  const auto st = t.step().value();
  REQUIRE(st.weight_pruned);
  CHECK(*st.weight_pruned == k);
  REQUIRE(t.model().size() == model.size() - k);
  // Exactly the Gaussians at or above the threshold stay, in their order.
  std::size_t j = 0;
  for (std::size_t i = 0; i < model.size(); ++i) {
    if (largest[i] < static_cast<float>(o.weight_prune_min)) continue;
    CHECK(t.model().means[3 * j] == model.means[3 * i]);
    ++j;
  }
  CHECK(j == t.model().size());
  // Off (0) or out of range: nothing pruned, or refused.
  o.weight_prune_at = 0;
  auto t0 = train::Trainer::create(setup.views, model, setup.extent, o).value();
  CHECK_FALSE(t0.step().value().weight_pruned);
  // In the run's final stretch (here its last fifth) it is skipped.
  auto late = o;
  late.iterations = 10;
  late.weight_prune_at = 10;
  auto tl = train::Trainer::create(setup.views, model, setup.extent, late).value();
  for (int i = 0; i < late.iterations; ++i) CHECK_FALSE(tl.step().value().weight_pruned);
  CHECK(tl.model().size() == model.size());
  // weight_prune_applies() says the same (the pipeline's stage key and the log read it): the
  // final stretch is the last min(1000, iterations / 5) iterations.
  CHECK_FALSE(late.weight_prune_applies());
  CHECK(o.weight_prune_at == 0);
  CHECK_FALSE(o.weight_prune_applies());
  train::TrainOptions dflt;  // 7,000 of 30,000
  CHECK(dflt.weight_prune_applies());
  dflt.iterations = 8000;  // 7,000 + 1,000 > 8,000 is false: the last iteration before the stretch
  CHECK(dflt.weight_prune_applies());
  dflt.iterations = 7999;
  CHECK_FALSE(dflt.weight_prune_applies());
  o.weight_prune_at = 2;
  o.weight_prune_min = 1;
  CHECK_FALSE(train::Trainer::create(setup.views, model, setup.extent, o));
}

TEST_CASE("train/trainer: per-image exposure absorbs a brightness change of some photos") {
  // Every other training photo is brightened: exp(0.3)·I + 0.02. With exposure on, those views'
  // (a, b) must move towards it relative to the others, and the renders of the shared model fit
  // the photos better than without it.
  auto setup = make_setup();
  for (std::size_t i = 0; i < setup.views.size(); i += 2)
    for (float& x : setup.views[i].image.data()) x = std::exp(0.3f) * x + 0.02f;
  auto o = quick_options(300);
  o.lr_exposure = 0.02;
  double last_without = 0, last_with = 0;
  train_for(setup, o, nullptr, &last_without);
  o.exposure = true;
  auto t = train::Trainer::create(setup.views, setup.init, setup.extent, o).value();
  for (int i = 0; i < o.iterations; ++i) {
    const auto st = t.step().value();
    if (i >= o.iterations - 20) last_with += st.psnr / 20;
  }
  const auto e = t.exposure();
  double a_bright = 0, a_plain = 0;
  std::size_t n_bright = 0, n_plain = 0;
  for (std::size_t i = 0; i < setup.views.size(); ++i)
    (i % 2 == 0 ? (a_bright += e[2 * i], ++n_bright) : (a_plain += e[2 * i], ++n_plain));
  a_bright /= static_cast<double>(n_bright);
  a_plain /= static_cast<double>(n_plain);
  MESSAGE("mean exposure a: brightened " << a_bright << ", plain " << a_plain
                                         << "; train PSNR last 20: without " << last_without
                                         << " dB, with " << last_with << " dB");
  CHECK(a_bright - a_plain > 0.1);
  CHECK(last_with > last_without + 0.5);
  // Exposure state is part of a checkpoint.
  test::ScratchDir dir("exposure_ckpt");
  REQUIRE(t.save_checkpoint(dir / "c.bin"));
  auto t2 = train::Trainer::create(setup.views, setup.init, setup.extent, o).value();
  REQUIRE(t2.load_checkpoint(dir / "c.bin"));
  CHECK(std::equal(e.begin(), e.end(), t2.exposure().begin(), t2.exposure().end()));
}

TEST_CASE("train/trainer: the whole loss's gradient matches central differences") {
  // Trainer::evaluate() is what step() differentiates: 0.8·L1 + 0.2·(1 − SSIM) of the exposed
  // render exp(a)·I + b plus 100 · the mean smallest scale of the visible Gaussians, checked
  // against central differences of the same float renders for the entries with the largest
  // gradients in each parameter group, on a trained model with non-zero exposures. Left out
  // by design: ignore masks (the SSIM windows of counted pixels read the masked render, but no
  // gradient may reach a masked pixel: tested above) and the geometric terms, whose targets
  // (the depth normal, the neighbour's weights) are held constant and checked in their own
  // tests. A few entries per group sit on the rasterizer's cut-offs (3σ, the 1/255 alpha skip)
  // where the loss jumps; the rasterizer's own tests freeze those decisions, here they are
  // tolerated: a group agrees when the median of its 40 largest entries is within 0.5 %
  // (a wrong weight or chain factor moves them all).
  auto setup = make_setup();
  for (std::size_t i = 0; i < setup.views.size(); i += 2)
    for (float& x : setup.views[i].image.data()) x = std::exp(0.2f) * x + 0.03f;
  auto o = quick_options(60);
  o.densify_from = o.iterations;  // the model keeps its Gaussians
  o.normal_from_iteration = o.mv_from_iteration = 1000000;
  o.exposure = true;
  o.lr_exposure = 0.02;
  o.sh_increase_every = 20;
  const auto trained = [&](const train::TrainOptions& opt) {
    auto t = train::Trainer::create(setup.views, setup.init, setup.extent, opt).value();
    for (int i = 0; i < opt.iterations; ++i) REQUIRE(t.step());
    return t;
  };
  auto t = trained(o);
  REQUIRE(t.active_sh_degree() > 0);
  const GaussianSet base = t.model();
  const std::vector<float> expo(t.exposure().begin(), t.exposure().end());
  REQUIRE(std::abs(expo[0]) > 0.01f);
  const auto an = t.evaluate(0, base, expo).value();
  REQUIRE(an.stats.flatten > 0);

  using Value = double (*)(const train::IterationStats&);
  const Value total = [](const train::IterationStats& st) { return st.loss; };
  // The relative error |fd − g| / max(|fd|, |g|) of each of the `count` entries with the largest
  // |g|, sorted.
  const auto fd_errors = [&](const std::string& name, auto&& param_of,
                             const std::vector<float>& grad, double h, int count, Value value) {
    std::vector<std::size_t> order(grad.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::partial_sort(
        order.begin(), order.begin() + count, order.end(),
        [&](std::size_t a, std::size_t b) { return std::abs(grad[a]) > std::abs(grad[b]); });
    const auto at = [&](double step, std::size_t j) {
      GaussianSet g = base;
      std::vector<float> e = expo;
      param_of(g, e)[j] += static_cast<float>(step);
      return value(t.evaluate(0, g, e).value().stats);
    };
    std::vector<double> err;
    for (int k = 0; k < count; ++k) {
      const std::size_t j = order[static_cast<std::size_t>(k)];
      const double fd = (at(h, j) - at(-h, j)) / (2 * h), g = grad[j];
      err.push_back(std::abs(fd - g) / std::max(std::abs(fd), std::abs(g)));
      if (err.back() > 0.01)
        MESSAGE(name << "[" << j << "]: analytic " << g << ", central difference " << fd);
    }
    std::sort(err.begin(), err.end());
    MESSAGE(name << ": relative error median " << err[err.size() / 2] << ", 75th percentile "
                 << err[err.size() * 3 / 4 - (err.size() > 1)] << ", largest " << err.back());
    return err;
  };
  // A group agrees when its median entry is within 0.5 % (float renders: their noise is ~0.3 %).
  const auto agrees = [](const std::vector<double>& err) { return err[err.size() / 2] < 5e-3; };
  const auto group = [](auto member) {
    return
        [member](GaussianSet& g, std::vector<float>&) -> std::vector<float>& { return g.*member; };
  };
  const auto& gm = an.model;
  CHECK(agrees(fd_errors("means", group(&GaussianSet::means), gm.means, 1e-4, 40, total)));
  CHECK(agrees(
      fd_errors("log_scales", group(&GaussianSet::log_scales), gm.log_scales, 3e-4, 40, total)));
  CHECK(agrees(fd_errors("quats", group(&GaussianSet::quats), gm.quats, 3e-3, 40, total)));
  CHECK(agrees(fd_errors("opacity_logits", group(&GaussianSet::opacity_logits), gm.opacity_logits,
                         1e-3, 40, total)));
  CHECK(agrees(fd_errors("sh", group(&GaussianSet::sh), gm.sh, 1e-3, 40, total)));
  const auto exposure_of = [](GaussianSet&, std::vector<float>& e) -> std::vector<float>& {
    return e;
  };
  CHECK(fd_errors("exposure", exposure_of, an.exposure, 1e-3, 2, total).back() < 1e-2);

  // The flattening term alone: its gradient is the difference to a twin trainer without it (same
  // views and SH degree), against central differences of the term's value.
  auto o_flat0 = o;
  o_flat0.flatten_weight = 0;
  auto twin = trained(o_flat0);
  const auto an0 = twin.evaluate(0, base, expo).value();
  CHECK(an0.stats.flatten == 0);
  CHECK(an0.stats.loss == doctest::Approx(an.stats.loss - an.stats.flatten).epsilon(1e-9));
  std::vector<float> flat_grad(gm.log_scales.size());
  for (std::size_t i = 0; i < flat_grad.size(); ++i)
    flat_grad[i] = gm.log_scales[i] - an0.model.log_scales[i];
  const Value flatten = [](const train::IterationStats& st) { return st.flatten; };
  CHECK(fd_errors("flattening", group(&GaussianSet::log_scales), flat_grad, 1e-3, 40, flatten)
            .back() < 1e-2);
  // Nothing of the optimisation moved.
  CHECK(t.model() == base);
  CHECK(std::equal(expo.begin(), expo.end(), t.exposure().begin(), t.exposure().end()));
  CHECK_FALSE(t.evaluate(setup.views.size(), base, expo));
  CHECK_FALSE(t.evaluate(0, base, std::vector<float>(3, 0.f)));
}

TEST_CASE("tools/train: a photo or mask of the wrong size is named, and no stage folder is left") {
  test::ScratchDir dir("train_bad_sizes");
  const fs::path run = dir / "run";
  fs::copy(small_run(), run, fs::copy_options::recursive);
  const RunDir rd(run);
  const auto scene = tools::load_scene(rd).value();
  const View& v = scene.view(scene.indices(Split::kTrain)[1]);
  const ImageF small(32, 24, 3);
  tools::TrainToolOptions o;
  o.run_dir = run;
  o.stage = "bad";
  o.train.iterations = 5;
  const tools::ToolContext quiet{.tool = "test", .progress_style = ProgressOptions::Style::kSilent};
  // A mask of the wrong size (given as the user's ignore mask of that view).
  const fs::path mask = rd.scene().mask(MaskKind::kIgnoreUser, v.name);
  fs::create_directories(mask.parent_path());
  REQUIRE(write_mask(mask, ImageU8(32, 24, 1)));
  auto scene_json = read_json(rd.scene().scene_json()).value();
  for (auto& jv : scene_json["views"])
    if (jv["name"] == v.name) jv["masks"]["ignore"] = true;
  REQUIRE(write_json(rd.scene().scene_json(), scene_json));
  o.masks = tools::TrainMasks::kAuto;  // the views with an ignore mask use it
  const auto m = tools::run_train(o, quiet);
  REQUIRE_FALSE(m);
  MESSAGE(m.error().what());
  CHECK(m.error().what().find(mask.string()) != std::string::npos);
  CHECK(m.error().what().find("32x24") != std::string::npos);
  CHECK_FALSE(fs::exists(run / "bad"));
  // A photo of the wrong size.
  REQUIRE(write_image(rd.scene().image(v.name), small));
  o.masks = tools::TrainMasks::kNone;
  const auto p = tools::run_train(o, quiet);
  REQUIRE_FALSE(p);
  MESSAGE(p.error().what());
  CHECK(p.error().what().find(rd.scene().image(v.name).string()) != std::string::npos);
  CHECK(p.error().what().find("the photo is 32x24") != std::string::npos);
  CHECK_FALSE(fs::exists(run / "bad"));
}

TEST_CASE(
    "tools/train: a fresh run removes an earlier run's checkpoints; --resume takes the newest") {
  test::ScratchDir dir("train_stale_ckpt");
  const fs::path run = dir / "run";
  fs::copy(small_run(), run, fs::copy_options::recursive);
  tools::TrainToolOptions o;
  o.run_dir = run;
  o.stage = "s";
  o.train.iterations = 30;
  o.checkpoint_every = 10;
  o.train.threads = 2;
  const tools::ToolContext quiet{.tool = "test", .progress_style = ProgressOptions::Style::kSilent};
  // An earlier, longer run's checkpoint, numbered past what this run writes. A finished run
  // removes its checkpoints anyway; what matters is that the fresh run drops it at its start
  // (a kill before the end would otherwise leave it for --resume): the log says so.
  const fs::path ckpts = run / "s" / "checkpoints";
  fs::create_directories(ckpts);
  REQUIRE(write_file_atomic(ckpts / "ckpt_000900.bin", std::string_view("an earlier run")));
  const fs::path log = dir / "log.txt";
  REQUIRE(test::run_command(bin("mvgsr-train") + " " + run.string() +
                            " --iterations 30 --checkpoint-every 10 --stage s -j 2 2> " +
                            log.string()) == 0);
  CHECK(read_file_text(log).value().find("removed 1 checkpoint(s) of an earlier run") !=
        std::string::npos);
  CHECK_FALSE(fs::exists(ckpts / "ckpt_000900.bin"));
  // Past 999,999 iterations the names outgrow %06d: --resume must take the newest by iteration,
  // not by name (ckpt_1000000 < ckpt_999999 as text). A stand-in for the newest that is not a
  // checkpoint makes the resume fail, which shows it was the one picked.
  fs::remove_all(run / "s");
  o.train.iterations = 20;
  REQUIRE(tools::run_train(o, quiet));  // final model; checkpoints are removed at the end
  fs::create_directories(ckpts);
  REQUIRE(write_file_atomic(ckpts / "ckpt_999999.bin", std::string_view("not a checkpoint")));
  REQUIRE(write_file_atomic(ckpts / "ckpt_1000000.bin", std::string_view("newest")));
  o.resume = true;
  const auto r = tools::run_train(o, quiet);
  REQUIRE_FALSE(r);
  MESSAGE(r.error().what());
  CHECK(r.error().what().find("ckpt_1000000.bin") != std::string::npos);
}

TEST_CASE(
    "tools/train: SIGKILL then --resume gives the uninterrupted model and latest.ply is always "
    "whole") {
  test::ScratchDir dir("sigkill");
  const std::string run = small_run().string();
  const std::string common =
      " -q --iterations 160 --checkpoint-every 40 --snapshot-every 20 --densify.from 20 "
      "--densify.every 20 "
      "--densify.until 160 --loss.normal-from 80 -j 2 --stage ";
  REQUIRE(test::run_command(bin("mvgsr-train") + " " + run + common + "straight") == 0);
  // Start the same run, kill it hard once a checkpoint exists, resume.
  const fs::path ckpts = small_run() / "killed" / "checkpoints";
  fs::remove_all(small_run() / "killed");
  REQUIRE(test::run_command(bin("mvgsr-train") + " " + run + common + "killed & echo $! > " +
                            (dir / "pid").string()) == 0);
  const std::string pid = read_file_text(dir / "pid").value();
  bool killed = false;
  for (int wait = 0; wait < 600 && !killed; ++wait) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (fs::exists(ckpts / "ckpt_000080.bin")) {
      REQUIRE(test::run_command("kill -9 " + pid) == 0);
      killed = true;
    }
  }
  REQUIRE(killed);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  CHECK_FALSE(fs::exists(small_run() / "killed" / "manifest.json"));
  const auto snapshot = read_gaussian_ply(small_run() / "killed" / "latest.ply");
  CHECK_MESSAGE(snapshot, "latest.ply must be a whole file after SIGKILL");
  REQUIRE(test::run_command(bin("mvgsr-train") + " " + run + common + "killed --resume") == 0);
  const auto a = read_gaussian_ply(small_run() / "straight" / "point_cloud.ply").value();
  const auto b = read_gaussian_ply(small_run() / "killed" / "point_cloud.ply").value();
  CHECK(a == b);
  const auto m = read_manifest(RunDir(small_run()), "killed").value();
  CHECK(m.summary["resumed_from"].get<int>() >= 80);
  // The time of the killed invocation up to its checkpoint counts in the total.
  MESSAGE("resumed run: " << m.summary["seconds"].get<double>() << " s in all, "
                          << m.summary["seconds_this_invocation"].get<double>()
                          << " s after the resume");
  CHECK(m.summary["seconds"].get<double>() > m.summary["seconds_this_invocation"].get<double>());
  CHECK(m.elapsed_s == m.summary["seconds"].get<double>());
  CHECK(m.summary["peak_rss_bytes"].get<std::size_t>() > 0);
  // The final model supersedes the checkpoints and their records.
  CHECK(fs::is_empty(ckpts));
}
