#pragma once
/// Native DINOv2 ViT (float32, Eigen GEMMs) loading Hugging Face `Dinov2Model` weights
/// (`model.safetensors` of facebook/dinov2-{small,base,large,giant}); the same code runs every
/// size, the architecture being read off the weight shapes.
///
/// Tensor names (transformers' Dinov2Model state dict; a leading "dinov2." as written by
/// Dinov2ForImageClassification is accepted too), C = embed dim, P = patch size, M² = 1369:
///   embeddings.cls_token                                   (1, 1, C)
///   embeddings.mask_token                                  (1, C)      unused (masking is
///   training) embeddings.position_embeddings                         (1, 1 + M², C)
///   embeddings.patch_embeddings.projection.weight / .bias  (C, 3, P, P) / (C)
///   encoder.layer.N.norm1.weight / .bias                   (C)
///   encoder.layer.N.attention.attention.{query,key,value}.weight / .bias   (C, C) / (C)
///   encoder.layer.N.attention.output.dense.weight / .bias  (C, C) / (C)
///   encoder.layer.N.layer_scale1.lambda1                   (C)
///   encoder.layer.N.norm2.weight / .bias                   (C)
///   encoder.layer.N.mlp.fc1.weight / .bias                 (4C, C) / (4C)    GELU MLP (S, B, L)
///   encoder.layer.N.mlp.fc2.weight / .bias                 (C, 4C) / (C)
///   encoder.layer.N.mlp.weights_in.weight / .bias          (2H, C) / (2H)    SwiGLU (giant):
///   encoder.layer.N.mlp.weights_out.weight / .bias         (C, H) / (C)      silu(x1)·x2, H = 4096
///   encoder.layer.N.layer_scale2.lambda1                   (C)
///   layernorm.weight / .bias                               (C)
/// Depth = number of consecutive encoder.layer.N; C, P, M, MLP width and kind from the shapes. The
/// head count is not in any shape: it comes from `Dinov2LoadOptions::heads`, else from
/// `num_attention_heads` of a Hugging Face `config.json` beside the weights, else C / 64 (every
/// released DINOv2 has 64-dim heads: S 6, B 12, L 16, G 24). Register tokens
/// (Dinov2WithRegisters) are rejected as unsupported.
///
/// Forward (HF Dinov2Model in eval mode, = facebookresearch `forward_features`):
///  1. resize (see resize_bilinear_antialias) to W×H, multiples of P, and normalise with the
///     ImageNet mean (0.485, 0.456, 0.406) and std (0.229, 0.224, 0.225);
///  2. P×P stride-P patch convolution, class token prepended, position embeddings added: the class
///     entry as is, the M×M grid bicubically resized to (H/P)×(W/P) (interpolate_position_grid);
///  3. `depth` pre-norm blocks: x += ls1 ⊙ proj(attn(LN1(x))), x += ls2 ⊙ mlp(LN2(x)), LayerNorm
///     eps 1e-6 (or config.json's layer_norm_eps), softmax(q·kᵀ/√d)·v per head, GELU with erf;
///  4. final LayerNorm; the patch tokens are `x_norm_patchtokens`.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/features/features.h"

