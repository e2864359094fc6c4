#include "mvgsr/features/dinov2.h"

#include <omp.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <string>
#include <unsupported/Eigen/SpecialFunctions>

#include "mvgsr/core/json.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/features/safetensors.h"

namespace mvgsr::features {

namespace {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowVec = Eigen::RowVectorXf;

/// Token rows per task. Fixed (not derived from the thread count) so that every GEMM has the same
/// shape, hence the same Eigen blocking and summation order, whatever the number of threads.
constexpr int kRowChunk = 64;

constexpr std::array<float, 3> kImageNetMean = {0.485f, 0.456f, 0.406f};
constexpr std::array<float, 3> kImageNetStd = {0.229f, 0.224f, 0.225f};

struct Linear {
  RowMat w;  ///< (out, in), as stored by torch
  RowVec b;  ///< (out)
};

struct Block {
  RowVec ln1_w, ln1_b, ls1, ln2_w, ln2_b, ls2;
  Linear qkv;   ///< query, key and value stacked: (3C, C)
  Linear proj;  ///< attention.output.dense
  Linear fc1;   ///< mlp.fc1 or mlp.weights_in
  Linear fc2;   ///< mlp.fc2 or mlp.weights_out
};

/// Runs fn(chunk) for every kRowChunk-row chunk of n rows on `threads` threads. Each worker sets
/// its own OpenMP thread budget to 1 first, so the Eigen products inside run single-threaded
/// (Eigen would otherwise open a nested team of omp_get_max_threads()).
template <typename Fn>
void for_row_chunks(int n, int threads, Fn&& fn) {
  const int chunks = (n + kRowChunk - 1) / kRowChunk;
  parallel_for(chunks, threads, [&](std::int64_t c) {
    omp_set_num_threads(1);
    const int r0 = static_cast<int>(c) * kRowChunk;
    fn(r0, std::min(kRowChunk, n - r0));
  });
}

void layer_norm_rows(const RowMat& x, int r0, int n, const RowVec& w, const RowVec& b, float eps,
                     RowMat& out) {
  for (int r = r0; r < r0 + n; ++r) {
    const auto row = x.row(r).array();
    const float mean = row.mean();
    const float var = (row - mean).square().mean();
    const float inv = 1.0f / std::sqrt(var + eps);
    out.row(r - r0).array() = (row - mean) * inv * w.array() + b.array();
  }
}

/// y = x·wᵀ + b for the rows of one chunk.
template <typename In>
void linear(const In& x, const Linear& l, RowMat& y) {
  y.resize(x.rows(), l.w.rows());
  y.noalias() = x * l.w.transpose();
  y.rowwise() += l.b;
}

// --- loading ------------------------------------------------------------------------------------

class Loader {
 public:
  Loader(const SafetensorsFile& file, std::string prefix)
      : file_(file), prefix_(std::move(prefix)) {}

  Result<Tensor> get(const std::string& name, std::vector<std::int64_t> shape) const {
    return file_.read(prefix_ + name, shape);
  }
  Result<RowVec> vec(const std::string& name, std::int64_t n) const {
    const Tensor t = MVGSR_TRY(get(name, {n}));
    return RowVec(Eigen::Map<const RowVec>(t.data.data(), n));
  }
  Result<Linear> lin(const std::string& name, std::int64_t out, std::int64_t in) const {
    const Tensor w = MVGSR_TRY(get(name + ".weight", {out, in}));
    Linear l;
    l.w = Eigen::Map<const RowMat>(w.data.data(), out, in);
    l.b = MVGSR_TRY(vec(name + ".bias", out));
    return l;
  }
  [[nodiscard]] const TensorInfo* info(const std::string& name) const {
    const auto it = file_.entries().find(prefix_ + name);
    return it == file_.entries().end() ? nullptr : &it->second;
  }

