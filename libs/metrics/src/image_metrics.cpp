#include "mvgsr/metrics/image_metrics.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "mvgsr/core/check.h"
#include "mvgsr/core/parallel.h"

namespace mvgsr {

namespace {

constexpr int kRadius = kSsimWindowRadius;
constexpr int kTaps = 2 * kRadius + 1;
constexpr double kC1 = 0.01 * 0.01;
constexpr double kC2 = 0.03 * 0.03;
// Rows per parallel task: small enough to balance 16 threads at 300 rows, large enough that the
// per-task scratch rows are allocated rarely.
constexpr int kRowsPerTask = 8;

enum class Boundary {
  kZero,     ///< values outside the image are 0 (F.conv2d padding)
  kReflect,  ///< scipy.ndimage mode='reflect': d c b a | a b c d | d c b a
};

/// Normalised Gaussian taps for offsets -kRadius..kRadius, computed in double as scipy does.
template <typename T>
std::array<T, kTaps> gaussian_taps() {
  std::array<double, kTaps> w{};
  double sum = 0.0;
  for (int k = -kRadius; k <= kRadius; ++k) {
    w[k + kRadius] = std::exp(-0.5 / (kSsimSigma * kSsimSigma) * static_cast<double>(k * k));
    sum += w[k + kRadius];
  }
  std::array<T, kTaps> out{};
  for (int i = 0; i < kTaps; ++i) out[i] = static_cast<T>(w[i] / sum);
  return out;
}

/// scipy's 'reflect' index for any i, also when the image is smaller than the window.
int reflect_index(int i, int n) {
  const int period = 2 * n;
  i %= period;
  if (i < 0) i += period;
  return i < n ? i : period - 1 - i;
}

/// View of one plane per image channel, row-major, so that filters run on contiguous rows.
template <typename T>
struct Planes {
  int width = 0;
  int height = 0;
  int channels = 0;
  T* data = nullptr;  ///< channels · height · width values, owned elsewhere

