#include "mvgsr/features/builtin.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <numeric>
#include <vector>

#include "mvgsr/core/parallel.h"

namespace mvgsr::features {

namespace {

constexpr int kBlock = 4;  // pixels per side of an accumulation block
constexpr int kLBins = 5, kABins = 5;
constexpr int kColourBins = kLBins * kABins * kABins;  // 125
constexpr int kOrientations = 8;
constexpr double kLStep = 25, kAbStep = 30, kAbMin = -60;
// Pooling windows, in pixels.
constexpr double kColourSigmaFine = 6, kColourSigmaCoarse = 16;
constexpr double kGradSigmaSub = 4, kGradSigmaCentre = 12, kSubOffset = 4;
constexpr double kLumSmoothSigma = 1.0;
// Mean gradient magnitude (lightness per pixel) below which the gradient block is damped.
constexpr double kGradFloor = 0.004;
// Squared-norm shares of the blocks.
constexpr double kWeightColourFine = 0.24, kWeightColourCoarse = 0.16, kWeightGrad = 0.6;

static_assert(2 * kColourBins + 5 * kOrientations == kBuiltinChannels);

std::array<float, 3> srgb_to_lab(float r, float g, float b) {
  const auto lin = [](float c) {
    // NaN (a float photo's, a render's) as black: std::clamp passes it through, and a NaN bin
    // coordinate converted to int indexed far outside the histogram.
    c = c >= 0.0f ? std::min(c, 1.0f) : 0.0f;
    return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
  };
  const float rl = lin(r), gl = lin(g), bl = lin(b);
  // sRGB primaries, D65 white.
  const float x = (0.4124564f * rl + 0.3575761f * gl + 0.1804375f * bl) / 0.95047f;
  const float y = 0.2126729f * rl + 0.7151522f * gl + 0.0721750f * bl;
  const float z = (0.0193339f * rl + 0.1191920f * gl + 0.9503041f * bl) / 1.08883f;
  const auto f = [](float t) {
    constexpr float d = 6.0f / 29.0f;
    return t > d * d * d ? std::cbrt(t) : t / (3 * d * d) + 4.0f / 29.0f;
  };
  const float fx = f(x), fy = f(y), fz = f(z);
  return {116 * fy - 16, 500 * (fx - fy), 200 * (fy - fz)};
}

std::vector<float> gaussian_kernel(double sigma) {
  const int r = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
  std::vector<float> k(2 * r + 1);
  double sum = 0;
  for (int i = -r; i <= r; ++i)
    sum += k[i + r] = static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma)));
  for (float& v : k) v = static_cast<float>(v / sum);
  return k;
}

struct Taps {
  int first = 0;
  std::vector<float> weight;
};

/// Gaussian weights of the block centres within 3σ of each pixel position (unnormalised: the
/// pooled pixel count divides them out).
std::vector<Taps> window_taps(const std::vector<double>& positions, int blocks, double sigma_px) {
  const double sigma = sigma_px / kBlock;
  std::vector<Taps> taps;
  for (const double u : positions) {
    const double c = u / kBlock - 0.5;  // block b's centre is at pixel 4b + 2
    Taps t;
    t.first = std::max(0, static_cast<int>(std::ceil(c - 3 * sigma)));
    const int last = std::min(blocks - 1, static_cast<int>(std::floor(c + 3 * sigma)));
    for (int b = t.first; b <= last; ++b)
      t.weight.push_back(static_cast<float>(std::exp(-0.5 * (b - c) * (b - c) / (sigma * sigma))));
    taps.push_back(std::move(t));
  }
  return taps;
}

/// Gaussian-window averages at the pixel positions xs × ys of per-block sums whose last plane is
/// the pixel count: separable sums, then every plane divided by the pooled count (a normalised
/// convolution, so a window at the border averages the pixels that exist). The horizontal stage
/// runs per block row as the rows are produced, so the full block grid is never stored.
class Window {
 public:
  Window(int bw, int bh, int planes, const std::vector<double>& xs, const std::vector<double>& ys,
         double sigma_px)
      : tx_(window_taps(xs, bw, sigma_px)),
        ty_(window_taps(ys, bh, sigma_px)),
        planes_(planes),
        rows_(static_cast<std::size_t>(bh) * xs.size() * planes, 0.0f) {}

