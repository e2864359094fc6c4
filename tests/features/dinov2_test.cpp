#include "mvgsr/features/dinov2.h"

#include <doctest/doctest.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <random>
#include <string>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/features/safetensors.h"
#include "mvgsr/io/npz.h"
#include "test_util.h"

using namespace mvgsr;
using namespace mvgsr::features;

namespace {

bool have_torch() {
  static const bool ok =
      test::run_command("/usr/bin/python3 -c 'import torch, numpy' >/dev/null 2>&1") == 0;
  return ok;
}

std::string reference_script() {
  return (test::source_dir() / "tests" / "features" / "dinov2_reference.py").string();
}

/// Runs the torch reference; false (with a message) when it fails.
bool run_reference(const std::string& cmd, const test::ScratchDir& dir) {
  const std::string log = (dir / (cmd + ".log")).string();
  const int rc = test::run_command("/usr/bin/python3 " + reference_script() + " " + cmd + " " +
                                   dir.path().string() + " >" + log + " 2>&1");
  if (rc != 0) {
    const auto text = read_file_text(log);
    MESSAGE("torch reference failed (" << rc << "): " << (text ? *text : std::string("?")));
  }
  return rc == 0;
}

struct Arch {
  int c = 64, depth = 2, heads = 4, patch = 14, grid = 37;
  bool swiglu = false;
  [[nodiscard]] int hidden() const {
    // transformers: 4C for the MLP, (int(4C·2/3) + 7) // 8 · 8 for SwiGLU.
    return swiglu ? (static_cast<int>(4 * c * 2 / 3) + 7) / 8 * 8 : 4 * c;
  }
};

/// Random weights in the Dinov2Model layout, scaled so that every part matters: unit-variance
/// linear maps (std 1/√in), query/key larger (attention far from uniform), LayerNorm affine and
/// LayerScale 0.1..1 (blocks change the tokens), position embeddings as large as the patch
/// embeddings (their interpolation shows in the output).
std::map<std::string, Tensor> random_weights(const Arch& a, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0, 1);
  std::uniform_real_distribution<float> uni(0.1f, 1.0f);
  const auto trunc = [&](float std_dev) {
    float v;
    do v = normal(rng);
    while (std::abs(v) > 2);
    return v * std_dev;
  };
  std::map<std::string, Tensor> t;
  const auto fill = [&](const std::string& name, std::vector<std::int64_t> shape, auto&& gen) {
    Tensor x;
    x.shape = std::move(shape);
    x.data.resize(static_cast<std::size_t>(x.numel()));
    for (float& v : x.data) v = gen();
    t[name] = std::move(x);
  };
  const std::int64_t c = a.c, p = a.patch, h = a.hidden();
  const auto linear = [&](const std::string& name, std::int64_t out, std::int64_t in,
                          float gain = 1) {
    const float s = gain / std::sqrt(static_cast<float>(in));
    fill(name + ".weight", {out, in}, [&] { return trunc(s); });
    fill(name + ".bias", {out}, [&] { return trunc(0.1f); });
  };
  fill("embeddings.cls_token", {1, 1, c}, [&] { return trunc(0.5f); });
  fill("embeddings.mask_token", {1, c}, [&] { return 0.0f; });
  fill("embeddings.position_embeddings", {1, 1 + a.grid * a.grid, c}, [&] { return trunc(0.5f); });
  linear("embeddings.patch_embeddings.projection", c, 3 * p * p);
  t["embeddings.patch_embeddings.projection.weight"].shape = {c, 3, p, p};
  for (int i = 0; i < a.depth; ++i) {
    const std::string l = "encoder.layer." + std::to_string(i) + ".";
    fill(l + "norm1.weight", {c}, [&] { return 1 + trunc(0.2f); });
    fill(l + "norm1.bias", {c}, [&] { return trunc(0.2f); });
    linear(l + "attention.attention.query", c, c, 2.0f);
    linear(l + "attention.attention.key", c, c, 2.0f);
    linear(l + "attention.attention.value", c, c);
    linear(l + "attention.output.dense", c, c);
    fill(l + "layer_scale1.lambda1", {c}, [&] { return uni(rng); });
    fill(l + "norm2.weight", {c}, [&] { return 1 + trunc(0.2f); });
    fill(l + "norm2.bias", {c}, [&] { return trunc(0.2f); });
    if (a.swiglu) {
      linear(l + "mlp.weights_in", 2 * h, c);
      linear(l + "mlp.weights_out", c, h);
    } else {
      linear(l + "mlp.fc1", h, c);
      linear(l + "mlp.fc2", c, h);
    }
    fill(l + "layer_scale2.lambda1", {c}, [&] { return uni(rng); });
  }
  fill("layernorm.weight", {c}, [&] { return 1 + trunc(0.2f); });
  fill("layernorm.bias", {c}, [&] { return trunc(0.2f); });
  return t;
}

