#include "mvgsr/tools/prompt_segmenter.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/imgproc.hpp>
#include <string>

#include "mvgsr/core/random.h"

namespace mvgsr::tools {

PromptSegmenter::~PromptSegmenter() = default;

namespace {
/// The smallest region limit: a reduced cut still has room for both of GrabCut's mixtures.
constexpr int kMinReducedPixels = 64;
}  // namespace

Result<void> GrabCutOptions::validate() const {
  if (iterations < 1) return fail(ErrorCode::kInvalidArgument, "grabcut iterations must be >= 1");
  if (point_radius < 0)
    return fail(ErrorCode::kInvalidArgument, "grabcut point radius must be >= 0");
  if (!(box_margin >= 0) || !std::isfinite(box_margin))
    return fail(ErrorCode::kInvalidArgument, "grabcut box margin must be >= 0");
  if (max_pixels != 0 && max_pixels < kMinReducedPixels)
    return fail(ErrorCode::kInvalidArgument, "grabcut max pixels must be 0 (no limit) or >= " +
                                                 std::to_string(kMinReducedPixels));
  return ok();
}

namespace {

/// GrabCut's Gaussian mixtures have 5 components each; k-means needs at least that many samples.
constexpr int kMinModelSamples = 5;

PixelRect clamp_rect(const PixelRect& r, int w, int h) {
  if (r.empty()) return {0, 0, w, h};
  const int x0 = std::clamp(r.x, 0, w), y0 = std::clamp(r.y, 0, h);
  const int x1 = std::clamp(r.x + r.width, 0, w), y1 = std::clamp(r.y + r.height, 0, h);
  return {x0, y0, x1 - x0, y1 - y0};
}

/// Whether both of GrabCut's mixtures get enough samples from `labels`.
bool enough_samples(const cv::Mat& labels) {
  int n_fg = 0, n_bg = 0;
  for (int y = 0; y < labels.rows; ++y)
    for (int x = 0; x < labels.cols; ++x) {
      const auto l = labels.at<std::uint8_t>(y, x);
      (l == cv::GC_FGD || l == cv::GC_PR_FGD ? n_fg : n_bg) += 1;
    }
  return n_fg >= kMinModelSamples && n_bg >= kMinModelSamples;
}

/// The smallest integer f with ⌈w / f⌉ · ⌈h / f⌉ ≤ max_pixels; 1 without a limit.
int reduction_factor(int w, int h, int max_pixels) {
  if (max_pixels <= 0) return 1;
  int f = 1;
  while (static_cast<std::int64_t>((w + f - 1) / f) * ((h + f - 1) / f) > max_pixels) ++f;
  return f;
}

/// `bgr` and its GrabCut `labels` at 1/f, block by block (f × f, clipped at the far sides): the
/// block's mean colour; GC_FGD when the block holds one, else GC_BGD when it holds one, else the
/// majority of its probable labels (a tie: probably foreground).
void reduce(const cv::Mat& bgr, const cv::Mat& labels, int f, cv::Mat& small_bgr,
            cv::Mat& small_labels) {
  const int sw = (bgr.cols + f - 1) / f, sh = (bgr.rows + f - 1) / f;
  small_bgr.create(sh, sw, CV_8UC3);
  small_labels.create(sh, sw, CV_8UC1);
  for (int by = 0; by < sh; ++by)
    for (int bx = 0; bx < sw; ++bx) {
      std::int64_t sum[3] = {0, 0, 0}, n = 0, fgd = 0, bgd = 0, pr_fgd = 0;
      for (int y = by * f; y < std::min(bgr.rows, (by + 1) * f); ++y)
        for (int x = bx * f; x < std::min(bgr.cols, (bx + 1) * f); ++x) {
          const auto& c = bgr.at<cv::Vec3b>(y, x);
          for (int k = 0; k < 3; ++k) sum[k] += c[k];
          ++n;
          const auto l = labels.at<std::uint8_t>(y, x);
          fgd += l == cv::GC_FGD, bgd += l == cv::GC_BGD, pr_fgd += l == cv::GC_PR_FGD;
        }
      auto& c = small_bgr.at<cv::Vec3b>(by, bx);
      for (int k = 0; k < 3; ++k) c[k] = static_cast<std::uint8_t>((sum[k] + n / 2) / n);
      small_labels.at<std::uint8_t>(by, bx) =
          static_cast<std::uint8_t>(fgd               ? cv::GC_FGD
                                    : bgd             ? cv::GC_BGD
                                    : 2 * pr_fgd >= n ? cv::GC_PR_FGD
                                                      : cv::GC_PR_BGD);
    }
}

/// The foreground of `small_labels` (a cut at 1/f) at w × h: the 0/1 foreground interpolated
/// bilinearly between block centres, ≥ 0.5 kept (255).
cv::Mat expand_foreground(const cv::Mat& small_labels, int f, int w, int h) {
  const int sw = small_labels.cols, sh = small_labels.rows;
  const auto on = [&](int x, int y) {
    const auto l = small_labels.at<std::uint8_t>(y, x);
    return l == cv::GC_FGD || l == cv::GC_PR_FGD ? 1.f : 0.f;
  };
  // Per full-resolution coordinate: the lower block and the upper block's weight.
  const auto taps = [f](int n, int small_n) {
    std::vector<std::pair<int, float>> t(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) {
      const float u = std::clamp((static_cast<float>(i) + 0.5f) / static_cast<float>(f) - 0.5f, 0.f,
                                 static_cast<float>(small_n - 1));
      const int i0 = std::min(static_cast<int>(u), small_n - 1);
      t[static_cast<std::size_t>(i)] = {i0, u - static_cast<float>(i0)};
    }
    return t;
  };
  const auto tx = taps(w, sw), ty = taps(h, sh);
  cv::Mat fg(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    const auto [y0, b] = ty[static_cast<std::size_t>(y)];
    const int y1 = std::min(y0 + 1, sh - 1);
    for (int x = 0; x < w; ++x) {
      const auto [x0, a] = tx[static_cast<std::size_t>(x)];
      const int x1 = std::min(x0 + 1, sw - 1);
      const float v = (1 - b) * ((1 - a) * on(x0, y0) + a * on(x1, y0)) +
                      b * ((1 - a) * on(x0, y1) + a * on(x1, y1));
      fg.at<std::uint8_t>(y, x) = v >= 0.5f ? 255 : 0;
    }
  }
  return fg;
}

/// Mean Sobel magnitude on the mask boundary over the region's mean, mapped to [0, 1).
double edge_score(const cv::Mat& grey, const cv::Mat& fg) {
  cv::Mat gx, gy, mag;
  cv::Sobel(grey, gx, CV_32F, 1, 0);
  cv::Sobel(grey, gy, CV_32F, 0, 1);
  cv::magnitude(gx, gy, mag);
  double boundary = 0;
  std::size_t n = 0;
  for (int y = 0; y < fg.rows; ++y)
    for (int x = 0; x < fg.cols; ++x) {
      if (!fg.at<std::uint8_t>(y, x)) continue;
      const bool edge = (x > 0 && !fg.at<std::uint8_t>(y, x - 1)) ||
                        (x + 1 < fg.cols && !fg.at<std::uint8_t>(y, x + 1)) ||
                        (y > 0 && !fg.at<std::uint8_t>(y - 1, x)) ||
                        (y + 1 < fg.rows && !fg.at<std::uint8_t>(y + 1, x));
      if (!edge) continue;
      boundary += mag.at<float>(y, x);
      ++n;
    }
  if (n == 0) return 0;
  const double r = boundary / static_cast<double>(n) / (cv::mean(mag)[0] + 1e-6);
  return r / (1 + r);
}

class GrabCutSegmenter final : public PromptSegmenter {
 public:
  explicit GrabCutSegmenter(const GrabCutOptions& o) : o_(o) {}
  [[nodiscard]] std::string name() const override { return "grabcut"; }
  [[nodiscard]] bool concurrent() const override { return true; }  // no state besides options