 private:
  const SafetensorsFile& file_;
  std::string prefix_;
};

double cubic_weight(double x) {
  // torch's cubic convolution kernel, A = -0.75 (upsample_bicubic2d).
  constexpr double a = -0.75;
  x = std::abs(x);
  if (x <= 1) return ((a + 2) * x - (a + 3)) * x * x + 1;
  if (x < 2) return ((a * x - 5 * a) * x + 8 * a) * x - 4 * a;
  return 0;
}

struct CubicTaps {
  std::vector<std::array<int, 4>> index;
  std::vector<std::array<double, 4>> weight;
};

CubicTaps cubic_taps(int in, int out, PosInterpolation mode) {
  // Source-coordinate scale as torch derives it: in/out for `size=`, 1/scale_factor otherwise.
  const double scale =
      mode == PosInterpolation::kSize ? static_cast<double>(in) / out : in / (out + 0.1);
  CubicTaps taps;
  for (int i = 0; i < out; ++i) {
    const double src = scale * (i + 0.5) - 0.5;
    const double fl = std::floor(src);
    const double t = src - fl;
    std::array<int, 4> idx{};
    std::array<double, 4> w{};
    for (int k = 0; k < 4; ++k) {
      idx[k] = std::clamp(static_cast<int>(fl) - 1 + k, 0, in - 1);
      w[k] = cubic_weight(t + 1 - k);
    }
    taps.index.push_back(idx);
    taps.weight.push_back(w);
  }
  return taps;
}

struct TriangleTaps {
  std::vector<int> start;
  std::vector<std::vector<float>> weight;
};

TriangleTaps triangle_taps(int in, int out) {
  // PIL / torch antialiased bilinear: support 1 (×scale when shrinking), weights normalised.
  const double scale = static_cast<double>(in) / out;
  const double support = scale >= 1 ? scale : 1.0;
  const double inv_scale = scale >= 1 ? 1.0 / scale : 1.0;
  TriangleTaps taps;
  for (int i = 0; i < out; ++i) {
    const double center = scale * (i + 0.5);
    const int lo = std::max(static_cast<int>(center - support + 0.5), 0);
    const int hi = std::min(static_cast<int>(center + support + 0.5), in);
    std::vector<float> w;
    double total = 0;
    for (int j = lo; j < hi; ++j) {
      const double d = std::abs((j - center + 0.5) * inv_scale);
      w.push_back(static_cast<float>(d < 1 ? 1 - d : 0));
      total += w.back();
    }
    if (total > 0)
      for (float& v : w) v = static_cast<float>(v / total);
    taps.start.push_back(lo);
    taps.weight.push_back(std::move(w));
  }
  return taps;
}

}  // namespace

// --- weights ------------------------------------------------------------------------------------

struct Dinov2Model::Weights {
  Dinov2Config cfg;
  RowVec cls;    ///< (C)
  RowMat pos;    ///< (1 + M², C)
  Linear patch;  ///< (C, 3·P·P)
  std::vector<Block> blocks;
  RowVec ln_w, ln_b;
};

Dinov2Model::Dinov2Model(std::unique_ptr<Weights> w) : w_(std::move(w)) {}
Dinov2Model::Dinov2Model(Dinov2Model&&) noexcept = default;
Dinov2Model& Dinov2Model::operator=(Dinov2Model&&) noexcept = default;
Dinov2Model::~Dinov2Model() = default;

const Dinov2Config& Dinov2Model::config() const {
  return w_->cfg;
}

Result<Dinov2Model> Dinov2Model::load(const std::filesystem::path& weights,
                                      const Dinov2LoadOptions& options) {
  const std::string src = weights.string();
  const auto file = MVGSR_TRY(SafetensorsFile::open(weights));
  std::string prefix;
  if (file.contains("embeddings.cls_token")) {
    prefix = "";
  } else if (file.contains("dinov2.embeddings.cls_token")) {
    prefix = "dinov2.";
  } else {
    return fail(ErrorCode::kNotFound, src +
                                          ": missing tensor 'embeddings.cls_token' — not a "
                                          "Hugging Face Dinov2Model safetensors file");
  }
  const Loader ld(file, prefix);
  if (ld.info("embeddings.register_tokens") != nullptr)
    return fail(
        ErrorCode::kUnsupported,
        src + ": DINOv2 with register tokens (embeddings.register_tokens) is not supported");

  auto w = std::make_unique<Weights>();
  Dinov2Config& cfg = w->cfg;
  const auto* cls_info = ld.info("embeddings.cls_token");
  if (cls_info->shape.size() != 3 || cls_info->shape[0] != 1 || cls_info->shape[1] != 1)
    return fail(ErrorCode::kInconsistent, src + ": tensor 'embeddings.cls_token' has shape " +
                                              shape_string(cls_info->shape) +
                                              ", expected (1, 1, C)");
  const std::int64_t c = cls_info->shape[2];
  cfg.embed_dim = static_cast<int>(c);

  const std::string patch_name = "embeddings.patch_embeddings.projection.weight";
  const auto* patch_info = ld.info(patch_name);
  if (patch_info == nullptr)
    return fail(ErrorCode::kNotFound, src + ": missing tensor '" + prefix + patch_name + "'");
  const auto& ps = patch_info->shape;
  if (ps.size() != 4 || ps[0] != c || ps[1] != 3 || ps[2] != ps[3] || ps[2] < 1)
    return fail(ErrorCode::kInconsistent,
                src + ": tensor '" + prefix + patch_name + "' has shape " + shape_string(ps) +
                    ", expected (C, 3, P, P) with C = " + std::to_string(c));
  cfg.patch_size = static_cast<int>(ps[2]);
  const std::int64_t patch_in = 3 * ps[2] * ps[3];

  const auto* pos_info = ld.info("embeddings.position_embeddings");
  if (pos_info == nullptr)
    return fail(ErrorCode::kNotFound,
                src + ": missing tensor '" + prefix + "embeddings.position_embeddings'");
  const std::int64_t n_pos = pos_info->shape.size() == 3 ? pos_info->shape[1] - 1 : -1;
  const auto m = static_cast<std::int64_t>(std::llround(std::sqrt(std::max<double>(0, n_pos))));
  if (n_pos < 1 || m * m != n_pos || pos_info->shape[0] != 1 || pos_info->shape[2] != c)
    return fail(ErrorCode::kInconsistent,
                src + ": tensor '" + prefix + "embeddings.position_embeddings' has shape " +
                    shape_string(pos_info->shape) +
                    ", expected (1, 1 + M², C) with C = " + std::to_string(c));
  cfg.pos_grid = static_cast<int>(m);

  while (ld.info("encoder.layer." + std::to_string(cfg.depth) + ".norm1.weight") != nullptr)
    ++cfg.depth;
  if (cfg.depth == 0)
    return fail(ErrorCode::kNotFound,
                src + ": missing tensor '" + prefix + "encoder.layer.0.norm1.weight'");
  const auto* fc1 = ld.info("encoder.layer.0.mlp.fc1.weight");
  const auto* swiglu_in = ld.info("encoder.layer.0.mlp.weights_in.weight");
  if (fc1 == nullptr && swiglu_in == nullptr)
    return fail(ErrorCode::kNotFound, src + ": missing tensor '" + prefix +
                                          "encoder.layer.0.mlp.fc1.weight' (or mlp.weights_in "
                                          "for SwiGLU)");
  cfg.swiglu = fc1 == nullptr;
  const auto* mlp_info = cfg.swiglu ? swiglu_in : fc1;
  if (mlp_info->shape.size() != 2 || (cfg.swiglu && mlp_info->shape[0] % 2 != 0))
    return fail(ErrorCode::kInconsistent,
                src + ": MLP input weight has shape " + shape_string(mlp_info->shape));
  cfg.mlp_hidden = static_cast<int>(cfg.swiglu ? mlp_info->shape[0] / 2 : mlp_info->shape[0]);

  // Hyper-parameters that no shape carries: options, then config.json, then the DINOv2 defaults.
  Json hf_config = Json::object();
  const auto config_path = weights.parent_path() / "config.json";
  if (std::filesystem::exists(config_path)) hf_config = MVGSR_TRY(read_json(config_path));
  if (const auto act = hf_config.find("hidden_act");
      act != hf_config.end() && act->is_string() && *act != "gelu" && !cfg.swiglu)
    return fail(ErrorCode::kUnsupported, config_path.string() + ": hidden_act '" +
                                             act->get<std::string>() +
                                             "' (only exact GELU is implemented)");
  cfg.heads = options.heads;
  if (cfg.heads <= 0) {
    const auto h = hf_config.find("num_attention_heads");
    cfg.heads = h != hf_config.end() && h->is_number_integer() ? h->get<int>() : cfg.embed_dim / 64;
  }
  if (cfg.heads <= 0 || cfg.embed_dim % cfg.heads != 0)
    return fail(ErrorCode::kInvalidArgument,
                src + ": cannot split embed dim " + std::to_string(cfg.embed_dim) + " into " +
                    std::to_string(cfg.heads) +
                    " attention heads (set the head count, or put config.json beside the weights)");
  cfg.layer_norm_eps = options.layer_norm_eps;
  if (cfg.layer_norm_eps <= 0) {
    const auto e = hf_config.find("layer_norm_eps");
    cfg.layer_norm_eps = e != hf_config.end() && e->is_number() ? e->get<double>() : 1e-6;
  }
  cfg.pos_interpolation = options.pos_interpolation;

  // Tensors.
  {
    const Tensor t = MVGSR_TRY(ld.get("embeddings.cls_token", {1, 1, c}));
    w->cls = Eigen::Map<const RowVec>(t.data.data(), c);
  }
  {
    const Tensor t = MVGSR_TRY(ld.get("embeddings.position_embeddings", {1, 1 + m * m, c}));
    w->pos = Eigen::Map<const RowMat>(t.data.data(), 1 + m * m, c);
  }
  {
    const Tensor t = MVGSR_TRY(ld.get(patch_name, {c, 3, ps[2], ps[3]}));
    w->patch.w = Eigen::Map<const RowMat>(t.data.data(), c, patch_in);
    w->patch.b = MVGSR_TRY(ld.vec("embeddings.patch_embeddings.projection.bias", c));
  }
  const std::int64_t hidden = cfg.mlp_hidden;
  for (int i = 0; i < cfg.depth; ++i) {
    const std::string p = "encoder.layer." + std::to_string(i) + ".";
    Block b;
    b.ln1_w = MVGSR_TRY(ld.vec(p + "norm1.weight", c));
    b.ln1_b = MVGSR_TRY(ld.vec(p + "norm1.bias", c));
    const Linear q = MVGSR_TRY(ld.lin(p + "attention.attention.query", c, c));
    const Linear k = MVGSR_TRY(ld.lin(p + "attention.attention.key", c, c));
    const Linear v = MVGSR_TRY(ld.lin(p + "attention.attention.value", c, c));
    b.qkv.w.resize(3 * c, c);
    b.qkv.w << q.w, k.w, v.w;
    b.qkv.b.resize(3 * c);
    b.qkv.b << q.b, k.b, v.b;
    b.proj = MVGSR_TRY(ld.lin(p + "attention.output.dense", c, c));
    b.ls1 = MVGSR_TRY(ld.vec(p + "layer_scale1.lambda1", c));
    b.ln2_w = MVGSR_TRY(ld.vec(p + "norm2.weight", c));
    b.ln2_b = MVGSR_TRY(ld.vec(p + "norm2.bias", c));
    if (cfg.swiglu) {
      b.fc1 = MVGSR_TRY(ld.lin(p + "mlp.weights_in", 2 * hidden, c));
      b.fc2 = MVGSR_TRY(ld.lin(p + "mlp.weights_out", c, hidden));
    } else {
      b.fc1 = MVGSR_TRY(ld.lin(p + "mlp.fc1", hidden, c));
      b.fc2 = MVGSR_TRY(ld.lin(p + "mlp.fc2", c, hidden));
    }
    b.ls2 = MVGSR_TRY(ld.vec(p + "layer_scale2.lambda1", c));
    w->blocks.push_back(std::move(b));
  }
  w->ln_w = MVGSR_TRY(ld.vec("layernorm.weight", c));
  w->ln_b = MVGSR_TRY(ld.vec("layernorm.bias", c));
  return Dinov2Model(std::move(w));
}

// --- forward ------------------------------------------------------------------------------------

Dinov2Tokens Dinov2Model::forward(const ImageF& img, int threads) const {
  const Weights& w = *w_;
  const Dinov2Config& cfg = w.cfg;
  const int p = cfg.patch_size, c = cfg.embed_dim;
  MVGSR_CHECK(img.channels() == 3 && img.width() >= p && img.height() >= p &&
                  img.width() % p == 0 && img.height() % p == 0,
              "DINOv2 input must be 3-channel with sides multiples of the patch size");
  threads = resolve_threads(threads);
  const int gw = img.width() / p, gh = img.height() / p;
  const int n_patch = gw * gh, n = 1 + n_patch;
  const auto eps = static_cast<float>(cfg.layer_norm_eps);

  // Patch embedding (im2col · Wᵀ) plus interpolated position embeddings.
  const std::size_t table = static_cast<std::size_t>(cfg.pos_grid) * cfg.pos_grid * c;
  const std::vector<float> pos_grid =
      interpolate_position_grid(std::span<const float>(w.pos.data() + c, table), cfg.pos_grid,
                                cfg.pos_grid, c, gh, gw, cfg.pos_interpolation);
  RowMat x(n, c);
  x.row(0) = w.cls + w.pos.row(0);
  for_row_chunks(n_patch, threads, [&](int r0, int rows) {
    RowMat cols(rows, 3 * p * p);
    for (int r = 0; r < rows; ++r) {
      const int gy = (r0 + r) / gw, gx = (r0 + r) % gw;
      for (int ch = 0; ch < 3; ++ch)
        for (int ky = 0; ky < p; ++ky)
          for (int kx = 0; kx < p; ++kx)
            cols(r, (ch * p + ky) * p + kx) = img.at(gx * p + kx, gy * p + ky, ch);
    }
    RowMat y;
    linear(cols, w.patch, y);
    x.middleRows(1 + r0, rows) =
        y + Eigen::Map<const RowMat>(pos_grid.data() + static_cast<std::size_t>(r0) * c, rows, c);
  });

  const int heads = cfg.heads, d = c / heads;
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  const int q_chunks = (n + kRowChunk - 1) / kRowChunk;
  RowMat qkv(n, 3 * c), ctx(n, c);
  for (const Block& b : w.blocks) {
    for_row_chunks(n, threads, [&](int r0, int rows) {
      RowMat h(rows, c), y;
      layer_norm_rows(x, r0, rows, b.ln1_w, b.ln1_b, eps, h);
      linear(h, b.qkv, y);
      qkv.middleRows(r0, rows) = y;
    });
    // softmax(q·kᵀ/√d)·v for each (head, query chunk).
    parallel_for(static_cast<std::int64_t>(heads) * q_chunks, threads, [&](std::int64_t task) {
      omp_set_num_threads(1);
      const int hd = static_cast<int>(task / q_chunks);
      const int q0 = static_cast<int>(task % q_chunks) * kRowChunk;
      const int rows = std::min(kRowChunk, n - q0);
      RowMat s(rows, n);
      s.noalias() = qkv.block(q0, hd * d, rows, d) * qkv.block(0, c + hd * d, n, d).transpose();
      for (int r = 0; r < rows; ++r) {
        auto row = s.row(r).array();
        const float mx = row.maxCoeff();
        row = ((row - mx) * scale).exp();
        row /= row.sum();
      }
      ctx.block(q0, hd * d, rows, d).noalias() = s * qkv.block(0, 2 * c + hd * d, n, d);
    });
    for_row_chunks(n, threads, [&](int r0, int rows) {
      RowMat y, h(rows, c), m;
      linear(ctx.middleRows(r0, rows), b.proj, y);
      x.middleRows(r0, rows).array() += y.array().rowwise() * b.ls1.array();
      layer_norm_rows(x, r0, rows, b.ln2_w, b.ln2_b, eps, h);
      linear(h, b.fc1, m);
      if (cfg.swiglu) {
        const int hid = cfg.mlp_hidden;
        const auto x1 = m.leftCols(hid).array();
        RowMat g = (x1 / (1.0f + (-x1).exp())) * m.rightCols(hid).array();
        linear(g, b.fc2, y);
      } else {
        m.array() = 0.5f * m.array() * (1.0f + (m.array() * static_cast<float>(M_SQRT1_2)).erf());
        linear(m, b.fc2, y);
      }
      x.middleRows(r0, rows).array() += y.array().rowwise() * b.ls2.array();
    });
  }

  Dinov2Tokens out;
  out.grid_width = gw;
  out.grid_height = gh;
  out.channels = c;
  out.patch.resize(static_cast<std::size_t>(n_patch) * c);
  out.cls.resize(c);
  for_row_chunks(n, threads, [&](int r0, int rows) {
    RowMat h(rows, c);
    layer_norm_rows(x, r0, rows, w.ln_w, w.ln_b, eps, h);
    for (int r = 0; r < rows; ++r) {
      float* dst = r0 + r == 0 ? out.cls.data()
                               : out.patch.data() + static_cast<std::size_t>(r0 + r - 1) * c;
      Eigen::Map<RowVec>(dst, c) = h.row(r);
    }
  });
  return out;
}

Dinov2Tokens Dinov2Model::run(const ImageF& rgb, int width, int height, int threads) const {
  ImageF img = resize_bilinear_antialias(rgb, width, height);
  for (std::size_t i = 0; i < img.data().size(); ++i) {
    const std::size_t ch = i % 3;
    img.data()[i] = (img.data()[i] - kImageNetMean[ch]) / kImageNetStd[ch];
  }
  return forward(img, threads);
}

// --- building blocks ----------------------------------------------------------------------------

std::pair<int, int> dinov2_input_size(int width, int height, int long_side, int patch) {
  if (long_side <= 0)
    return {std::max(patch, width / patch * patch), std::max(patch, height / patch * patch)};
  const double s = static_cast<double>(long_side) / std::max(width, height);
  const auto round_to = [&](int v) {
    return std::max(patch, static_cast<int>(std::lround(v * s / patch)) * patch);
  };
  return {round_to(width), round_to(height)};
}

ImageF resize_bilinear_antialias(const ImageF& image, int width, int height) {
  const int ch = image.channels();
  if (image.width() == width && image.height() == height) return image;
  const TriangleTaps tx = triangle_taps(image.width(), width);
  const TriangleTaps ty = triangle_taps(image.height(), height);
  ImageF rows(width, image.height(), ch);  // horizontal pass
  for (int y = 0; y < image.height(); ++y)
    for (int x = 0; x < width; ++x)
      for (int k = 0; k < ch; ++k) {
        float v = 0;
        for (std::size_t j = 0; j < tx.weight[x].size(); ++j)
          v += tx.weight[x][j] * image.at(tx.start[x] + static_cast<int>(j), y, k);
        rows.at(x, y, k) = v;
      }
  ImageF out(width, height, ch);  // vertical pass
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int k = 0; k < ch; ++k) {
        float v = 0;
        for (std::size_t j = 0; j < ty.weight[y].size(); ++j)
          v += ty.weight[y][j] * rows.at(x, ty.start[y] + static_cast<int>(j), k);
        out.at(x, y, k) = v;
      }
  return out;
}

