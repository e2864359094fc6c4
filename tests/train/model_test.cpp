#include "mvgsr/train/model.h"

#include <doctest/doctest.h>

#include <cmath>
#include <span>
#include <vector>

#include "mvgsr/train/adam.h"
#include "mvgsr/train/init.h"

using namespace mvgsr;
using namespace mvgsr::train;

TEST_CASE("train/adam: matches the closed form of the first steps and minimises a quadratic") {
  // First step of Adam moves every parameter by exactly lr · sign(g) (bias correction).
  std::vector<float> p = {1.f, -2.f, 3.f};
  const std::vector<float> g = {0.5f, -4.f, 1e-3f};
  AdamState st;
  st.resize(3);
  adam_step(p, g, st, 0.1f);
  CHECK(p[0] == doctest::Approx(0.9f));
  CHECK(p[1] == doctest::Approx(-1.9f));
  CHECK(p[2] == doctest::Approx(2.9f));
  // Converges on f(x) = Σ (x - c)².
  std::vector<float> x = {5.f, -5.f};
  AdamState s2;
  s2.resize(2);
  for (int it = 0; it < 2000; ++it) {
    const std::vector<float> grad = {2 * (x[0] - 1.f), 2 * (x[1] + 0.5f)};
    adam_step(x, grad, s2, 0.05f);
  }
  CHECK(x[0] == doctest::Approx(1.f).epsilon(1e-3));
  CHECK(x[1] == doctest::Approx(-0.5f).epsilon(1e-3));
  // Untouched Gaussians keep parameters and moments.
  std::vector<float> q = {1.f, 1.f, 2.f, 2.f};
  AdamState s3;
  s3.resize(2, 2);  // two items of two entries
  REQUIRE(s3.steps.size() == 2);
  const std::vector<std::uint8_t> touched = {0, 1};
  adam_step(q, std::vector<float>{1.f, 1.f, 1.f, 1.f}, s3, 0.1f, {}, touched, 2);
  CHECK(q[0] == 1.f);
  CHECK(s3.steps[0] == 0);
  CHECK(s3.steps[1] == 1);
  CHECK(s3.m[0] == 0.f);
  CHECK(q[2] == doctest::Approx(1.9f));
}

TEST_CASE("train/adam: the flat dense paths give the per-item path's bits") {
  // touched = all ones forces the per-item path everywhere; the dense call (no touched list) takes
  // the flat path with one correction pair for chunks whose items share their step count and
  // the per-element path for the others. Both must agree bit for bit, with and without column
  // rates. (a) 3000 items × stride 48 over several 16k-element chunks, one chunk mixed (items
  // 416-418); (b) strides 3 and 1 with a step count per item as a spatially sorted model has
  // them (1..700: counts 512 apart share a slot of the correction table).
  struct Case {
    std::size_t items, stride;
    bool per_item_counts;
  };
  for (const Case cs : {Case{3000, 48, false}, Case{20000, 3, true}, Case{40000, 1, true}})
    for (const bool columns : {false, true}) {
      CAPTURE(cs.stride);
      CAPTURE(columns);
      const std::size_t items = cs.items, S = cs.stride, n = items * S;
      std::vector<float> p(n), g(n);
      for (std::size_t i = 0; i < n; ++i) {
        p[i] = std::sin(0.37f * static_cast<float>(i));
        g[i] = std::cos(0.11f * static_cast<float>(i)) * (i % 7 == 0 ? 1e-6f : 1.f);
      }
      AdamState a;
      a.resize(items, S);
      REQUIRE(a.steps.size() == items);
      for (std::size_t i = 0; i < items; ++i)
        a.steps[i] = cs.per_item_counts     ? static_cast<std::uint32_t>(1 + i * 37 % 700)
                     : i >= 416 && i <= 418 ? 3
                                            : 5;
      a.m.assign(n, 0.01f);
      a.v.assign(n, 0.02f);
      AdamState b = a;
      const auto steps0 = a.steps;
      std::vector<float> pa = p, pb = p;
      std::vector<float> scale(S, 1.f);
      scale[0] = 20.f;
      const std::span<const float> cols =
          columns ? std::span<const float>(scale) : std::span<const float>();
      const std::vector<std::uint8_t> all(items, 1);
      for (int rep = 0; rep < 3; ++rep) {
        adam_step(pa, g, a, 0.01f, {}, {}, static_cast<int>(S), cols, 2);
        adam_step(pb, g, b, 0.01f, {}, all, static_cast<int>(S), cols, 2);
      }
      CHECK(pa == pb);
      CHECK(a == b);
      CHECK(pa != p);
      for (std::size_t i = 0; i < items; i += 97) CHECK(a.steps[i] == steps0[i] + 3);
    }
}