  Result<std::vector<Segmentation>> segment(const ImageF& rgb,
                                            const SegmentPrompt& prompt) override {
    const int w = rgb.width(), h = rgb.height();
    if (rgb.channels() != 3 || w < 1 || h < 1)
      return fail(ErrorCode::kInvalidArgument, "grabcut: the image must be RGB");
    if (prompt.positive.empty())
      return fail(ErrorCode::kInvalidArgument, "grabcut: the prompt has no positive point");
    if (prompt.prior && (prompt.prior->width() != w || prompt.prior->height() != h ||
                         prompt.prior->channels() != 1))
      return fail(ErrorCode::kInvalidArgument, "grabcut: the prior mask's size differs");
    const PixelRect roi = clamp_rect(prompt.roi, w, h);
    if (roi.empty()) return std::vector<Segmentation>{};

    cv::Mat bgr(roi.height, roi.width, CV_8UC3), grey;
    for (int y = 0; y < roi.height; ++y)
      for (int x = 0; x < roi.width; ++x)
        for (int c = 0; c < 3; ++c)
          bgr.at<cv::Vec3b>(y, x)[2 - c] = static_cast<std::uint8_t>(
              std::lround(255.f * std::clamp(rgb.at(roi.x + x, roi.y + y, c), 0.f, 1.f)));
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);