  /// Horizontal sums of block row `by` (bw × planes values).
  void add_row(int by, const float* blocks) {
    const std::size_t nx = tx_.size(), np = planes_;
    for (std::size_t i = 0; i < nx; ++i) {
      float* dst = rows_.data() + (static_cast<std::size_t>(by) * nx + i) * np;
      for (std::size_t k = 0; k < tx_[i].weight.size(); ++k) {
        const float wk = tx_[i].weight[k];
        const float* src = blocks + (tx_[i].first + k) * np;
        for (std::size_t p = 0; p < np; ++p) dst[p] += wk * src[p];
      }
    }
  }

  /// Vertical sums and the division: (ys.size(), xs.size(), planes − 1).
  [[nodiscard]] std::vector<float> averages(int threads) const {
    const std::size_t nx = tx_.size(), ny = ty_.size(), np = planes_;
    std::vector<float> out(ny * nx * (np - 1));
    parallel_for(static_cast<std::int64_t>(ny), threads, [&](std::int64_t j) {
      std::vector<float> acc(nx * np, 0.0f);
      for (std::size_t k = 0; k < ty_[j].weight.size(); ++k) {
        const float wk = ty_[j].weight[k];
        const float* src = rows_.data() + static_cast<std::size_t>(ty_[j].first + k) * nx * np;
        for (std::size_t q = 0; q < nx * np; ++q) acc[q] += wk * src[q];
      }
      for (std::size_t i = 0; i < nx; ++i) {
        const float* a = acc.data() + i * np;
        const float inv = a[np - 1] > 0 ? 1.0f / a[np - 1] : 0.0f;
        float* dst = out.data() + (static_cast<std::size_t>(j) * nx + i) * (np - 1);
        for (std::size_t p = 0; p + 1 < np; ++p) dst[p] = a[p] * inv;
      }
    });
    return out;
  }

 private:
  std::vector<Taps> tx_, ty_;
  std::size_t planes_;
  std::vector<float> rows_;
};

class BuiltinExtractor final : public FeatureExtractor {
 public:
  explicit BuiltinExtractor(int threads) : threads_(threads) {}
  [[nodiscard]] std::string name() const override { return "builtin"; }
  [[nodiscard]] Result<FeatureMap> extract(const ImageF& rgb) override {
    if (rgb.channels() != 3 || rgb.width() < 1 || rgb.height() < 1)
      return fail(ErrorCode::kInvalidArgument, "builtin features need a non-empty RGB image");
    return builtin_features(rgb, threads_);
  }

 private:
  int threads_;
};

}  // namespace