std::vector<float> interpolate_position_grid(std::span<const float> grid, int in_h, int in_w,
                                             int channels, int out_h, int out_w,
                                             PosInterpolation mode) {
  MVGSR_CHECK(grid.size() == static_cast<std::size_t>(in_h) * in_w * channels,
              "position grid size does not match its shape");
  // HF and facebookresearch return the table untouched for the native grid (the +0.1 variant
  // would otherwise shift it slightly).
  if (in_h == out_h && in_w == out_w) return {grid.begin(), grid.end()};
  const CubicTaps ty = cubic_taps(in_h, out_h, mode), tx = cubic_taps(in_w, out_w, mode);
  std::vector<float> out(static_cast<std::size_t>(out_h) * out_w * channels);
  std::vector<double> acc(channels);
  for (int oy = 0; oy < out_h; ++oy)
    for (int ox = 0; ox < out_w; ++ox) {
      std::fill(acc.begin(), acc.end(), 0.0);
      for (int a = 0; a < 4; ++a)
        for (int b = 0; b < 4; ++b) {
          const double wgt = ty.weight[oy][a] * tx.weight[ox][b];
          const float* src =
              grid.data() +
              (static_cast<std::size_t>(ty.index[oy][a]) * in_w + tx.index[ox][b]) * channels;
          for (int k = 0; k < channels; ++k) acc[k] += wgt * src[k];
        }
      float* dst = out.data() + (static_cast<std::size_t>(oy) * out_w + ox) * channels;
      for (int k = 0; k < channels; ++k) dst[k] = static_cast<float>(acc[k]);
    }
  return out;
}