TEST_CASE("train/adam: stepping only the active columns gives the full step's bits") {
  // SH bands above the active degree: zero gradient and zero moments, where a full step leaves
  // entry and moments as they are. Stepping the first `active` columns of each item must give
  // the full step's bits, dense (one shared step count, and mixed counts) and sparse.
  const std::size_t items = 3000, S = 48;
  for (const std::size_t active : {3u, 12u, 27u, 48u})
    for (const bool mixed : {false, true})
      for (const bool sparse : {false, true}) {
        CAPTURE(active);
        CAPTURE(mixed);
        CAPTURE(sparse);
        const std::size_t n = items * S;
        std::vector<float> p(n), g(n, 0.f);
        AdamState a;
        a.resize(items, S);
        for (std::size_t i = 0; i < n; ++i) {
          p[i] = std::sin(0.37f * static_cast<float>(i));
          if (i % S < active) {
            g[i] = std::cos(0.11f * static_cast<float>(i));
            a.m[i] = 0.01f * std::sin(0.05f * static_cast<float>(i));
            a.v[i] = 0.02f + 0.01f * std::cos(0.03f * static_cast<float>(i));
          }
        }
        for (std::size_t i = 0; i < items; ++i)
          a.steps[i] = mixed ? static_cast<std::uint32_t>(1 + i * 37 % 700) : 5;
        std::vector<std::uint8_t> touched;
        if (sparse)
          for (std::size_t i = 0; i < items; ++i) touched.push_back(i % 3 != 0);
        std::vector<float> scale(S, 0.05f);
        scale[0] = scale[1] = scale[2] = 1.f;
        AdamState b = a;
        std::vector<float> pa = p, pb = p;
        for (int rep = 0; rep < 3; ++rep) {
          adam_step(pa, g, a, 0.01f, {}, touched, static_cast<int>(S), scale, 2);
          adam_step(pb, g, b, 0.01f, {}, touched, static_cast<int>(S), scale, 2,
                    static_cast<int>(active));
        }
        CHECK(pa == pb);
        CHECK(a == b);
        CHECK(pa != p);
      }
}

TEST_CASE("train/schedule: exponential learning rate hits both ends log-linearly") {
  CHECK(exponential_lr(0, 1.6e-4, 1.6e-6, 30000) == doctest::Approx(1.6e-4));
  CHECK(exponential_lr(30000, 1.6e-4, 1.6e-6, 30000) == doctest::Approx(1.6e-6));
  CHECK(exponential_lr(15000, 1.6e-4, 1.6e-6, 30000) == doctest::Approx(1.6e-5));
}

TEST_CASE("train/init: Gaussians at the points with scales from the 3 nearest neighbours") {
  // A regular grid with spacing 0.1: every interior point has 6 neighbours at 0.1.
  std::vector<ScenePoint> pts;
  for (int x = 0; x < 5; ++x)
    for (int y = 0; y < 5; ++y)
      for (int z = 0; z < 5; ++z)
        pts.push_back({Vec3(0.1 * x, 0.1 * y, 0.1 * z), Eigen::Vector3f(0.75f, 0.5f, 0.25f)});
  const auto g = init_from_points(pts, {}).value();
  REQUIRE(g.size() == 125);
  const std::size_t centre = 2 * 25 + 2 * 5 + 2;
  CHECK(std::exp(g.log_scales[3 * centre]) == doctest::Approx(0.1).epsilon(1e-5));
  CHECK(g.means[3 * centre + 2] == doctest::Approx(0.2f));
  CHECK(0.5f + kShC0 * g.sh[centre * 48] == doctest::Approx(0.75f));
  CHECK(1 / (1 + std::exp(-g.opacity_logits[0])) == doctest::Approx(0.1f));
  CHECK(g.quats[4 * centre] == 1.f);
  const auto rnd = random_init_points({.random_points = 1000, .random_radius = 2.0});
  for (const auto& p : rnd) CHECK(p.position.norm() <= 2.0);
}

TEST_CASE("train/densify: clone, split and prune keep parameters and optimiser state aligned") {
  GaussianSet g;
  g.sh_degree = 0;
  g.resize(4);
  for (std::size_t i = 0; i < 4; ++i) {
    g.means[3 * i] = static_cast<float>(i);
    g.quats[4 * i] = 1.f;
    g.opacity_logits[i] = 2.f;
    g.sh[3 * i] = static_cast<float>(10 * i);
  }
  g.log_scales[3 * 1] = g.log_scales[3 * 1 + 1] = g.log_scales[3 * 1 + 2] =
      std::log(0.0005f);  // small: clone
  g.log_scales[3 * 2] = g.log_scales[3 * 2 + 1] = g.log_scales[3 * 2 + 2] =
      std::log(0.05f);         // big: split
  g.opacity_logits[3] = -8.f;  // transparent: prune
  auto s = make_train_state(g);
  for (std::size_t i = 0; i < 4; ++i) {
    s.denom[i] = 2;
    s.grad_accum[i] = i == 1 || i == 2 ? 0.001f : 0.f;
    s.sh.m[3 * i] = static_cast<float>(i);  // tag the moments to follow them
  }
  Rng rng(1);
  const auto rep = densify_and_prune(s, {}, 1.0, false, rng);
  CHECK(rep.cloned == 1);
  CHECK(rep.split == 1);
  CHECK(rep.pruned == 1);
  // Left: 0, 1, clone of 1, two halves of 2 (3 pruned).
  REQUIRE(s.size() == 5);
  CHECK(s.params.means[0] == 0.f);
  CHECK(s.params.means[3] == 1.f);
  CHECK(s.sh.m[3] == 1.f);          // moments moved with Gaussian 1
  CHECK(s.params.means[6] == 1.f);  // the clone sits on its parent
  CHECK(s.sh.m[6] == 0.f);          // with fresh state
  CHECK(s.params.sh[9] == 20.f);    // split children keep the colour of 2
  CHECK(std::exp(s.params.log_scales[9]) == doctest::Approx(0.05f / 1.6f));
  CHECK(s.grad_accum == std::vector<float>(5, 0.f));
  // Opacity reset clamps and clears the moments.
  reset_opacity(s, 0.01f);
  for (std::size_t i = 0; i < s.size(); ++i)
    CHECK(1 / (1 + std::exp(-s.params.opacity_logits[i])) <= doctest::Approx(0.01f));
}