/// A smooth colour pattern with some noise, sRGB 0..1.
ImageF test_image(int width, int height, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-0.08f, 0.08f);
  ImageF img(width, height, 3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c) {
        const float base = 0.5f + 0.35f * std::sin(0.11f * x + 1.3f * c + 0.2f * seed) *
                                      std::cos(0.07f * y - 0.5f * c);
        img.at(x, y, c) = std::clamp(base + u(rng), 0.0f, 1.0f);
      }
  return img;
}

struct Agreement {
  double max_abs = 0, max_ref = 0, max_token_rel = 0;
  [[nodiscard]] double rel() const { return max_abs / max_ref; }
};

/// Max |a − b| over max |b|, and the largest per-token ‖a − b‖ / ‖b‖.
Agreement compare(const std::vector<float>& a, const NpyArray& b, int channels) {
  REQUIRE(a.size() == b.data.size());
  Agreement r;
  for (std::size_t t = 0; t < a.size(); t += channels) {
    double diff = 0, ref = 0;
    for (int k = 0; k < channels; ++k) {
      const double d = a[t + k] - b.data[t + k];
      r.max_abs = std::max(r.max_abs, std::abs(d));
      r.max_ref = std::max(r.max_ref, std::abs(b.data[t + k]));
      diff += d * d;
      ref += b.data[t + k] * b.data[t + k];
    }
    r.max_token_rel = std::max(r.max_token_rel, std::sqrt(diff / ref));
  }
  return r;
}

std::string mode_name(PosInterpolation m) {
  return m == PosInterpolation::kSize ? "size" : "offset";
}

struct ForwardCase {
  const Dinov2Model* model;
  ImageF image;
  int width, height;  ///< network input size
};

/// Runs C++ and torch (one Python process for all cases) and checks the agreement of the patch
/// and class tokens: max |diff| / max |ref| and the largest per-token relative error below `tol`.
void check_against_torch(const test::ScratchDir& dir, const std::vector<ForwardCase>& cases,
                         double tol) {
  const auto& cfg0 = cases.front().model->config();
  Json list = Json::array();
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const auto& c = cases[k];
    const std::string image = "image_" + std::to_string(k) + ".npy";
    REQUIRE(write_file_atomic(dir / image, encode_npy_image(c.image)));
    list.push_back({{"image", image},
                    {"width", c.width},
                    {"height", c.height},
                    {"mode", mode_name(c.model->config().pos_interpolation)}});
  }
  REQUIRE(write_json(dir / "args.json",
                     Json{{"heads", cfg0.heads}, {"eps", cfg0.layer_norm_eps}, {"cases", list}}));
  REQUIRE(run_reference("forward", dir));
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const auto& c = cases[k];
    const auto& cfg = c.model->config();
    const auto ref_patch = read_npy(dir / ("patch_" + std::to_string(k) + ".npy"));
    const auto ref_cls = read_npy(dir / ("cls_" + std::to_string(k) + ".npy"));
    REQUIRE(ref_patch);
    REQUIRE(ref_cls);
    const Dinov2Tokens t = c.model->run(c.image, c.width, c.height, 2);
    REQUIRE(ref_patch->shape == std::vector<std::size_t>{static_cast<std::size_t>(t.grid_height),
                                                         static_cast<std::size_t>(t.grid_width),
                                                         static_cast<std::size_t>(t.channels)});
    const Agreement ap = compare(t.patch, *ref_patch, t.channels);
    const Agreement ac = compare(t.cls, *ref_cls, t.channels);
    MESSAGE("C=" << cfg.embed_dim << " depth " << cfg.depth << " heads " << cfg.heads
                 << (cfg.swiglu ? std::string(" swiglu") : std::string()) << " pos "
                 << mode_name(cfg.pos_interpolation) << ", " << c.image.width() << "x"
                 << c.image.height() << " -> " << c.width << "x" << c.height << " (" << t.grid_width
                 << "x" << t.grid_height << " patches): max|diff|/max|ref| patch " << ap.rel()
                 << ", per-token rel " << ap.max_token_rel << ", cls " << ac.rel());
    CHECK(ap.rel() < tol);
    CHECK(ap.max_token_rel < tol);
    CHECK(ac.rel() < tol);
  }
}

}  // namespace

