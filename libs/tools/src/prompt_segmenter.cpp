#include "mvgsr/tools/prompt_segmenter.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "mvgsr/core/random.h"

namespace mvgsr::tools {

PromptSegmenter::~PromptSegmenter() = default;

Result<void> GrabCutOptions::validate() const {
  if (iterations < 1) return fail(ErrorCode::kInvalidArgument, "grabcut iterations must be >= 1");
  if (point_radius < 0)
    return fail(ErrorCode::kInvalidArgument, "grabcut point radius must be >= 0");
  if (!(box_margin >= 0) || !std::isfinite(box_margin))
    return fail(ErrorCode::kInvalidArgument, "grabcut box margin must be >= 0");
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

    int n_fg = 0, n_bg = 0;
    for (int y = 0; y < labels.rows; ++y)
      for (int x = 0; x < labels.cols; ++x) {
        const auto l = labels.at<std::uint8_t>(y, x);
        (l == cv::GC_FGD || l == cv::GC_PR_FGD ? n_fg : n_bg) += 1;
      }
    if (n_fg < kMinModelSamples || n_bg < kMinModelSamples) return std::vector<Segmentation>{};

    cv::Mat bg_model, fg_model;
    // GrabCut's k-means draws from OpenCV's per-thread default RNG; seed it from the prompt so the
    // cut depends only on its inputs, not on what the thread ran before.
    std::uint64_t seed = 0x6A09E667F3BCC909ull;
    for (const Vec2& p : prompt.positive)
      seed = Rng::mix(seed ^ (static_cast<std::uint64_t>(std::llround(p.x() * 16)) << 32) ^
                      static_cast<std::uint64_t>(std::llround(p.y() * 16)));
    cv::theRNG() = cv::RNG(seed);
    try {
      cv::grabCut(bgr, labels, cv::Rect(), bg_model, fg_model, o_.iterations,
                  cv::GC_INIT_WITH_MASK);
    } catch (const cv::Exception& e) {
      return fail(ErrorCode::kInternal, std::string("cv::grabCut: ") + e.what());
    }
    cv::Mat fg = (labels == cv::GC_FGD) | (labels == cv::GC_PR_FGD);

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