  [[nodiscard]] static std::size_t size(int w, int h, int c) {
    return static_cast<std::size_t>(w) * h * c;
  }
  [[nodiscard]] T* row(int c, int y) const {
    return data + (static_cast<std::size_t>(c) * height + y) * width;
  }
};

/// Splits two interleaved images of the same shape into planes, in one parallel pass.
template <typename T>
void deinterleave_pair(const ImageF& a, const ImageF& b, const Planes<T>& pa, const Planes<T>& pb,
                       int threads) {
  const int ch = a.channels();
  parallel_for(a.height(), threads, [&](std::int64_t y64) {
    const int y = static_cast<int>(y64);
    const auto src_a = a.row(y);
    const auto src_b = b.row(y);
    for (int c = 0; c < ch; ++c) {
      T* dst_a = pa.row(c, y);
      T* dst_b = pb.row(c, y);
      for (int x = 0; x < a.width(); ++x) {
        dst_a[x] = static_cast<T>(src_a[x * ch + c]);
        dst_b[x] = static_cast<T>(src_b[x * ch + c]);
      }
    }
  });
}

/// Fills the kRadius border cells on both sides of a padded row whose centre holds `width` values.
template <typename T>
void fill_row_borders(T* pad, int width, Boundary boundary) {
  T* centre = pad + kRadius;
  for (int m = 1; m <= kRadius; ++m) {
    if (boundary == Boundary::kZero) {
      centre[-m] = T{0};
      centre[width - 1 + m] = T{0};
    } else {
      centre[-m] = centre[reflect_index(-m, width)];
      centre[width - 1 + m] = centre[reflect_index(width - 1 + m, width)];
    }
  }
}

/// Horizontal pass: out[j] = Σ_k w[k]·pad[j + k] over a padded row (vectorises over j).
template <typename T>
void filter_padded_row(const T* __restrict pad, const std::array<T, kTaps>& w, int width,
                       T* __restrict out) {
  for (int j = 0; j < width; ++j) {
    T s = w[0] * pad[j];
    for (int k = 1; k < kTaps; ++k) s += w[k] * pad[j + k];
    out[j] = s;
  }
}

/// Vertical pass of the five moments, all taps of an element in registers (one store per output
/// instead of one per tap): a_*[j] = Σ_k w[k]·f(xr[k][j], yr[k][j]) with f = x, y, x², y², x·y.
/// `omp simd` states that the 22 source rows do not alias the outputs (too many pairs for GCC's
/// runtime alias checks); each element still sums its taps in the fixed order k = 0..10.
template <typename T>
void vertical_moments(const std::array<const T*, kTaps>& xr, const std::array<const T*, kTaps>& yr,
                      const std::array<T, kTaps>& w, int width, T* __restrict a_x,
                      T* __restrict a_y, T* __restrict a_xx, T* __restrict a_yy,
                      T* __restrict a_xy) {
#pragma omp simd
  for (int j = 0; j < width; ++j) {
    T sx{0}, sy{0}, sxx{0}, syy{0}, sxy{0};
    for (int k = 0; k < kTaps; ++k) {
      const T xv = xr[k][j];
      const T yv = yr[k][j];
      sx += w[k] * xv;
      sy += w[k] * yv;
      sxx += w[k] * (xv * xv);
      syy += w[k] * (yv * yv);
      sxy += w[k] * (xv * yv);
    }
    a_x[j] = sx;
    a_y[j] = sy;
    a_xx[j] = sxx;
    a_yy[j] = syy;
    a_xy[j] = sxy;
  }
}

/// Vertical pass of one plane: acc[j] = Σ_k w[k]·rows[k][j] (see vertical_moments).
template <typename T>
void vertical_filter(const std::array<const T*, kTaps>& rows, const std::array<T, kTaps>& w,
                     int width, T* __restrict acc) {
#pragma omp simd
  for (int j = 0; j < width; ++j) {
    T s{0};
    for (int k = 0; k < kTaps; ++k) s += w[k] * rows[k][j];
    acc[j] = s;
  }
}

/// Source row of vertical tap `r` or -1 when it lies in the zero padding.
int source_row(int r, int height, Boundary boundary) {
  if (r >= 0 && r < height) return r;
  return boundary == Boundary::kZero ? -1 : reflect_index(r, height);
}

/// Pointers to the kTaps source rows of output row `row` of channel `c`; `zero_row` (width zeros)
/// stands in for rows in the zero padding.
template <typename T>
std::array<const T*, kTaps> tap_rows(const Planes<T>& p, int c, int row, Boundary boundary,
                                     const T* zero_row) {
  std::array<const T*, kTaps> rows{};
  for (int k = 0; k < kTaps; ++k) {
    const int r = source_row(row + k - kRadius, p.height, boundary);
    rows[k] = r < 0 ? zero_row : p.row(c, r);
  }
  return rows;
}

/// The five local moments of one row: Gaussian-filtered x, y, x², y², x·y.
template <typename T>
class MomentRows {
 public:
  explicit MomentRows(int width)
      : width_(width),
        padded_(static_cast<std::size_t>(5) * (width + 2 * kRadius)),
        out_(static_cast<std::size_t>(5) * width),
        zero_row_(static_cast<std::size_t>(width)) {}

  /// Computes the moments of output row `y` of channel `c` into mx()..mxy().
  void compute(const Planes<T>& x, const Planes<T>& y, int c, int row, Boundary boundary,
               const std::array<T, kTaps>& w) {
    const int pw = width_ + 2 * kRadius;
    T* a_x = padded_.data() + kRadius;
    T* a_y = a_x + pw;
    T* a_xx = a_y + pw;
    T* a_yy = a_xx + pw;
    T* a_xy = a_yy + pw;
    vertical_moments(tap_rows(x, c, row, boundary, zero_row_.data()),
                     tap_rows(y, c, row, boundary, zero_row_.data()), w, width_, a_x, a_y, a_xx,
                     a_yy, a_xy);
    for (int q = 0; q < 5; ++q) {
      T* pad = padded_.data() + static_cast<std::size_t>(q) * pw;
      fill_row_borders(pad, width_, boundary);
      filter_padded_row(pad, w, width_, out_.data() + static_cast<std::size_t>(q) * width_);
    }
  }

  [[nodiscard]] const T* mx() const { return out_.data(); }
  [[nodiscard]] const T* my() const { return out_.data() + width_; }
  [[nodiscard]] const T* mxx() const { return out_.data() + 2 * static_cast<std::size_t>(width_); }
  [[nodiscard]] const T* myy() const { return out_.data() + 3 * static_cast<std::size_t>(width_); }
  [[nodiscard]] const T* mxy() const { return out_.data() + 4 * static_cast<std::size_t>(width_); }