    // The box: the prior's pixels in the region, else the positive points.
    int bx0 = roi.width, by0 = roi.height, bx1 = -1, by1 = -1;
    const auto grow_box = [&](int x, int y) {
      bx0 = std::min(bx0, x), by0 = std::min(by0, y), bx1 = std::max(bx1, x),
      by1 = std::max(by1, y);
    };
    if (prompt.prior)
      for (int y = 0; y < roi.height; ++y)
        for (int x = 0; x < roi.width; ++x)
          if (prompt.prior->at(roi.x + x, roi.y + y)) grow_box(x, y);
    const auto local = [&](const Vec2& p) {
      return cv::Point(static_cast<int>(std::floor(p.x())) - roi.x,
                       static_cast<int>(std::floor(p.y())) - roi.y);
    };
    if (bx1 < 0)
      for (const Vec2& p : prompt.positive) {
        const cv::Point q = local(p);
        if (q.x >= 0 && q.y >= 0 && q.x < roi.width && q.y < roi.height) grow_box(q.x, q.y);
      }
    if (bx1 < 0) return std::vector<Segmentation>{};  // nothing of the object in the region
    const int margin = std::max(
        3, static_cast<int>(std::lround(o_.box_margin * std::max(bx1 - bx0 + 1, by1 - by0 + 1))));
    const cv::Rect box(
        cv::Point(std::max(0, bx0 - margin), std::max(0, by0 - margin)),
        cv::Point(std::min(roi.width, bx1 + margin + 1), std::min(roi.height, by1 + margin + 1)));

    cv::Mat labels(roi.height, roi.width, CV_8UC1, cv::Scalar(cv::GC_BGD));
    labels(box).setTo(cv::GC_PR_BGD);
    if (prompt.prior)
      for (int y = 0; y < roi.height; ++y)
        for (int x = 0; x < roi.width; ++x)
          if (prompt.prior->at(roi.x + x, roi.y + y)) labels.at<std::uint8_t>(y, x) = cv::GC_PR_FGD;
    for (const Vec2& p : prompt.negative)
      cv::circle(labels, local(p), o_.point_radius, cv::Scalar(cv::GC_BGD), cv::FILLED);
    for (const Vec2& p : prompt.positive)
      cv::circle(labels, local(p), o_.point_radius, cv::Scalar(cv::GC_FGD), cv::FILLED);