TEST_CASE("features/dinov2: small ViT matches a torch reference (grids, interpolation modes)") {
  if (!have_torch()) {
    MESSAGE("torch not available under /usr/bin/python3 (Debian python3-torch); skipped");
    return;
  }
  test::ScratchDir dir("dinov2_small");
  const Arch arch{.c = 64, .depth = 2, .heads = 4};
  REQUIRE(write_safetensors(dir / "model.safetensors", random_weights(arch, 11)));
  // The head count comes from config.json beside the weights, as in a Hugging Face download.
  REQUIRE(write_json(
      dir / "config.json",
      Json{{"num_attention_heads", 4}, {"layer_norm_eps", 1e-6}, {"hidden_act", "gelu"}}));
  std::vector<Dinov2Model> models;
  for (const auto mode : {PosInterpolation::kSize, PosInterpolation::kScaleFactorOffset}) {
    auto model = Dinov2Model::load(dir / "model.safetensors", {.pos_interpolation = mode});
    REQUIRE(model);
    CHECK(model->config().heads == 4);
    CHECK(model->config().depth == 2);
    CHECK(model->config().pos_grid == 37);
    CHECK(model->config().mlp_hidden == 256);
    models.push_back(std::move(*model));
  }
  const Dinov2Model* by_size = &models[0];
  const Dinov2Model* by_offset = &models[1];
  std::vector<ForwardCase> cases;
  const auto add = [&](const Dinov2Model* m, int img_w, int img_h, int long_side) {
    const auto [w, h] = dinov2_input_size(img_w, img_h, long_side);
    cases.push_back({m, test_image(img_w, img_h, static_cast<std::uint32_t>(cases.size())), w, h});
  };
  add(by_size, 100, 75, 98);      // 7×5 patches, shrunk
  add(by_offset, 100, 75, 98);    // the same with the legacy +0.1 interpolation
  add(by_offset, 200, 90, 0);     // 14×6, sides rounded down to multiples of 14
  add(by_size, 30, 20, 56);       // 4×3, enlarged
  add(by_offset, 518, 518, 518);  // the native 37×37 grid: no interpolation in either mode
  check_against_torch(dir, cases, 1e-4);
}