namespace mvgsr::features {

/// How the M×M position-embedding grid is resized to the patch grid (torch bicubic, A = −0.75,
/// align_corners=False, border samples clamped; both skip the resize when the grid is M×M).
enum class PosInterpolation {
  /// Current transformers (`interpolate_pos_encoding` with `size=(H/P, W/P)`): source coordinate
  /// (i + 0.5)·M/(H/P) − 0.5. The default.
  kSize,
  /// transformers ≤ 4.4x and facebookresearch/dinov2 (`scale_factor=((H/P + 0.1)/M, ...)`): the
  /// same output size, source coordinate (i + 0.5)·M/(H/P + 0.1) − 0.5.
  kScaleFactorOffset,
};

struct Dinov2LoadOptions {
  int heads = 0;              ///< attention heads; 0 = config.json beside the weights, else C/64
  double layer_norm_eps = 0;  ///< 0 = config.json's layer_norm_eps, else 1e-6
  PosInterpolation pos_interpolation = PosInterpolation::kSize;
};

/// The architecture as read from the weights.
struct Dinov2Config {
  int embed_dim = 0;    ///< C
  int depth = 0;        ///< blocks
  int heads = 0;        ///< attention heads (C % heads == 0)
  int patch_size = 0;   ///< P
  int pos_grid = 0;     ///< M: the position embeddings cover an M×M patch grid (37 = 518 px)
  int mlp_hidden = 0;   ///< hidden width of the MLP (4C) or of the SwiGLU gate (H)
  bool swiglu = false;  ///< SwiGLU FFN (giant) instead of fc1-GELU-fc2
  double layer_norm_eps = 1e-6;
  PosInterpolation pos_interpolation = PosInterpolation::kSize;
};

/// Output tokens of one image.
struct Dinov2Tokens {
  int grid_width = 0, grid_height = 0, channels = 0;
  std::vector<float> patch;  ///< (grid_height, grid_width, C) after the final LayerNorm
  std::vector<float> cls;    ///< (C) after the final LayerNorm
};

class Dinov2Model {
 public:
  /// Loads and checks every tensor. Errors name the file: kNotFound (file or tensor missing),
  /// kParse (bad/truncated file), kInconsistent (a shape that disagrees with the others),
  /// kUnsupported (register tokens, non-float dtypes).
  [[nodiscard]] static Result<Dinov2Model> load(const std::filesystem::path& weights,
                                                const Dinov2LoadOptions& options = {});
  Dinov2Model(Dinov2Model&&) noexcept;
  Dinov2Model& operator=(Dinov2Model&&) noexcept;
  ~Dinov2Model();

  [[nodiscard]] const Dinov2Config& config() const;
  /// Runs the network on an image that is already resized (sides multiples of P) and normalised
  /// (3 channels, any float values). `threads`: 0 = all. Deterministic for any thread count.
  [[nodiscard]] Dinov2Tokens forward(const ImageF& normalized, int threads) const;
  /// Steps 1–4 on an sRGB image (0..1): resize to width×height (multiples of P), normalise, run.
  [[nodiscard]] Dinov2Tokens run(const ImageF& rgb, int width, int height, int threads) const;

 private:
  struct Weights;
  explicit Dinov2Model(std::unique_ptr<Weights> w);
  std::unique_ptr<Weights> w_;
};

/// The network input size for a W×H image: with `long_side` > 0 the image is scaled so its long
/// side is about `long_side` and each side rounded to the nearest multiple of `patch` (800×600 at
/// 518 → 518×392); with 0 each side is rounded down to a multiple of `patch`. Never below `patch`.
[[nodiscard]] std::pair<int, int> dinov2_input_size(int width, int height, int long_side,
                                                    int patch = 14);

/// Resize with a triangle (bilinear) filter widened by the scale factor when shrinking — PIL's
/// BILINEAR, hence torchvision `Resize` on PIL images and torch `F.interpolate(mode="bilinear",
/// antialias=True, align_corners=False)`; when enlarging it is plain half-pixel bilinear (weights
/// renormalised at the border instead of clamping). Separable: rows then columns, in float.
[[nodiscard]] ImageF resize_bilinear_antialias(const ImageF& image, int width, int height);

/// Bicubic resize of an (in_h, in_w, C) grid to (out_h, out_w, C), matching torch
/// `F.interpolate(mode="bicubic", align_corners=False)` with `size=` (kSize) or with
/// `scale_factor=((out_h + 0.1)/in_h, (out_w + 0.1)/in_w)` (kScaleFactorOffset).
[[nodiscard]] std::vector<float> interpolate_position_grid(std::span<const float> grid, int in_h,
                                                           int in_w, int channels, int out_h,
                                                           int out_w, PosInterpolation mode);

/// The `dinov2` FeatureExtractor: dinov2_input_size(w, h, options.long_side), run(), patch tokens
/// L2-normalised into a FeatureMap with stride (w / grid_w, h / grid_h) input pixels.
[[nodiscard]] Result<std::unique_ptr<FeatureExtractor>> make_dinov2_extractor(
    const FeatureOptions& options);

}  // namespace mvgsr::features