    if (!enough_samples(labels)) return std::vector<Segmentation>{};
    // A region above max_pixels is cut at 1/f (GrabCutOptions::max_pixels).
    const int f = reduction_factor(roi.width, roi.height, o_.max_pixels);
    cv::Mat cut_bgr, cut_labels;  // at full resolution: the same matrices (cut in place)
    if (f > 1) reduce(bgr, labels, f, cut_bgr, cut_labels);
    const bool reduced = f > 1 && enough_samples(cut_labels);  // else: at full resolution
    if (!reduced) {
      cut_bgr = bgr;
      cut_labels = labels;
    }

    cv::Mat bg_model, fg_model;
    // GrabCut's k-means draws from OpenCV's per-thread default RNG; seed it from the prompt so the
    // cut depends only on its inputs, not on what the thread ran before.
    std::uint64_t seed = 0x6A09E667F3BCC909ull;
    for (const Vec2& p : prompt.positive)
      seed = Rng::mix(seed ^ (static_cast<std::uint64_t>(std::llround(p.x() * 16)) << 32) ^
                      static_cast<std::uint64_t>(std::llround(p.y() * 16)));
    cv::theRNG() = cv::RNG(seed);
    try {
      cv::grabCut(cut_bgr, cut_labels, cv::Rect(), bg_model, fg_model, o_.iterations,
                  cv::GC_INIT_WITH_MASK);
    } catch (const cv::Exception& e) {
      return fail(ErrorCode::kInternal, std::string("cv::grabCut: ") + e.what());
    }
    cv::Mat fg;
    if (reduced) {
      fg = expand_foreground(cut_labels, f, roi.width, roi.height);
      // The sure labels hold at full resolution too (`labels` is still the full-size map).
      fg.setTo(255, labels == cv::GC_FGD);
      fg.setTo(0, labels == cv::GC_BGD);
    } else {
      fg = (cut_labels == cv::GC_FGD) | (cut_labels == cv::GC_PR_FGD);
    }

    // Keep the connected parts that hold a positive point.
    cv::Mat parts;
    const int n_parts = cv::connectedComponents(fg, parts, 8, CV_32S);
    std::vector<std::uint8_t> keep(static_cast<std::size_t>(n_parts), 0);
    for (const Vec2& p : prompt.positive) {
      const cv::Point q = local(p);
      if (q.x >= 0 && q.y >= 0 && q.x < roi.width && q.y < roi.height)
        keep[static_cast<std::size_t>(parts.at<int>(q))] = 1;
    }
    keep[0] = 0;  // label 0 is the background
    Segmentation s;
    s.mask = ImageU8(w, h, 1);
    for (int y = 0; y < roi.height; ++y)
      for (int x = 0; x < roi.width; ++x) {
        const bool on = keep[static_cast<std::size_t>(parts.at<int>(y, x))] != 0;
        fg.at<std::uint8_t>(y, x) = on ? 255 : 0;
        if (on) s.mask.at(roi.x + x, roi.y + y) = 255;
      }
    s.score = edge_score(grey, fg);
    return std::vector<Segmentation>{std::move(s)};
  }

 private:
  GrabCutOptions o_;
};

}  // namespace

Result<std::unique_ptr<PromptSegmenter>> make_grabcut_segmenter(const GrabCutOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  return std::unique_ptr<PromptSegmenter>(std::make_unique<GrabCutSegmenter>(options));
}

Result<std::unique_ptr<PromptSegmenter>> make_segmenter(std::string_view backend,
                                                        const GrabCutOptions& grabcut) {
  if (backend == "grabcut") return make_grabcut_segmenter(grabcut);
  if (backend == "sam")
    return fail(ErrorCode::kUnsupported,
                "the SAM segmenter is not built in yet (use grabcut); it plugs in behind "
                "tools::PromptSegmenter");
  return fail(ErrorCode::kInvalidArgument,
              "unknown segmenter '" + std::string(backend) + "' (grabcut | sam)");
}

}  // namespace mvgsr::tools