TEST_CASE("features/dinov2: SwiGLU FFN (giant layout), bf16 weights, 'dinov2.' prefix") {
  if (!have_torch()) {
    MESSAGE("torch not available under /usr/bin/python3; skipped");
    return;
  }
  test::ScratchDir dir("dinov2_swiglu");
  const Arch arch{.c = 48, .depth = 2, .heads = 3, .swiglu = true};
  auto weights = random_weights(arch, 12);
  // The reference reads the same bf16 values, so the check stays exact to float32 rounding.
  REQUIRE(write_safetensors(dir / "model.safetensors", weights, TensorDtype::kBF16));
  auto model =
      Dinov2Model::load(dir / "model.safetensors",
                        {.heads = 3, .pos_interpolation = PosInterpolation::kScaleFactorOffset});
  REQUIRE(model);
  CHECK(model->config().swiglu);
  CHECK(model->config().mlp_hidden == 128);
  check_against_torch(dir, {{&*model, test_image(90, 64, 6), 84, 56}}, 1e-4);

  std::map<std::string, Tensor> prefixed;
  for (auto& [name, t] : weights) prefixed["dinov2." + name] = t;
  REQUIRE(write_safetensors(dir / "prefixed.safetensors", prefixed, TensorDtype::kBF16));
  auto model2 =
      Dinov2Model::load(dir / "prefixed.safetensors",
                        {.heads = 3, .pos_interpolation = PosInterpolation::kScaleFactorOffset});
  REQUIRE(model2);
  const ImageF img = test_image(84, 56, 6);
  CHECK(model2->run(img, 84, 56, 1).patch == model->run(img, 84, 56, 1).patch);
}

TEST_CASE("features/dinov2: ViT-S/14 size matches torch and is timed at 518x392 on 2 threads") {
  test::ScratchDir dir("dinov2_vits");
  const Arch arch{.c = 384, .depth = 12, .heads = 6};
  REQUIRE(write_safetensors(dir / "model.safetensors", random_weights(arch, 13)));
  auto model = Dinov2Model::load(dir / "model.safetensors");  // heads: 384 / 64 = 6
  REQUIRE(model);
  CHECK(model->config().heads == 6);
  CHECK(model->config().depth == 12);
  CHECK(model->config().mlp_hidden == 1536);

  // Timing: an 800×600 photo resized to 518×392 (37×28 patches, 1037 tokens), 2 threads.
  const ImageF photo = test_image(800, 600, 7);
  const auto [w, h] = dinov2_input_size(800, 600, 518);
  REQUIRE(w == 518);
  REQUIRE(h == 392);
  const int max_threads_before = omp_get_max_threads();
  double best = 1e9, cpu = 0;
  Dinov2Tokens t1;
  for (int rep = 0; rep < 2; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    t1 = model->run(photo, w, h, 2);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (wall < best) {
      best = wall;
      cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    }
  }
  // On a shared machine the wall time includes waiting for a core; CPU time is both threads' work.
  MESSAGE("ViT-S/14 random weights, 800x600 -> 518x392 (1037 tokens), 2 threads: "
          << best << " s wall per image, " << cpu << " s CPU");
  CHECK(t1.grid_width == 37);
  CHECK(t1.grid_height == 28);
  // The workers' omp_set_num_threads(1) (single-threaded Eigen inside) does not leak out.
  CHECK(omp_get_max_threads() == max_threads_before);
  // Any thread count gives bit-identical tokens (fixed chunking).
  const ImageF small = test_image(150, 110, 8);
  const auto [sw, sh] = dinov2_input_size(150, 110, 140);
  CHECK(model->run(small, sw, sh, 1).patch == model->run(small, sw, sh, 2).patch);

  if (!have_torch()) {
    MESSAGE("torch not available under /usr/bin/python3; torch comparison skipped");
    return;
  }
  check_against_torch(dir, {{&*model, small, sw, sh}}, 1e-4);
}