// --- extractor ----------------------------------------------------------------------------------

namespace {

class Dinov2Extractor final : public FeatureExtractor {
 public:
  Dinov2Extractor(Dinov2Model model, FeatureOptions options)
      : model_(std::move(model)), options_(std::move(options)) {}
  [[nodiscard]] std::string name() const override { return "dinov2"; }

  [[nodiscard]] Result<FeatureMap> extract(const ImageF& rgb) override {
    const int p = model_.config().patch_size;
    if (rgb.channels() != 3 || rgb.width() < 1 || rgb.height() < 1)
      return fail(ErrorCode::kInvalidArgument, "dinov2 features need a non-empty RGB image");
    const auto [w, h] = dinov2_input_size(rgb.width(), rgb.height(), options_.long_side, p);
    Dinov2Tokens t = model_.run(rgb, w, h, options_.threads);
    FeatureMap map;
    map.width = t.grid_width;
    map.height = t.grid_height;
    map.channels = t.channels;
    map.stride_x = static_cast<double>(rgb.width()) / t.grid_width;
    map.stride_y = static_cast<double>(rgb.height()) / t.grid_height;
    map.data = std::move(t.patch);
    for (std::size_t i = 0; i < map.data.size(); i += t.channels) {
      Eigen::Map<Eigen::VectorXf> v(map.data.data() + i, t.channels);
      const float norm = v.norm();
      if (norm > 0) v /= norm;
    }
    return map;
  }

 private:
  Dinov2Model model_;
  FeatureOptions options_;
};

}  // namespace

Result<std::unique_ptr<FeatureExtractor>> make_dinov2_extractor(const FeatureOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  auto model = MVGSR_TRY_CTX(Dinov2Model::load(options.weights), "loading DINOv2 weights");
  return std::unique_ptr<FeatureExtractor>(
      std::make_unique<Dinov2Extractor>(std::move(model), options));
}

}  // namespace mvgsr::features
