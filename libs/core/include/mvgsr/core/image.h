#pragma once
/// Owning image buffers (row-major, interleaved channels, no padding) and non-owning views.
/// Colour images are float 0..1 in sRGB-encoded RGB order; masks are uint8 (0 or 255).

#include <cstdint>
#include <span>
#include <vector>

#include "mvgsr/core/check.h"

namespace mvgsr {

template <typename T>
class ImageBuffer {
 public:
  ImageBuffer() = default;
  ImageBuffer(int width, int height, int channels, T fill = T{})
      : width_(width),
        height_(height),
        channels_(channels),
        data_(static_cast<std::size_t>(width) * height * channels, fill) {
    MVGSR_CHECK(width >= 0 && height >= 0 && channels > 0, "bad image size");
  }

  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  [[nodiscard]] int channels() const { return channels_; }
  [[nodiscard]] bool empty() const { return data_.empty(); }
  [[nodiscard]] std::size_t pixel_count() const {
    return static_cast<std::size_t>(width_) * height_;
  }

  [[nodiscard]] std::span<T> data() { return data_; }
  [[nodiscard]] std::span<const T> data() const { return data_; }
  [[nodiscard]] T& at(int x, int y, int c = 0) {
    return data_[(static_cast<std::size_t>(y) * width_ + x) * channels_ + c];
  }
  [[nodiscard]] const T& at(int x, int y, int c = 0) const {
    return data_[(static_cast<std::size_t>(y) * width_ + x) * channels_ + c];
  }
  [[nodiscard]] std::span<T> row(int y) {
    return std::span<T>(data_).subspan(static_cast<std::size_t>(y) * width_ * channels_,
                                       static_cast<std::size_t>(width_) * channels_);
  }
  [[nodiscard]] std::span<const T> row(int y) const {
    return std::span<const T>(data_).subspan(static_cast<std::size_t>(y) * width_ * channels_,
                                             static_cast<std::size_t>(width_) * channels_);
  }
  bool operator==(const ImageBuffer&) const = default;

 private:
  int width_ = 0;
  int height_ = 0;
  int channels_ = 1;
  std::vector<T> data_;
};

using ImageF = ImageBuffer<float>;          ///< colour (3 channels) or scalar maps (depth: 1)
using ImageU8 = ImageBuffer<std::uint8_t>;  ///< masks (1 channel), previews

}  // namespace mvgsr