TEST_CASE(
    "features/dinov2: position-grid interpolation matches torch bicubic on non-square grids") {
  if (!have_torch()) {
    MESSAGE("torch not available under /usr/bin/python3; skipped");
    return;
  }
  test::ScratchDir dir("dinov2_interp");
  const int m = 37, c = 5;
  std::mt19937 rng(21);
  std::normal_distribution<float> n(0, 1);
  std::vector<float> grid(static_cast<std::size_t>(m) * m * c);
  for (float& v : grid) v = n(rng);
  const std::array<std::size_t, 3> shape = {m, m, c};
  REQUIRE(write_file_atomic(dir / "grid.npy", encode_npy_f32(grid, shape)));
  struct Case {
    int h, w;
    PosInterpolation mode;
  };
  const std::vector<Case> cases = {
      {28, 37, PosInterpolation::kSize}, {28, 37, PosInterpolation::kScaleFactorOffset},
      {9, 13, PosInterpolation::kSize},  {9, 13, PosInterpolation::kScaleFactorOffset},
      {50, 41, PosInterpolation::kSize}, {50, 41, PosInterpolation::kScaleFactorOffset},
      {1, 5, PosInterpolation::kSize},   {37, 37, PosInterpolation::kScaleFactorOffset}};
  Json j = Json::array();
  for (const auto& cs : cases) j.push_back({cs.h, cs.w, mode_name(cs.mode)});
  REQUIRE(write_json(dir / "cases.json", j));
  REQUIRE(run_reference("interp", dir));
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const auto& cs = cases[k];
    CAPTURE(cs.h);
    CAPTURE(cs.w);
    CAPTURE(mode_name(cs.mode));
    const auto ref = read_npy(dir / ("interp_" + std::to_string(k) + ".npy"));
    REQUIRE(ref);
    const auto out = interpolate_position_grid(grid, m, m, c, cs.h, cs.w, cs.mode);
    const Agreement a = compare(out, *ref, c);
    CHECK(a.max_abs < 1e-5 * a.max_ref);
  }
  // The two modes differ off the native grid (otherwise the check above could not tell them apart).
  const auto a = interpolate_position_grid(grid, m, m, c, 28, 37, PosInterpolation::kSize);
  const auto b =
      interpolate_position_grid(grid, m, m, c, 28, 37, PosInterpolation::kScaleFactorOffset);
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    d = std::max(d, static_cast<double>(std::abs(a[i] - b[i])));
  CHECK(d > 1e-2);
}

TEST_CASE("features/dinov2: antialiased bilinear resize matches torch F.interpolate") {
  if (!have_torch()) {
    MESSAGE("torch not available under /usr/bin/python3; skipped");
    return;
  }
  test::ScratchDir dir("dinov2_resize");
  const ImageF img = test_image(101, 77, 9);
  REQUIRE(write_file_atomic(dir / "image.npy", encode_npy_image(img)));
  const std::vector<std::pair<int, int>> sizes = {{70, 98}, {29, 37}, {120, 150}, {40, 101}};
  Json j = Json::array();
  for (const auto& [h, w] : sizes) j.push_back({h, w});
  REQUIRE(write_json(dir / "cases.json", j));
  REQUIRE(run_reference("resize", dir));
  for (std::size_t k = 0; k < sizes.size(); ++k) {
    const auto [h, w] = sizes[k];
    CAPTURE(w);
    CAPTURE(h);
    const auto ref = read_npy(dir / ("resize_" + std::to_string(k) + ".npy"));
    REQUIRE(ref);
    const ImageF out = resize_bilinear_antialias(img, w, h);
    const std::vector<float> v(out.data().begin(), out.data().end());
    CHECK(compare(v, *ref, 3).max_abs < 1e-5);
  }
}

