#pragma once
/// Dense image features behind one interface, for the distractor-mask stage (MVGSR step 3):
/// `dinov2` (a native DINOv2 ViT loading Hugging Face safetensors weights) and `builtin` (a
/// weight-free descriptor so the pipeline runs everywhere).
///
/// A FeatureMap is a grid of cells over the input image; cell (i, j) covers input pixels
/// [j·stride_x, (j+1)·stride_x) × [i·stride_y, (i+1)·stride_y) and its centre is at continuous
/// pixel coordinates ((j + 0.5)·stride_x, (i + 0.5)·stride_y) (docs/conventions.md: pixel (0,0)
/// covers [0,1)²). Vectors are stored row-major, channels innermost, each L2-normalised (a zero
/// vector stays zero), so a dot product of two samples is their cosine similarity.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"

namespace mvgsr::features {

struct FeatureMap {
  int width = 0;                      ///< cells per row
  int height = 0;                     ///< rows of cells
  int channels = 0;                   ///< feature dimension
  double stride_x = 1, stride_y = 1;  ///< input pixels per cell
  std::vector<float> data;            ///< (height · width · channels), L2-normalised per cell

  [[nodiscard]] const float* cell(int x, int y) const {
    return data.data() + (static_cast<std::size_t>(y) * width + x) * channels;
  }
  /// Bilinear sample at continuous *input-image* pixel coordinates (u, v), written to `out`
  /// (`channels` floats) and L2-normalised. False outside the cell-centre domain (no clamping).
  [[nodiscard]] bool sample(double u, double v, float* out) const;
};

/// Which extractor and its settings.
struct FeatureOptions {
  std::string backend = "builtin";  ///< "builtin" | "dinov2"
  /// dinov2: the weights file (Hugging Face `model.safetensors` layout of facebook/dinov2-*).
  std::filesystem::path weights;
  /// dinov2: the image is resized so both sides are multiples of 14 near this long side (NeRF
  /// On-the-go / MVGSR resize); 0 = keep the size rounded down to multiples of 14.
  int long_side = 0;
  int threads = 0;
  [[nodiscard]] Result<void> validate() const;
};

class FeatureExtractor {
 public:
  virtual ~FeatureExtractor();
  [[nodiscard]] virtual std::string name() const = 0;
  /// Features of an RGB image (3 channels, sRGB values 0..1).
  [[nodiscard]] virtual Result<FeatureMap> extract(const ImageF& rgb) = 0;
};

/// The extractor for `o.backend`: "builtin" (builtin.h) or "dinov2" (dinov2.h; loads the weights
/// now, so a bad file fails here rather than on the first image). Feature maps are stored in the
/// run dir with feature_io.h.
/// Errors: kInvalidArgument (unknown backend, bad options), kNotFound / kParse naming the weights
/// file (dinov2).
[[nodiscard]] Result<std::unique_ptr<FeatureExtractor>> make_extractor(const FeatureOptions& o);

}  // namespace mvgsr::features
