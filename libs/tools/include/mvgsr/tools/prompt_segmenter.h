#pragma once
/// Point-prompted segmentation for the boundary refinement of the distractor masks (MVGSR's
/// Mask_sam, paper §"Distractor Detection", third step). The paper prompts SAM with points sampled
/// in Mask_mv; here one interface takes an image, positive and negative points and an optional
/// prior mask and returns scored candidate masks, so a SAM backend (image encoder + prompt decoder
/// returning masks with predicted IoU) can be added beside the built-in OpenCV GrabCut backend.
///
/// Coordinates are continuous pixel coordinates (docs/conventions.md: pixel (x, y) covers
/// [x, x+1) × [y, y+1), its centre is (x + 0.5, y + 0.5)). Masks are 8-bit, 255 = object.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"

namespace mvgsr::tools {

/// An axis-aligned pixel rectangle [x, x + width) × [y, y + height).
struct PixelRect {
  int x = 0, y = 0, width = 0, height = 0;
  [[nodiscard]] bool empty() const { return width <= 0 || height <= 0; }
};

/// What to segment. Non-owning: `prior` must outlive the call.
struct SegmentPrompt {
  std::vector<Vec2> positive;  ///< points on the object (at least one)
  std::vector<Vec2> negative;  ///< points off the object (may be empty)
  /// Optional coarse mask of the object (image size, 255 = object): Mask_mv's component. SAM
  /// accepts a low-resolution mask prompt; GrabCut uses it as "probably foreground".
  const ImageU8* prior = nullptr;
  /// Where the object lies, with a margin; empty = the whole image. A backend may work inside it
  /// only (GrabCut does) or ignore it (SAM sees the whole image).
  PixelRect roi;
};

/// One candidate segmentation.
struct Segmentation {
  ImageU8 mask;      ///< image size, 255 = object
  double score = 0;  ///< quality estimate in [0, 1], higher is better (SAM: predicted IoU)
};

class PromptSegmenter {
 public:
  virtual ~PromptSegmenter();
  [[nodiscard]] virtual std::string name() const = 0;
  /// True when segment() may run on several threads at once (the caller then refines views in
  /// parallel). Default false: a backend with a model session serialises its calls.
  [[nodiscard]] virtual bool concurrent() const { return false; }
  /// Candidate masks for the prompt, best first (SAM returns three, GrabCut one); empty when the
  /// backend cannot segment this prompt (e.g. GrabCut with no background pixels in the region).
  /// `rgb`: 3 channels, sRGB 0..1. Errors: kInvalidArgument (no positive point, a size mismatch),
  /// kInternal (the backend failed).
  [[nodiscard]] virtual Result<std::vector<Segmentation>> segment(const ImageF& rgb,
                                                                  const SegmentPrompt& prompt) = 0;
};

/// The GrabCut backend (cv::grabCut, mask initialisation) inside the prompt's region:
///   GC_FGD      disks of `point_radius` px around the positive points,
///   GC_BGD      disks around the negative points and every region pixel outside the prior's
///               (else the positive points') bounding box grown by `box_margin`,
///   GC_PR_FGD   the prior mask,
///   GC_PR_BGD   the rest (the band around the prior inside the grown box).
/// Only the connected parts of the result that touch a positive point are kept. Score: edge
/// alignment r / (1 + r), with r the mean Sobel magnitude of the grey image on the mask's boundary
/// divided by the region's mean (a good cut follows image edges; SAM's predicted IoU plays this
/// role in the paper).
struct GrabCutOptions {
  /// GrabCut EM iterations, ≥ 1. 3: on the robustified sample the masks equal those of 5 (within
  /// 0.1 % of pixels) at 2.5× less time.
  int iterations = 3;
  int point_radius = 2;  ///< px, ≥ 0 (0 = the point's pixel only)
  /// × the box's larger side (at least 3 px), ≥ 0. Mask_mv seeds are often a small part of their
  /// distractor; on the synthetic sample at r = 1.0, Mask_sam IoU 0.758 with 0.25, 0.809 with 1.
  double box_margin = 1.0;
  /// Largest region (pixels) cut at full resolution: 0 (no limit) or ≥ 64. A larger region is
  /// cut at 1/f of its size (f the smallest integer that brings it within the limit: f × f pixel
  /// blocks averaged; a block holding a prompt point's disk keeps its sure label) and the result
  /// is interpolated back bilinearly, the sure labels restored at full resolution; a reduced
  /// region without enough samples for GrabCut's mixtures is cut at full resolution. GrabCut's
  /// max-flow grows with the region's pixels, so the cost of a distractor no longer grows with the
  /// image's resolution. Measured on DTU scan24, r = 1.0 (Mask_sam pooled IoU, GrabCut seconds on 2
  /// threads): 400×300 no limit 0.965 in 215 s, 40,000 0.967 in 139 s, 10,000 0.962 in 75 s;
  /// 800×600 no limit 0.951 in 1,620 s, 40,000 0.957 in 735 s, 10,000 0.953 in 334 s.
  int max_pixels = 10000;
  [[nodiscard]] Result<void> validate() const;
};

/// Errors: kInvalidArgument (options).
[[nodiscard]] Result<std::unique_ptr<PromptSegmenter>> make_grabcut_segmenter(
    const GrabCutOptions& options = {});

/// "grabcut" (the default) by name; "sam" is not built in yet. Errors: kInvalidArgument for an
/// unknown name, kUnsupported for "sam".
[[nodiscard]] Result<std::unique_ptr<PromptSegmenter>> make_segmenter(
    std::string_view backend, const GrabCutOptions& grabcut = {});

}  // namespace mvgsr::tools
