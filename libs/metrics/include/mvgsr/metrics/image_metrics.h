#pragma once
/// Image metrics for evaluation and photometric losses (with exact gradients) for training.
///
/// Two SSIM conventions live here, on purpose:
///  - `ssim()` is the *evaluation metric* and matches scikit-image
///    `structural_similarity(a, b, channel_axis=-1, data_range=1, gaussian_weights=True, sigma=1.5,
///    use_sample_covariance=False)` on float64 input: an 11×11 Gaussian window (σ = 1.5, truncated
///    at 3.5σ → radius 5), scipy's 'reflect' boundary (half-sample symmetric: d c b a | a b c d | d
///    c b a), and the mean of the SSIM map after cropping a 5-pixel border, per channel, averaged
///    over channels.
///  - `ssim_with_grad()` is the *training loss* and matches 3D Gaussian Splatting's `ssim()`
///    (F.conv2d with the same 11×11 window, zero padding of 5, output the same size) — no crop: the
///    mean runs over every pixel that is not ignored.
/// Both use C1 = 0.01², C2 = 0.03² (data range 1) and population (not sample) covariances.
///
/// Images are interleaved float (any channel count, RGB in practice), nominally 0..1. Mismatched
/// sizes are caller bugs and abort through MVGSR_CHECK. All functions are deterministic: the result
/// is bit-identical for every thread count (`threads`: 0 = all hardware threads).
///
/// Mask polarity differs by purpose and the parameter names say which:
///  - `valid_mask` (evaluation): pixels with mask != 0 are counted (object masks, 255 = object).
///  - `ignore_mask` (training): pixels with mask != 0 are ignored (distractor masks, 255 =
///  distractor).
/// Masks are one-channel images of the same width and height; a pixel's flag covers all channels.

#include <cstddef>
#include <vector>

#include "mvgsr/core/image.h"

namespace mvgsr {

/// Radius of the SSIM window (11×11) and its Gaussian σ in pixels, shared by both conventions.
inline constexpr int kSsimWindowRadius = 5;
inline constexpr double kSsimSigma = 1.5;

/// PSNR in dB for data range 1: 10·log10(1 / MSE), the MSE over all channels of the counted pixels
/// (scikit-image `peak_signal_noise_ratio(a, b, data_range=1)` when no mask is given).
/// Returns +infinity when the counted pixels are identical (MSE = 0) and NaN when no pixel is
/// counted.
[[nodiscard]] double psnr(const ImageF& a, const ImageF& b, const ImageU8* valid_mask = nullptr,
                          int threads = 0);

/// Mean squared error over all channels of the counted pixels (NaN when none is counted).
[[nodiscard]] double mse(const ImageF& a, const ImageF& b, const ImageU8* valid_mask = nullptr,
                         int threads = 0);

/// Evaluation SSIM in scikit-image's convention (see the file comment), computed in double.
/// Agrees with scikit-image to ~1e-12 when scikit-image is given float64 arrays (for float32 arrays
/// scikit-image computes in float32 and differs by ~1e-6). Requires width and height >= 11, as
/// scikit-image does (checked).
[[nodiscard]] double ssim(const ImageF& a, const ImageF& b, int threads = 0);

/// The training SSIM and its gradient.
struct SsimLossResult {
  /// Mean of the 3DGS SSIM map over the counted (not ignored) pixels and all channels; the
  /// trainer's loss term is 1 − value. 1 when nothing is counted, so that term contributes nothing.
  double value = 1.0;
  /// d value / d rendered, same shape as `rendered`; exactly zero at ignored pixels.
  ImageF grad;
  /// Number of map entries (pixels × channels) in the mean.
  std::size_t counted = 0;
};

/// 3DGS-convention SSIM (zero padding, no crop; see the file comment) in float, with its exact
/// gradient with respect to `rendered` (the target is constant).
///
/// With an `ignore_mask`, the value is the mean of the SSIM map over the entries of pixels that are
/// not ignored. The windows of counted pixels still read the values of ignored neighbours (as the
/// masked losses of 3DGS-based robust methods do), so ignored pixels would receive gradient through
/// their neighbours' windows; to guarantee that no gradient reaches an ignored pixel, the gradient
/// there is set to zero (it is then the exact gradient of the value restricted to counted pixels).
///
/// Cost: 8 separable 11-tap filters per channel, vectorised, no allocation per pixel; ~3 ms at
/// 400×300 RGB on one core (AVX-512 VM). For a training loop prefer SsimLoss (no per-call buffers).
[[nodiscard]] SsimLossResult ssim_with_grad(const ImageF& rendered, const ImageF& target,
                                            const ImageU8* ignore_mask = nullptr, int threads = 0);

/// The training SSIM as a reusable object for the training loop: it keeps its scratch planes (five
/// image-sized float planes) and its gradient image between calls, so that at a fixed resolution
/// nothing is allocated after the first call (allocating and zeroing those ~24 bytes per pixel
/// each call cost ~10–15 % of ssim_with_grad at 400×300 and 800×600, more when the allocator
/// returns fresh pages). Values are bit-identical to ssim_with_grad(). Not thread-safe: one object
/// per concurrent caller.
class SsimLoss {
 public:
  /// `threads`: 0 = all hardware threads.
  explicit SsimLoss(int threads = 0) : threads_(threads) {}

  /// Same as ssim_with_grad(rendered, target, ignore_mask, threads); the returned reference (and
  /// its grad) is valid until the next call.
  const SsimLossResult& compute(const ImageF& rendered, const ImageF& target,
                                const ImageU8* ignore_mask = nullptr);

 private:
  int threads_;
  std::vector<float> scratch_;  // planes x, y and the three moment coefficients
  SsimLossResult result_;
};

/// Mean absolute error over the counted pixels (all channels) and, when `grad` is not null, its
/// subgradient d value / d rendered written there (reallocated only when its shape differs from
/// `rendered`, so a training loop can pass the same image every iteration): sign(r − t)
/// divided by the number of counted entries, 0 where r == t and at ignored pixels.
/// Returns 0 (and a zero gradient) when every pixel is ignored.
double l1_with_grad(const ImageF& rendered, const ImageF& target, const ImageU8* ignore_mask,
                    ImageF* grad, int threads = 0);

}  // namespace mvgsr