 private:
  int width_;
  std::vector<T> padded_;  // 5 rows of width + 2·kRadius: vertical sums with room for borders
  std::vector<T> out_;     // 5 rows of width: the filtered moments
  std::vector<T> zero_row_;
};

/// One entry of the SSIM map from the local moments, in scikit-image's order of operations.
double ssim_entry(double mx, double my, double mxx, double myy, double mxy) {
  const double vx = mxx - mx * mx;
  const double vy = myy - my * my;
  const double vxy = mxy - mx * my;
  const double a1 = 2 * mx * my + kC1;
  const double a2 = 2 * vxy + kC2;
  const double b1 = mx * mx + my * my + kC1;
  const double b2 = vx + vy + kC2;
  return (a1 * a2) / (b1 * b2);
}

/// Training map of one row and its coefficients d value / d(μx, E[x²], E[xy]) (zero where
/// keep = 0). S = A1·A2 / (B1·B2) with A1 = 2μxμy + C1, A2 = 2(E[xy] − μxμy) + C2,
/// B1 = μx² + μy² + C1, B2 = E[x²] − μx² + E[y²] − μy² + C2. Branch-free so that it vectorises.
void map_row_with_grad(const MomentRows<float>& m, const float* __restrict keep, float inv_n,
                       int width, float* __restrict s_kept, float* __restrict g_mx,
                       float* __restrict g_mxx, float* __restrict g_mxy) {
  const float* __restrict mxs = m.mx();
  const float* __restrict mys = m.my();
  const float* __restrict mxxs = m.mxx();
  const float* __restrict myys = m.myy();
  const float* __restrict mxys = m.mxy();
  const auto c1 = static_cast<float>(kC1);
  const auto c2 = static_cast<float>(kC2);
  for (int j = 0; j < width; ++j) {
    const float mx = mxs[j];
    const float my = mys[j];
    const float a1 = 2.0f * mx * my + c1;
    const float a2 = 2.0f * (mxys[j] - mx * my) + c2;
    const float b1 = mx * mx + my * my + c1;
    const float b2 = (mxxs[j] - mx * mx) + (myys[j] - my * my) + c2;
    const float inv_d = 1.0f / (b1 * b2);
    const float s = a1 * a2 * inv_d;
    const float kn = keep[j] * inv_n;
    s_kept[j] = keep[j] * s;
    g_mx[j] = 2.0f * kn * (my * (a2 - a1) - mx * s * (b2 - b1)) * inv_d;
    g_mxx[j] = -kn * s * b1 * inv_d;  // −S / B2
    g_mxy[j] = 2.0f * kn * a1 * inv_d;
  }
}

/// Sum of a float row in double, four fixed interleaved accumulators (deterministic).
double sum_in_double(const float* v, int n) {
  double acc[4] = {0.0, 0.0, 0.0, 0.0};
  int j = 0;
  for (; j + 4 <= n; j += 4)
    for (int k = 0; k < 4; ++k) acc[k] += static_cast<double>(v[j + k]);
  for (; j < n; ++j) acc[0] += static_cast<double>(v[j]);
  return (acc[0] + acc[1]) + (acc[2] + acc[3]);
}

void check_same_shape(const ImageF& a, const ImageF& b) {
  MVGSR_CHECK(a.width() == b.width() && a.height() == b.height() && a.channels() == b.channels(),
              "images differ in size or channel count");
}

void check_mask(const ImageF& img, const ImageU8* mask) {
  if (mask == nullptr) return;
  MVGSR_CHECK(
      mask->width() == img.width() && mask->height() == img.height() && mask->channels() == 1,
      "mask must be one channel of the image's size");
}

std::int64_t task_count(int height) {
  return (height + kRowsPerTask - 1) / kRowsPerTask;
}

/// What a non-zero mask pixel means.
enum class MaskRole { kValid, kIgnore };

/// Number of counted pixels (all of them when there is no mask).
std::size_t counted_pixels(const ImageF& img, const ImageU8* mask, MaskRole role) {
  if (mask == nullptr) return img.pixel_count();
  std::size_t set = 0;
  for (const std::uint8_t v : mask->data()) set += v != 0 ? 1 : 0;
  return role == MaskRole::kValid ? set : img.pixel_count() - set;
}

/// Σ term(i) for i in [0, n) in eight interleaved partial sums, added in a fixed order: one
/// running double sum is bound by the add's latency and stays scalar; eight vectorise. The order
/// depends on n alone, so a row's sum is still a function of its values.
template <class Term>
double lane_sum(std::size_t n, Term&& term) {
  constexpr std::size_t kLanes = 8;
  double acc[kLanes] = {};
  std::size_t i = 0;
  for (; i + kLanes <= n; i += kLanes)
    for (std::size_t k = 0; k < kLanes; ++k) acc[k] += term(i + k);
  double s = 0;
  for (; i < n; ++i) s += term(i);
  for (std::size_t k = 0; k < kLanes; ++k) s += acc[k];
  return s;
}

}  // namespace

double mse(const ImageF& a, const ImageF& b, const ImageU8* valid_mask, int threads) {
  check_same_shape(a, b);
  check_mask(a, valid_mask);
  const int width = a.width();
  const int ch = a.channels();
  std::vector<double> row_sums(static_cast<std::size_t>(a.height()), 0.0);
  parallel_for(a.height(), threads, [&](std::int64_t y64) {
    const int y = static_cast<int>(y64);
    const auto ra = a.row(y);
    const auto rb = b.row(y);
    double s = 0.0;
    if (valid_mask == nullptr) {
      const float* pa = ra.data();
      const float* pb = rb.data();
      s = lane_sum(ra.size(), [&](std::size_t i) {
        const double d = static_cast<double>(pa[i]) - static_cast<double>(pb[i]);
        return d * d;
      });
    } else {
      for (int x = 0; x < width; ++x) {
        if (valid_mask->at(x, y) == 0) continue;
        for (int c = 0; c < ch; ++c) {
          const double d =
              static_cast<double>(ra[x * ch + c]) - static_cast<double>(rb[x * ch + c]);
          s += d * d;
        }
      }
    }
    row_sums[static_cast<std::size_t>(y)] = s;
  });
  const std::size_t n =
      counted_pixels(a, valid_mask, MaskRole::kValid) * static_cast<std::size_t>(ch);
  if (n == 0) return std::numeric_limits<double>::quiet_NaN();
  double total = 0.0;
  for (const double s : row_sums) total += s;
  return total / static_cast<double>(n);
}

double psnr(const ImageF& a, const ImageF& b, const ImageU8* valid_mask, int threads) {
  const double e = mse(a, b, valid_mask, threads);
  if (std::isnan(e)) return e;
  if (e == 0.0) return std::numeric_limits<double>::infinity();
  return 10.0 * std::log10(1.0 / e);
}

double ssim(const ImageF& a, const ImageF& b, int threads) {
  check_same_shape(a, b);
  MVGSR_CHECK(a.width() >= kTaps && a.height() >= kTaps,
              "ssim needs images of at least 11x11 pixels (as scikit-image)");
  const int width = a.width();
  const int height = a.height();
  const int ch = a.channels();
  const std::size_t plane_size = Planes<double>::size(width, height, ch);
  std::vector<double> storage(2 * plane_size);
  const Planes<double> x{width, height, ch, storage.data()};
  const Planes<double> y{width, height, ch, storage.data() + plane_size};
  deinterleave_pair(a, b, x, y, threads);
  const auto w = gaussian_taps<double>();
  // Per task and channel partial sums of the cropped map, added in a fixed order afterwards.
  const std::int64_t tasks = task_count(height);
  std::vector<double> partial(static_cast<std::size_t>(tasks) * ch, 0.0);
  parallel_for(tasks, threads, [&](std::int64_t t) {
    MomentRows<double> m(width);
    const int row_begin = std::max(static_cast<int>(t) * kRowsPerTask, kRadius);
    const int row_end = std::min((static_cast<int>(t) + 1) * kRowsPerTask, height - kRadius);
    for (int c = 0; c < ch; ++c) {
      double s = 0.0;
      for (int row = row_begin; row < row_end; ++row) {
        m.compute(x, y, c, row, Boundary::kReflect, w);
        for (int j = kRadius; j < width - kRadius; ++j)
          s += ssim_entry(m.mx()[j], m.my()[j], m.mxx()[j], m.myy()[j], m.mxy()[j]);
      }
      partial[static_cast<std::size_t>(t) * ch + c] = s;
    }
  });
  const double n = static_cast<double>(width - 2 * kRadius) * (height - 2 * kRadius);
  double mean_of_channels = 0.0;
  for (int c = 0; c < ch; ++c) {
    double s = 0.0;
    for (std::int64_t t = 0; t < tasks; ++t) s += partial[static_cast<std::size_t>(t) * ch + c];
    mean_of_channels += s / n;
  }
  return mean_of_channels / ch;
}

namespace {

/// ssim_with_grad into reusable storage: `scratch` grows to 5 planes, `result.grad` is reallocated
/// only when the shape changes (every entry is overwritten).
void ssim_with_grad_into(const ImageF& rendered, const ImageF& target, const ImageU8* ignore_mask,
                         int threads, std::vector<float>& scratch, SsimLossResult& result) {
  check_same_shape(rendered, target);
  check_mask(rendered, ignore_mask);
  const int width = rendered.width();
  const int height = rendered.height();
  const int ch = rendered.channels();
  if (result.grad.width() != width || result.grad.height() != height ||
      result.grad.channels() != ch)
    result.grad = ImageF(width, height, ch);
  result.counted =
      counted_pixels(rendered, ignore_mask, MaskRole::kIgnore) * static_cast<std::size_t>(ch);
  result.value = 1.0;
  if (result.counted == 0) {  // value 1, zero gradient
    std::fill(result.grad.data().begin(), result.grad.data().end(), 0.0f);
    return;
  }
  const float inv_n = static_cast<float>(1.0 / static_cast<double>(result.counted));

  const std::size_t plane_size = Planes<float>::size(width, height, ch);
  if (scratch.size() < 5 * plane_size) scratch.resize(5 * plane_size);
  const auto plane = [&](int i) {
    return Planes<float>{width, height, ch,
                         scratch.data() + static_cast<std::size_t>(i) * plane_size};
  };
  const Planes<float> x = plane(0);
  const Planes<float> y = plane(1);
  deinterleave_pair(rendered, target, x, y, threads);
  const auto w = gaussian_taps<float>();
  // Per map entry, d(value)/d(moment) for the moments that depend on x: μx, E[x²], E[xy].
  // The value depends on x only through these (each a Gaussian filter of x, x², x·y), so
  // d value/d x_q = Gᵀ(dμx)_q + 2·x_q·Gᵀ(dE[x²])_q + y_q·Gᵀ(dE[xy])_q, and with zero padding and a
  // symmetric window Gᵀ is the same filter.
  const Planes<float> d_mx = plane(2);
  const Planes<float> d_mxx = plane(3);
  const Planes<float> d_mxy = plane(4);

  const std::int64_t tasks = task_count(height);
  std::vector<double> partial(static_cast<std::size_t>(tasks), 0.0);
  parallel_for(tasks, threads, [&](std::int64_t t) {
    MomentRows<float> m(width);
    std::vector<float> keep(static_cast<std::size_t>(width), 1.0f);  // 0 at ignored pixels
    std::vector<float> s_kept(static_cast<std::size_t>(width));
    const int row_begin = static_cast<int>(t) * kRowsPerTask;
    const int row_end = std::min(row_begin + kRowsPerTask, height);
    double s_sum = 0.0;
    for (int row = row_begin; row < row_end; ++row) {
      if (ignore_mask != nullptr) {
        const auto ignored = ignore_mask->row(row);
        for (int j = 0; j < width; ++j) keep[j] = ignored[j] != 0 ? 0.0f : 1.0f;
      }
      for (int c = 0; c < ch; ++c) {
        m.compute(x, y, c, row, Boundary::kZero, w);
        map_row_with_grad(m, keep.data(), inv_n, width, s_kept.data(), d_mx.row(c, row),
                          d_mxx.row(c, row), d_mxy.row(c, row));
        s_sum += sum_in_double(s_kept.data(), width);
      }
    }
    partial[static_cast<std::size_t>(t)] = s_sum;
  });
  double total = 0.0;
  for (const double s : partial) total += s;
  result.value = total / static_cast<double>(result.counted);

  // Backward: filter the three coefficient planes and combine per pixel.
  parallel_for(tasks, threads, [&](std::int64_t t) {
    const int pw = width + 2 * kRadius;
    std::vector<float> padded(static_cast<std::size_t>(3) * pw);
    std::vector<float> filtered(static_cast<std::size_t>(3) * width);
    const std::vector<float> zero_row(static_cast<std::size_t>(width), 0.0f);
    const int row_begin = static_cast<int>(t) * kRowsPerTask;
    const int row_end = std::min(row_begin + kRowsPerTask, height);
    for (int row = row_begin; row < row_end; ++row) {
      const std::uint8_t* ignored = ignore_mask != nullptr ? ignore_mask->row(row).data() : nullptr;
      float* grad_row = result.grad.row(row).data();
      for (int c = 0; c < ch; ++c) {
        const Planes<float>* coeffs[3] = {&d_mx, &d_mxx, &d_mxy};
        for (int q = 0; q < 3; ++q) {
          float* pad = padded.data() + static_cast<std::size_t>(q) * pw;
          vertical_filter(tap_rows(*coeffs[q], c, row, Boundary::kZero, zero_row.data()), w, width,
                          pad + kRadius);
          fill_row_borders(pad, width, Boundary::kZero);
        }
        for (int q = 0; q < 3; ++q)
          filter_padded_row(padded.data() + static_cast<std::size_t>(q) * pw, w, width,
                            filtered.data() + static_cast<std::size_t>(q) * width);
        const float* f_mx = filtered.data();
        const float* f_mxx = f_mx + width;
        const float* f_mxy = f_mxx + width;
        const float* xr = x.row(c, row);
        const float* yr = y.row(c, row);
        for (int j = 0; j < width; ++j) {
          const bool skip = ignored != nullptr && ignored[j] != 0;
          grad_row[j * ch + c] = skip ? 0.0f : f_mx[j] + 2.0f * xr[j] * f_mxx[j] + yr[j] * f_mxy[j];
        }
      }
    }
  });
}

}  // namespace

const SsimLossResult& SsimLoss::compute(const ImageF& rendered, const ImageF& target,
                                        const ImageU8* ignore_mask) {
  ssim_with_grad_into(rendered, target, ignore_mask, threads_, scratch_, result_);
  return result_;
}

SsimLossResult ssim_with_grad(const ImageF& rendered, const ImageF& target,
                              const ImageU8* ignore_mask, int threads) {
  std::vector<float> scratch;
  SsimLossResult result;
  ssim_with_grad_into(rendered, target, ignore_mask, threads, scratch, result);
  return result;
}

double l1_with_grad(const ImageF& rendered, const ImageF& target, const ImageU8* ignore_mask,
                    ImageF* grad, int threads) {
  check_same_shape(rendered, target);
  check_mask(rendered, ignore_mask);
  const int width = rendered.width();
  const int ch = rendered.channels();
  const std::size_t counted =
      counted_pixels(rendered, ignore_mask, MaskRole::kIgnore) * static_cast<std::size_t>(ch);
  if (grad != nullptr &&
      (grad->width() != width || grad->height() != rendered.height() || grad->channels() != ch))
    *grad = ImageF(width, rendered.height(), ch);  // otherwise reused: every entry is overwritten
  if (counted == 0) {
    if (grad != nullptr) std::fill(grad->data().begin(), grad->data().end(), 0.0f);
    return 0.0;
  }
  const float inv_n = static_cast<float>(1.0 / static_cast<double>(counted));
  std::vector<double> row_sums(static_cast<std::size_t>(rendered.height()), 0.0);
  parallel_for(rendered.height(), threads, [&](std::int64_t y64) {
    const int y = static_cast<int>(y64);
    const auto rr = rendered.row(y);
    const auto rt = target.row(y);
    float* g = grad != nullptr ? grad->row(y).data() : nullptr;
    double s = 0.0;
    if (ignore_mask == nullptr && g != nullptr) {
      const float* pr = rr.data();
      const float* pt = rt.data();
      s = lane_sum(rr.size(), [&](std::size_t i) {
        const float d = pr[i] - pt[i];
        g[i] = d > 0.0f ? inv_n : (d < 0.0f ? -inv_n : 0.0f);
        return std::abs(static_cast<double>(pr[i]) - static_cast<double>(pt[i]));
      });
      row_sums[static_cast<std::size_t>(y)] = s;
      return;
    }
    for (int x = 0; x < width; ++x) {
      if (ignore_mask != nullptr && ignore_mask->at(x, y) != 0) {
        if (g != nullptr) std::fill_n(g + static_cast<std::size_t>(x) * ch, ch, 0.0f);
        continue;
      }
      for (int c = 0; c < ch; ++c) {
        const std::size_t i = static_cast<std::size_t>(x) * ch + c;
        const float d = rr[i] - rt[i];
        s += std::abs(static_cast<double>(rr[i]) - static_cast<double>(rt[i]));
        if (g != nullptr) g[i] = d > 0.0f ? inv_n : (d < 0.0f ? -inv_n : 0.0f);
      }
    }
    row_sums[static_cast<std::size_t>(y)] = s;
  });
  double total = 0.0;
  for (const double s : row_sums) total += s;
  return total / static_cast<double>(counted);
}

}  // namespace mvgsr