TEST_CASE("train/reorder: parameters, moments, step counts and statistics move together") {
  GaussianSet g;
  g.sh_degree = 1;
  g.resize(5);
  auto s = make_train_state(g);
  const std::size_t k3 = 12;
  for (std::size_t i = 0; i < 5; ++i) {
    const auto v = static_cast<float>(i);
    s.params.means[3 * i + 2] = v;
    s.params.log_scales[3 * i] = -v;
    s.params.quats[4 * i + 3] = 2 * v;
    s.params.opacity_logits[i] = 3 * v;
    s.params.sh[k3 * i + 11] = 4 * v;
    s.means.m[3 * i + 1] = 5 * v;
    s.sh.v[k3 * i + 7] = 6 * v;
    s.quats.steps[i] = static_cast<std::uint32_t>(10 + i);
    s.opacity.m[i] = 7 * v;
    s.grad_accum[i] = 8 * v;
    s.abs_grad_accum[i] = 9 * v;
    s.max_radius[i] = 11 * v;
    s.denom[i] = static_cast<std::uint32_t>(20 + i);
  }
  const std::vector<std::uint32_t> order{3, 0, 4, 1, 2};
  auto r = s;
  reorder(r, order);
  for (std::size_t k = 0; k < 5; ++k) {
    CAPTURE(k);
    const auto v = static_cast<float>(order[k]);
    CHECK(r.params.means[3 * k + 2] == v);
    CHECK(r.params.log_scales[3 * k] == -v);
    CHECK(r.params.quats[4 * k + 3] == 2 * v);
    CHECK(r.params.opacity_logits[k] == 3 * v);
    CHECK(r.params.sh[k3 * k + 11] == 4 * v);
    CHECK(r.means.m[3 * k + 1] == 5 * v);
    CHECK(r.sh.v[k3 * k + 7] == 6 * v);
    CHECK(r.quats.steps[k] == 10 + order[k]);
    CHECK(r.opacity.m[k] == 7 * v);
    CHECK(r.grad_accum[k] == 8 * v);
    CHECK(r.abs_grad_accum[k] == 9 * v);
    CHECK(r.max_radius[k] == 11 * v);
    CHECK(r.denom[k] == 20 + order[k]);
  }
  // The inverse permutation restores the state.
  std::vector<std::uint32_t> inverse(5);
  for (std::uint32_t k = 0; k < 5; ++k) inverse[order[k]] = k;
  reorder(r, inverse);
  CHECK(r == s);
}

TEST_CASE(
    "train/densify: the one-gather densification equals clone, split, prune and sort in "
    "turn, bit for bit, on any thread count") {
  // 6000 Gaussians of degree 3 with every case: small/big, over/under either gradient
  // threshold, transparent, too large on screen or in the world; moments, step counts and
  // statistics all distinct so a misplaced row shows.
  constexpr std::size_t n = 6000;
  const TrainState tagged = random_train_state(n, 3, 7);
  DensifyOptions o;
  o.percent_dense = 0.01f;
  for (const std::size_t cap : {std::size_t{3'000'000}, n + 700})
    for (const bool prune_large : {false, true})
      for (const bool sort : {false, true}) {
        CAPTURE(cap);
        CAPTURE(prune_large);
        CAPTURE(sort);
        o.max_gaussians = cap;
        auto ref = tagged;
        Rng rng_ref(11);
        const auto want = densify_and_prune_stepwise(ref, o, 1.0, prune_large, rng_ref, sort);
        CHECK(want.pruned > 100);
        if (cap > 2 * n) {
          CHECK(want.cloned > 100);
          CHECK(want.split > 100);
        } else {
          CHECK(want.cloned + want.split == cap - n);  // the cap holds
        }
        for (const int threads : {1, 2, 3}) {
          CAPTURE(threads);
          auto got = tagged;
          Rng rng(11);
          const auto rep = densify_and_prune(got, o, 1.0, prune_large, rng, sort, threads);
          CHECK(rep.cloned == want.cloned);
          CHECK(rep.split == want.split);
          CHECK(rep.pruned == want.pruned);
          CHECK(got == ref);
          CHECK(rng.next_u64() == Rng(rng_ref).next_u64());  // the same draws
        }
      }
}