TEST_CASE("features/dinov2: load errors name the weights file and the tensor") {
  test::ScratchDir dir("dinov2_errors");
  const Arch arch{.c = 32, .depth = 2, .heads = 2, .grid = 4};
  const auto weights = random_weights(arch, 14);
  const auto write_variant = [&](const std::string& file, auto&& edit) {
    auto w = weights;
    edit(w);
    REQUIRE(write_safetensors(dir / file, w));
    return dir / file;
  };
  {
    const auto p = write_variant("ok.safetensors", [](auto&) {});
    auto m = Dinov2Model::load(p, {.heads = 2});
    REQUIRE(m);
    CHECK(m->config().pos_grid == 4);
    CHECK(m->config().patch_size == 14);
    // No config.json and no option: 32 / 64 heads is impossible.
    const auto r = Dinov2Model::load(p);
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kInvalidArgument);
    CHECK(r.error().what().find("ok.safetensors") != std::string::npos);
  }
  {
    const auto p = write_variant("missing.safetensors",
                                 [](auto& w) { w.erase("encoder.layer.1.mlp.fc2.bias"); });
    const auto r = Dinov2Model::load(p, {.heads = 2});
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kNotFound);
    CHECK(r.error().what().find("missing.safetensors") != std::string::npos);
    CHECK(r.error().what().find("encoder.layer.1.mlp.fc2.bias") != std::string::npos);
  }
  {
    const auto p = write_variant("shape.safetensors", [](auto& w) {
      auto& t = w["encoder.layer.0.layer_scale1.lambda1"];
      t.shape = {33};
      t.data.push_back(0.5f);
    });
    const auto r = Dinov2Model::load(p, {.heads = 2});
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kInconsistent);
    CHECK(r.error().what().find("shape.safetensors") != std::string::npos);
    CHECK(r.error().what().find("layer_scale1.lambda1") != std::string::npos);
  }
  {
    const auto p = write_variant("regs.safetensors", [](auto& w) {
      w["embeddings.register_tokens"] = Tensor{{1, 4, 32}, std::vector<float>(128, 0.0f)};
    });
    const auto r = Dinov2Model::load(p, {.heads = 2});
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kUnsupported);
  }
  {
    const auto p =
        write_variant("notdino.safetensors", [](auto& w) { w.erase("embeddings.cls_token"); });
    const auto r = Dinov2Model::load(p, {.heads = 2});
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kNotFound);
    CHECK(r.error().what().find("notdino.safetensors") != std::string::npos);
  }
  {
    auto bytes = read_file_bytes(dir / "ok.safetensors");
    REQUIRE(bytes);
    bytes->resize(bytes->size() / 2);
    REQUIRE(write_file_atomic(dir / "half.safetensors", std::span<const std::uint8_t>(*bytes)));
    const auto r = Dinov2Model::load(dir / "half.safetensors", {.heads = 2});
    REQUIRE(!r);
    CHECK(r.error().code() == ErrorCode::kParse);
    CHECK(r.error().what().find("half.safetensors") != std::string::npos);
  }
}

TEST_CASE("features/dinov2: extractor output is the unit-normalised patch grid with its stride") {
  test::ScratchDir dir("dinov2_extractor");
  const Arch arch{.c = 32, .depth = 1, .heads = 2};
  REQUIRE(write_safetensors(dir / "model.safetensors", random_weights(arch, 15)));
  REQUIRE(write_json(dir / "config.json", Json{{"num_attention_heads", 2}}));
  auto ex = make_extractor(
      {.backend = "dinov2", .weights = dir / "model.safetensors", .long_side = 98, .threads = 2});
  REQUIRE(ex);
  CHECK((*ex)->name() == "dinov2");
  const ImageF img = test_image(100, 75, 16);
  const auto map = (*ex)->extract(img);
  REQUIRE(map);
  CHECK(map->width == 7);
  CHECK(map->height == 5);
  CHECK(map->channels == 32);
  CHECK(map->stride_x == doctest::Approx(100.0 / 7));
  CHECK(map->stride_y == doctest::Approx(75.0 / 5));
  auto model = Dinov2Model::load(dir / "model.safetensors");
  REQUIRE(model);
  const Dinov2Tokens t = model->run(img, 98, 70, 1);
  for (int cell = 0; cell < 35; ++cell) {
    double norm = 0, dot = 0, tn = 0;
    for (int k = 0; k < 32; ++k) {
      const float v = map->data[cell * 32 + k], r = t.patch[cell * 32 + k];
      norm += v * v;
      dot += v * r;
      tn += r * r;
    }
    CHECK(norm == doctest::Approx(1.0).epsilon(1e-5));
    CHECK(dot / std::sqrt(tn) == doctest::Approx(1.0).epsilon(1e-5));
  }
  const auto bad = make_extractor({.backend = "dinov2", .weights = dir / "absent.safetensors"});
  REQUIRE(!bad);
  CHECK(bad.error().code() == ErrorCode::kNotFound);
  CHECK(bad.error().what().find("absent.safetensors") != std::string::npos);
}