FeatureMap builtin_features(const ImageF& rgb, int threads) {
  MVGSR_CHECK(rgb.channels() == 3, "builtin features need an RGB image");
  const int width = rgb.width(), height = rgb.height();
  threads = resolve_threads(threads);

  // Lab per pixel and the smoothed lightness for gradients.
  ImageF lab(width, height, 3);
  parallel_for(height, threads, [&](std::int64_t y) {
    for (int x = 0; x < width; ++x) {
      const int yi = static_cast<int>(y);
      const auto v = srgb_to_lab(rgb.at(x, yi, 0), rgb.at(x, yi, 1), rgb.at(x, yi, 2));
      for (int c = 0; c < 3; ++c) lab.at(x, yi, c) = v[c];
    }
  });
  const std::vector<float> k = gaussian_kernel(kLumSmoothSigma);
  const int kr = static_cast<int>(k.size() / 2);
  ImageF lum_h(width, height, 1), lum(width, height, 1);
  parallel_for(height, threads, [&](std::int64_t yy) {
    const int y = static_cast<int>(yy);
    for (int x = 0; x < width; ++x) {
      float s = 0;
      for (int i = -kr; i <= kr; ++i)
        s += k[i + kr] * lab.at(std::clamp(x + i, 0, width - 1), y, 0);
      lum_h.at(x, y) = s / 100.0f;
    }
  });
  parallel_for(height, threads, [&](std::int64_t yy) {
    const int y = static_cast<int>(yy);
    for (int x = 0; x < width; ++x) {
      float s = 0;
      for (int i = -kr; i <= kr; ++i)
        s += k[i + kr] * lum_h.at(x, std::clamp(y + i, 0, height - 1));
      lum.at(x, y) = s;
    }
  });

  FeatureMap map;
  map.width = std::max(1, static_cast<int>(std::lround(width / static_cast<double>(kBuiltinCell))));
  map.height =
      std::max(1, static_cast<int>(std::lround(height / static_cast<double>(kBuiltinCell))));
  map.channels = kBuiltinChannels;
  map.stride_x = static_cast<double>(width) / map.width;
  map.stride_y = static_cast<double>(height) / map.height;
  map.data.assign(static_cast<std::size_t>(map.width) * map.height * kBuiltinChannels, 0.0f);

  // Window centres: the cell centres, and for the gradient sub-cells the centres ± 4 px.
  std::vector<double> xs, ys, sub_xs, sub_ys;
  for (int j = 0; j < map.width; ++j) xs.push_back((j + 0.5) * map.stride_x);
  for (int i = 0; i < map.height; ++i) ys.push_back((i + 0.5) * map.stride_y);
  for (const double u : xs) sub_xs.insert(sub_xs.end(), {u - kSubOffset, u + kSubOffset});
  for (const double v : ys) sub_ys.insert(sub_ys.end(), {v - kSubOffset, v + kSubOffset});
  const int bw = (width + kBlock - 1) / kBlock, bh = (height + kBlock - 1) / kBlock;
  // The last plane of each is the block's pixel count.
  constexpr int kColourPlanes = kColourBins + 1, kGradPlanes = kOrientations + 1;
  Window colour_fine(bw, bh, kColourPlanes, xs, ys, kColourSigmaFine);
  Window colour_coarse(bw, bh, kColourPlanes, xs, ys, kColourSigmaCoarse);
  Window grad_sub(bw, bh, kGradPlanes, sub_xs, sub_ys, kGradSigmaSub);
  Window grad_centre(bw, bh, kGradPlanes, xs, ys, kGradSigmaCentre);

  // Per-block sums of one block row (colour histogram mass, oriented gradient magnitude, pixel
  // count), handed to the windows' horizontal stage.
  parallel_for(bh, threads, [&](std::int64_t by) {
    std::vector<float> colour(static_cast<std::size_t>(bw) * kColourPlanes, 0.0f);
    std::vector<float> grad(static_cast<std::size_t>(bw) * kGradPlanes, 0.0f);
    for (int y = static_cast<int>(by) * kBlock;
         y < std::min(height, (static_cast<int>(by) + 1) * kBlock); ++y)
      for (int x = 0; x < width; ++x) {
        const std::size_t b = static_cast<std::size_t>(x / kBlock);
        colour[b * kColourPlanes + kColourBins] += 1;
        grad[b * kGradPlanes + kOrientations] += 1;
        // Trilinear colour bin weights.
        const double fl = std::clamp(lab.at(x, y, 0) / kLStep, 0.0, kLBins - 1.0);
        const double fa = std::clamp((lab.at(x, y, 1) - kAbMin) / kAbStep, 0.0, kABins - 1.0);
        const double fb = std::clamp((lab.at(x, y, 2) - kAbMin) / kAbStep, 0.0, kABins - 1.0);
        const int l0 = std::min(static_cast<int>(fl), kLBins - 2);
        const int a0 = std::min(static_cast<int>(fa), kABins - 2);
        const int b0 = std::min(static_cast<int>(fb), kABins - 2);
        const double tl = fl - l0, ta = fa - a0, tb = fb - b0;
        float* hist = colour.data() + b * kColourPlanes;
        for (int dl = 0; dl < 2; ++dl)
          for (int da = 0; da < 2; ++da)
            for (int db = 0; db < 2; ++db) {
              const double wgt = (dl ? tl : 1 - tl) * (da ? ta : 1 - ta) * (db ? tb : 1 - tb);
              hist[((l0 + dl) * kABins + a0 + da) * kABins + b0 + db] += static_cast<float>(wgt);
            }
        // Gradient of the smoothed lightness (central differences, one-sided at the border).
        const int xm = std::max(x - 1, 0), xp = std::min(x + 1, width - 1);
        const int ym = std::max(y - 1, 0), yp = std::min(y + 1, height - 1);
        const float gx = (lum.at(xp, y) - lum.at(xm, y)) / static_cast<float>(std::max(1, xp - xm));
        const float gy = (lum.at(x, yp) - lum.at(x, ym)) / static_cast<float>(std::max(1, yp - ym));
        const float mag = std::sqrt(gx * gx + gy * gy);
        if (mag <= 0) continue;
        double theta = std::atan2(gy, gx);
        if (theta < 0) theta += std::numbers::pi;
        const double fo = theta / (std::numbers::pi / kOrientations) - 0.5;
        const double o0 = std::floor(fo);
        const double to = fo - o0;
        const int i0 = (static_cast<int>(o0) + kOrientations) % kOrientations;
        const int i1 = (i0 + 1) % kOrientations;
        grad[b * kGradPlanes + i0] += static_cast<float>(mag * (1 - to));
        grad[b * kGradPlanes + i1] += static_cast<float>(mag * to);
      }
    colour_fine.add_row(static_cast<int>(by), colour.data());
    colour_coarse.add_row(static_cast<int>(by), colour.data());
    grad_sub.add_row(static_cast<int>(by), grad.data());
    grad_centre.add_row(static_cast<int>(by), grad.data());
  });
  const std::vector<float> cf = colour_fine.averages(threads), cc = colour_coarse.averages(threads);
  const std::vector<float> gs = grad_sub.averages(threads), gc = grad_centre.averages(threads);
  const auto wcf = static_cast<float>(std::sqrt(kWeightColourFine));
  const auto wcc = static_cast<float>(std::sqrt(kWeightColourCoarse));
  const auto wg = static_cast<float>(std::sqrt(kWeightGrad));
  parallel_for(map.height, threads, [&](std::int64_t i) {
    for (int j = 0; j < map.width; ++j) {
      float* f = map.data.data() + (static_cast<std::size_t>(i) * map.width + j) * kBuiltinChannels;
      const std::size_t cell = static_cast<std::size_t>(i) * map.width + j;
      std::copy_n(cf.data() + cell * kColourBins, kColourBins, f);
      std::copy_n(cc.data() + cell * kColourBins, kColourBins, f + kColourBins);
      float* g = f + 2 * kColourBins;
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          const std::size_t sub =
              (static_cast<std::size_t>(2 * i + dy) * 2 * map.width + 2 * j + dx) * kOrientations;
          std::copy_n(gs.data() + sub, kOrientations, g + kOrientations * (2 * dy + dx));
        }
      std::copy_n(gc.data() + cell * kOrientations, kOrientations, g + 4 * kOrientations);
      double total = 0;
      for (int p = 0; p < 5 * kOrientations; ++p) total += g[p] = std::max(g[p], 0.0f);
      const auto inv = static_cast<float>(1 / std::sqrt(std::max(total, 5 * kGradFloor)));
      for (int p = 0; p < 5 * kOrientations; ++p) g[p] = wg * std::sqrt(g[p]) * inv;
      // Remove each histogram's isotropic part: what is left is the dominant orientations.
      for (int h = 0; h < 5; ++h) {
        float* o = g + h * kOrientations;
        const float mean = std::accumulate(o, o + kOrientations, 0.0f) / kOrientations;
        for (int q = 0; q < kOrientations; ++q) o[q] -= mean;
      }
      for (int p = 0; p < kColourBins; ++p) {
        f[p] = wcf * std::sqrt(std::max(f[p], 0.0f));
        f[kColourBins + p] = wcc * std::sqrt(std::max(f[kColourBins + p], 0.0f));
      }
      double norm = 0;
      for (int p = 0; p < kBuiltinChannels; ++p) norm += static_cast<double>(f[p]) * f[p];
      if (norm > 0) {
        const auto s = static_cast<float>(1 / std::sqrt(norm));
        for (int p = 0; p < kBuiltinChannels; ++p) f[p] *= s;
      }
    }
  });
  return map;
}

std::unique_ptr<FeatureExtractor> make_builtin_extractor(const FeatureOptions& options) {
  return std::make_unique<BuiltinExtractor>(options.threads);
}

}  // namespace mvgsr::features
