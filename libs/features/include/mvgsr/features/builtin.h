#pragma once
/// The `builtin` dense descriptor: weight-free, so the distractor-mask stage runs everywhere.
///
/// The mask stage compares a real photo with a rendered neighbour warped into it and flags cells
/// whose cosine similarity is low (< 0.5). So the descriptor must shrug off what a render changes —
/// a pixel or two of misalignment, blur, colour noise, a small exposure shift — and change strongly
/// where an object covers the static scene. One 8×8-pixel cell holds, concatenated:
///  (a) colour: a soft (trilinear) CIE Lab histogram, 5×5×5 bins (L centres 0, 25, …, 100; a and
///      b centres −60, −30, …, 60, clamped), pooled with a Gaussian window of σ 6 px and of σ 16 px
///      (shares 0.24 and 0.16 of the squared norm). A histogram rather than a mean colour: two
///      different colours fall in different bins (cosine ≈ 0) instead of giving a cosine that
///      depends on the image's mean colour, while blur and a pixel of shift hardly move a window's
///      colour distribution, and the 25–30 unit bins absorb noise and a small exposure change.
///  (b) gradients: orientation histograms, 8 unsigned bins (soft-assigned, weighted by magnitude)
///      of the lightness L/100 after a σ 1 px Gaussian (which makes a sharp photo and a slightly
///      blurred render alike), pooled with σ 4 px at the four sub-cell centres (±4, ±4) px — a
///      2×2 DAISY/SIFT-like layout — and with σ 12 px at the centre: 40 values (share 0.6).
///      Scaled by 1/sqrt(max(Σ, 5·0.004)) — Σ is five times the mean gradient magnitude, so in
///      flat or noise-only areas (below ~0.004 per pixel) the block is short and colour decides —
///      then each 8-bin histogram has its mean removed: the isotropic part (noise, fine grain
///      that a render blurs away) says nothing about what covers the surface, the dominant
///      orientations do, and they survive shift and blur.
/// Histograms are power-normalised (square root: cosines of the colour blocks are Bhattacharyya
/// coefficients, and a few strong gradient bins do not dominate); the 290 values are then
/// L2-normalised. Pooling is a normalised convolution over 4×4-pixel block sums (Gaussian weights
/// of the block centres, divided by the equally weighted pixel count), so windows at the border
/// average the pixels that exist.
///
/// Measured (tests/features/builtin_test.cpp, DTU scan24 000000 800×600 against a copy with five
/// saturated squares, shifted 1 px, blurred σ 1, noise 0.01): 100 % of the cells inside the
/// squares below 0.5, 100 % of the cells away from them above 0.5 (5th percentile 0.96).

#include <memory>

#include "mvgsr/core/image.h"
#include "mvgsr/features/features.h"

namespace mvgsr::features {

inline constexpr int kBuiltinCell = 8;        ///< input pixels per cell (stride)
inline constexpr int kBuiltinChannels = 290;  ///< 2·125 colour + 5·8 gradient

/// Descriptor map of an RGB image (3 channels, 0..1): max(1, round(W/8)) × max(1, round(H/8))
/// cells, stride W/cells (exactly 8 when W is a multiple of 8). `threads`: 0 = all.
[[nodiscard]] FeatureMap builtin_features(const ImageF& rgb, int threads);

/// The `builtin` FeatureExtractor (no weights; options.threads only).
[[nodiscard]] std::unique_ptr<FeatureExtractor> make_builtin_extractor(
    const FeatureOptions& options);

}  // namespace mvgsr::features
