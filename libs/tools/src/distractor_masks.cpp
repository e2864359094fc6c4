#include "mvgsr/tools/distractor_masks.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "mvgsr/core/parallel.h"
#include "mvgsr/core/random.h"
#include "mvgsr/train/multiview.h"

namespace mvgsr::tools {

Result<void> MaskMvOptions::validate() const {
  if (!(near_threshold > 0 && near_threshold <= 1))
    return fail(ErrorCode::kInvalidArgument, "near threshold must be in (0, 1]");
  if (min_votes < 1) return fail(ErrorCode::kInvalidArgument, "min votes must be >= 1");
  if (!(min_alpha >= 0 && min_alpha <= 1))
    return fail(ErrorCode::kInvalidArgument, "min alpha must be in [0, 1]");
  if (!(max_reprojection_error_px > 0) || !std::isfinite(max_reprojection_error_px))
    return fail(ErrorCode::kInvalidArgument, "max reprojection error must be > 0");
  if (!(max_relative_depth_error > 0) || !std::isfinite(max_relative_depth_error))
    return fail(ErrorCode::kInvalidArgument, "max relative depth error must be > 0");
  if (stride < 1) return fail(ErrorCode::kInvalidArgument, "stride must be >= 1");
  if (threads < 0) return fail(ErrorCode::kInvalidArgument, "threads must be >= 0");
  return ok();
}

Result<void> RefineOptions::validate() const {
  if (positive_points < 1) return fail(ErrorCode::kInvalidArgument, "positive points must be >= 1");
  if (negative_points < 0) return fail(ErrorCode::kInvalidArgument, "negative points must be >= 0");
  if (top_k < 1 || top_k > 255) return fail(ErrorCode::kInvalidArgument, "top-k must be in 1..255");
  if (min_votes < 1 || min_votes > top_k)
    return fail(ErrorCode::kInvalidArgument, "refinement min votes must be in 1..top-k");
  if (min_component_px < 1)
    return fail(ErrorCode::kInvalidArgument, "min component size must be >= 1 px");
  if (!(max_growth >= 1) || !std::isfinite(max_growth))
    return fail(ErrorCode::kInvalidArgument, "max growth must be >= 1");
  if (max_roi_expansions < 0)
    return fail(ErrorCode::kInvalidArgument, "max ROI expansions must be >= 0");
  return ok();
}

namespace {

Result<void> check_map(const ImageF& img, int w, int h, int channels, const std::string& what) {
  if (img.width() != w || img.height() != h || img.channels() != channels)
    return fail(ErrorCode::kInconsistent,
                what + " is " + std::to_string(img.width()) + "x" + std::to_string(img.height()) +
                    "x" + std::to_string(img.channels()) + ", expected " + std::to_string(w) + "x" +
                    std::to_string(h) + "x" + std::to_string(channels));
  return ok();
}

Result<void> check_features(const features::FeatureMap& f, int channels, const std::string& what) {
  if (f.width < 1 || f.height < 1 || f.channels < 1 || !(f.stride_x > 0) || !(f.stride_y > 0) ||
      f.data.size() != static_cast<std::size_t>(f.width) * f.height * f.channels)
    return fail(ErrorCode::kInvalidArgument, what + " is empty or malformed");
  if (f.channels != channels)
    return fail(ErrorCode::kInvalidArgument, what + " has " + std::to_string(f.channels) +
                                                 " channels, the reference " +
                                                 std::to_string(channels));
  return ok();
}

/// FeatureMap::sample at (u, v) clamped to the cell-centre domain (nearest extrapolation).
void sample_clamped(const features::FeatureMap& f, double u, double v, float* out) {
  const double u0 = 0.5 * f.stride_x, u1 = (f.width - 0.5) * f.stride_x;
  const double v0 = 0.5 * f.stride_y, v1 = (f.height - 0.5) * f.stride_y;
  const bool inside = f.sample(std::clamp(u, u0, u1), std::clamp(v, v0, v1), out);
  MVGSR_CHECK(inside, "clamped feature sample outside its domain");
}

/// Per (reference, neighbour) matrices of the depth visibility test.
struct PairDepth {
  Mat3 K_r_inv, R_rel;
  Vec3 t_rel;
};

}  // namespace

Result<MaskMvResult> multiview_mask(const MaskReference& ref,
                                    std::span<const MaskNeighbour> neighbours,
                                    const MaskMvOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  MVGSR_TRY_VOID(ref.camera.intrinsics.validate());
  const int w = ref.camera.intrinsics.width, h = ref.camera.intrinsics.height;
  const auto& rr = ref.render;
  MVGSR_TRY_VOID(check_map(rr.normal, w, h, 3, "reference normal map"));
  MVGSR_TRY_VOID(check_map(rr.distance, w, h, 1, "reference distance map"));
  MVGSR_TRY_VOID(check_map(rr.depth, w, h, 1, "reference depth map"));
  MVGSR_TRY_VOID(check_map(rr.alpha, w, h, 1, "reference alpha map"));
  const int channels = ref.features.channels;
  MVGSR_TRY_VOID(check_features(ref.features, channels, "reference feature map"));
  const std::size_t nn = neighbours.size();
  std::vector<ImageF> errors(nn);
  std::vector<PairDepth> pairs(nn);
  const Mat3 K_r_inv = ref.camera.intrinsics.K().inverse();
  for (std::size_t k = 0; k < nn; ++k) {
    const MaskNeighbour& nb = neighbours[k];
    const std::string what = "neighbour " + std::to_string(k);
    MVGSR_TRY_VOID(nb.camera.intrinsics.validate());
    MVGSR_TRY_VOID(check_features(nb.features, channels, what + " feature map"));
    MVGSR_TRY_VOID(check_map(nb.depth, nb.camera.intrinsics.width, nb.camera.intrinsics.height, 1,
                             what + " depth map"));
    if (o.visibility == Visibility::kReprojection) {
      errors[k] = MVGSR_TRY_CTX(
          train::reprojection_error_map(ref.camera, rr.depth, nb.camera, nb.depth, o.threads),
          what);
    }
    pairs[k].K_r_inv = K_r_inv;
    pairs[k].R_rel = nb.camera.cam_from_world.R * ref.camera.cam_from_world.R.transpose();
    pairs[k].t_rel = -pairs[k].R_rel * ref.camera.cam_from_world.t + nb.camera.cam_from_world.t;
  }

  const int s = o.stride;
  const int bw = (w + s - 1) / s, bh = (h + s - 1) / s;
  struct RowCounts {
    std::size_t evaluated = 0, surface = 0, distractor = 0;
    std::size_t inside = 0, visible = 0, flagged = 0;
    double similarity = 0;
  };
  std::vector<RowCounts> rows(static_cast<std::size_t>(bh));
  MaskMvResult out;
  out.mask = ImageU8(w, h, 1);
  out.votes = ImageU8(w, h, 1);
  out.visible = ImageU8(w, h, 1);
  out.surface_mask = ImageU8(w, h, 1);
  parallel_for(bh, o.threads, [&](std::int64_t byi) {
    const int by = static_cast<int>(byi);
    std::vector<float> fr(static_cast<std::size_t>(channels)), fn(fr.size());
    RowCounts& cnt = rows[static_cast<std::size_t>(by)];
    const int y = std::min(by * s + s / 2, h - 1);
    for (int bx = 0; bx < bw; ++bx) {
      const int x = std::min(bx * s + s / 2, w - 1);
      ++cnt.evaluated;
      const float z = rr.depth.at(x, y), d = rr.distance.at(x, y);
      const Vec3 N(rr.normal.at(x, y, 0), rr.normal.at(x, y, 1), rr.normal.at(x, y, 2));
      if (!(rr.alpha.at(x, y) >= o.min_alpha) || !(z > 0) || !std::isfinite(z) || !(d > 0) ||
          !std::isfinite(d) || !N.allFinite() || N.squaredNorm() == 0)
        continue;
      ++cnt.surface;
      const double u = x + 0.5, v = y + 0.5;
      sample_clamped(ref.features, u, v, fr.data());
      int votes = 0, visible = 0;
      for (std::size_t k = 0; k < nn; ++k) {
        const MaskNeighbour& nb = neighbours[k];
        const int nw = nb.camera.intrinsics.width, nh = nb.camera.intrinsics.height;
        const Vec3 q = train::plane_homography(ref.camera, nb.camera, N, d) * Vec3(u, v, 1.0);
        if (!(q.z() > 0)) continue;
        const double un = q.x() / q.z(), vn = q.y() / q.z();
        if (!(un >= 0 && vn >= 0 && un < nw && vn < nh)) continue;
        ++cnt.inside;
        if (o.visibility == Visibility::kReprojection) {
          const float e = errors[k].at(x, y);
          if (!(e >= 0 && e <= o.max_reprojection_error_px)) continue;
        } else {
          const PairDepth& pd = pairs[k];
          const Vec3 p_in_n = pd.R_rel * (z * (pd.K_r_inv * Vec3(u, v, 1.0))) + pd.t_rel;
          const float zn = nb.depth.at(static_cast<int>(un), static_cast<int>(vn));
          if (!(zn > 0) || !(std::abs(p_in_n.z() - zn) <= o.max_relative_depth_error * zn))
            continue;
        }
        ++visible;
        sample_clamped(nb.features, un, vn, fn.data());
        float dot = 0;
        for (int c = 0; c < channels; ++c) dot += fr[static_cast<std::size_t>(c)] * fn[c];
        const double sim = o.absolute_cosine ? std::abs(dot) : dot;
        cnt.similarity += sim;
        if (sim < o.near_threshold) ++votes;
      }
      cnt.visible += static_cast<std::size_t>(visible);
      cnt.flagged += static_cast<std::size_t>(votes);
      const bool distractor = votes >= o.min_votes;
      cnt.distractor += distractor ? 1 : 0;
      for (int yy = by * s; yy < std::min(h, (by + 1) * s); ++yy)
        for (int xx = bx * s; xx < std::min(w, (bx + 1) * s); ++xx) {
          out.votes.at(xx, yy) = static_cast<std::uint8_t>(std::min(votes, 255));
          out.visible.at(xx, yy) = static_cast<std::uint8_t>(std::min(visible, 255));
          out.mask.at(xx, yy) = distractor ? 255 : 0;
          out.surface_mask.at(xx, yy) = 255;
        }
    }
  });
  for (const RowCounts& r : rows) {
    out.evaluated += r.evaluated;
    out.surface += r.surface;
    out.distractor += r.distractor;
    out.inside_pairs += r.inside;
    out.visible_pairs += r.visible;
    out.flagged_pairs += r.flagged;
    out.mean_similarity += r.similarity;
  }
  out.mean_similarity =
      out.visible_pairs ? out.mean_similarity / static_cast<double>(out.visible_pairs) : 0.0;
  return out;
}

Result<RefineResult> refine_mask(const ImageF& photo, const ImageU8& mask_mv,
                                 PromptSegmenter& segmenter, const RefineOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  const int w = photo.width(), h = photo.height();
  if (photo.channels() != 3 || mask_mv.width() != w || mask_mv.height() != h ||
      mask_mv.channels() != 1)
    return fail(ErrorCode::kInvalidArgument,
                "refine: the photo must be RGB and the mask (1 channel) of its size");
  const auto pixels = static_cast<std::size_t>(w) * h;
  cv::Mat mv(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) mv.at<std::uint8_t>(y, x) = mask_mv.at(x, y) ? 255 : 0;
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(mv, labels, stats, centroids, 8, CV_32S);
  RefineResult out;
  out.mask = ImageU8(w, h, 1);
  out.components = static_cast<std::size_t>(std::max(0, n - 1));
  const auto label_at = [&](int x, int y) { return labels.at<int>(y, x); };
  for (int c = 1; c < n; ++c) {
    const int area = stats.at<int>(c, cv::CC_STAT_AREA);
    if (area < o.min_component_px) {
      ++out.dropped;
      continue;
    }
    const int bx = stats.at<int>(c, cv::CC_STAT_LEFT), by = stats.at<int>(c, cv::CC_STAT_TOP);
    const int bwid = stats.at<int>(c, cv::CC_STAT_WIDTH),
              bhgt = stats.at<int>(c, cv::CC_STAT_HEIGHT);
    ImageU8 prior(w, h, 1);
    for (int y = by; y < by + bhgt; ++y)
      for (int x = bx; x < bx + bwid; ++x)
        if (label_at(x, y) == c) prior.at(x, y) = 255;
    // One prompted segmentation of the component inside its box grown by `margin`.
    struct Cut {
      cv::Mat mask;
      std::size_t area = 0;
      bool at_roi_edge = false;  // touches an ROI side that is not an image side
    };
    const auto cut_with_margin = [&](int margin) -> Result<Cut> {
      const int rx0 = std::max(0, bx - margin), ry0 = std::max(0, by - margin);
      const int rx1 = std::min(w, bx + bwid + margin), ry1 = std::min(h, by + bhgt + margin);
      const PixelRect roi{rx0, ry0, rx1 - rx0, ry1 - ry0};
      // Positive points from the 1-px-eroded interior, negative points in the ring around it.
      cv::Mat comp(roi.height, roi.width, CV_8UC1);
      for (int y = 0; y < roi.height; ++y)
        for (int x = 0; x < roi.width; ++x)
          comp.at<std::uint8_t>(y, x) = prior.at(rx0 + x, ry0 + y);
      cv::Mat interior, grown;
      cv::erode(comp, interior, cv::Mat(), cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, 0);
      const int ring = std::max(2, std::max(8, std::max(bwid, bhgt) / 2) / 2);
      cv::dilate(comp, grown,
                 cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * ring + 1, 2 * ring + 1}));
      std::vector<cv::Point> inside, core, outside;
      for (int y = 0; y < roi.height; ++y)
        for (int x = 0; x < roi.width; ++x) {
          if (comp.at<std::uint8_t>(y, x)) inside.emplace_back(x, y);
          if (interior.at<std::uint8_t>(y, x)) core.emplace_back(x, y);
          if (!grown.at<std::uint8_t>(y, x) && !mv.at<std::uint8_t>(ry0 + y, rx0 + x))
            outside.emplace_back(x, y);
        }
      const std::vector<cv::Point>& pos_from = core.empty() ? inside : core;
      // The same points for every margin: one generator per component.
      Rng prng = Rng::for_item(o.seed, static_cast<std::uint64_t>(c));
      const auto draw = [&](const std::vector<cv::Point>& from) {
        const cv::Point p = from[static_cast<std::size_t>(
            prng.uniform_int(0, static_cast<std::int64_t>(from.size()) - 1))];
        return Vec2(rx0 + p.x + 0.5, ry0 + p.y + 0.5);
      };
      std::vector<Vec2> positives, negatives;
      for (int i = 0; i < o.positive_points; ++i) positives.push_back(draw(pos_from));
      for (int i = 0; i < o.negative_points && !outside.empty(); ++i)
        negatives.push_back(draw(outside));

      struct Candidate {
        double score;
        int prompt;
        ImageU8 mask;
      };
      std::vector<Candidate> candidates;
      for (int i = 0; i < o.positive_points; ++i) {
        const SegmentPrompt prompt{.positive = {positives[static_cast<std::size_t>(i)]},
                                   .negative = negatives,
                                   .prior = &prior,
                                   .roi = roi};
        auto segs = MVGSR_TRY(segmenter.segment(photo, prompt));
        if (segs.empty()) continue;
        auto best = std::max_element(segs.begin(), segs.end(), [](const auto& a, const auto& b) {
          return a.score < b.score;
        });
        if (best->mask.width() != w || best->mask.height() != h)
          return fail(ErrorCode::kInternal,
                      segmenter.name() + ": a candidate mask does not have the image size");
        candidates.push_back({best->score, i, std::move(best->mask)});
      }
      std::stable_sort(candidates.begin(), candidates.end(),
                       [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
      if (candidates.size() > static_cast<std::size_t>(o.top_k))
        candidates.resize(static_cast<std::size_t>(o.top_k));
      std::vector<std::uint8_t> votes(pixels, 0);
      for (const Candidate& cand : candidates) {
        const auto m = cand.mask.data();
        for (std::size_t i = 0; i < pixels; ++i) votes[i] += m[i] ? 1 : 0;
      }
      Cut cut;
      cut.mask = cv::Mat(h, w, CV_8UC1);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          cut.mask.at<std::uint8_t>(y, x) =
              votes[static_cast<std::size_t>(y) * w + x] >= o.min_votes ? 255 : 0;
      // Keep the parts that overlap the Mask_mv component.
      cv::Mat parts;
      const int n_parts = cv::connectedComponents(cut.mask, parts, 8, CV_32S);
      std::vector<std::uint8_t> keep(static_cast<std::size_t>(n_parts), 0);
      for (const cv::Point& p : inside)
        keep[static_cast<std::size_t>(parts.at<int>(ry0 + p.y, rx0 + p.x))] = 1;
      keep[0] = 0;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const bool on = keep[static_cast<std::size_t>(parts.at<int>(y, x))] != 0;
          cut.mask.at<std::uint8_t>(y, x) = on ? 255 : 0;
          cut.area += on ? 1 : 0;
          const bool edge = (x == rx0 && rx0 > 0) || (x == rx1 - 1 && rx1 < w) ||
                            (y == ry0 && ry0 > 0) || (y == ry1 - 1 && ry1 < h);
          cut.at_roi_edge = cut.at_roi_edge || (on && edge);
        }
      return cut;
    };
    // A cut that reaches the ROI's border was truncated by it (the Mask_mv seed is often a small
    // part of the distractor): redo it with the margin doubled, up to max_roi_expansions times.
    int margin = std::max(8, std::max(bwid, bhgt) / 2);
    Cut cut = MVGSR_TRY(cut_with_margin(margin));
    for (int e = 0; e < o.max_roi_expansions && cut.at_roi_edge; ++e) {
      out.expanded += e == 0 ? 1 : 0;
      margin *= 2;
      cut = MVGSR_TRY(cut_with_margin(margin));
    }
    const cv::Mat& refined = cut.mask;
    const std::size_t refined_area = cut.area;
    const bool accept =
        refined_area > 0 && static_cast<double>(refined_area) <= o.max_growth * area;
    if (accept) {
      ++out.refined;
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          if (refined.at<std::uint8_t>(y, x)) out.mask.at(x, y) = 255;
    } else {
      ++out.kept;
      for (int y = by; y < by + bhgt; ++y)
        for (int x = bx; x < bx + bwid; ++x)
          if (prior.at(x, y)) out.mask.at(x, y) = 255;
    }
  }
  return out;
}

namespace {

/// Largest per-channel |photo − render| at (x, y) of two RGB images.
float max_residual(const ImageF& photo, const ImageF& render, int x, int y) {
  float r = 0;
  for (int c = 0; c < 3; ++c) r = std::max(r, std::abs(photo.at(x, y, c) - render.at(x, y, c)));
  return r;
}

/// 255 where the largest per-channel |photo − render| exceeds `threshold` (CV_8UC1).
cv::Mat residual_above(const ImageF& photo, const ImageF& render, double threshold) {
  cv::Mat flag(photo.height(), photo.width(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < photo.height(); ++y)
    for (int x = 0; x < photo.width(); ++x)
      if (max_residual(photo, render, x, y) > threshold) flag.at<std::uint8_t>(y, x) = 255;
  return flag;
}

/// Whether `photo` departs from the lowered-degree `render` at (x, y) only as view-dependent
/// colour does, while the full-degree `full` render explains it (ResidualMaskOptions::
/// view_dependent_exempt): darker in every channel, or brighter by a near-grey offset.
bool view_dependent_only(const ImageF& photo, const ImageF& render, const ImageF& full, int x,
                         int y, double threshold, bool darker) {
  constexpr float kDarker = 0.02f, kGreySpread = 0.1f;
  if (max_residual(photo, full, x, y) > threshold) return false;
  float lo = 1e9f, hi = -1e9f;
  for (int c = 0; c < 3; ++c) {
    const float d = photo.at(x, y, c) - render.at(x, y, c);
    lo = std::min(lo, d);
    hi = std::max(hi, d);
  }
  return (darker && hi < -kDarker) || (lo > 0 && hi - lo < kGreySpread);
}

/// kInvalidArgument unless both are RGB images of one size.
Result<void> check_rgb_pair(const ImageF& photo, const ImageF& render, const std::string& what) {
  if (photo.channels() != 3 || render.channels() != 3 || render.width() != photo.width() ||
      render.height() != photo.height())
    return fail(ErrorCode::kInvalidArgument,
                what + ": the photo and the render must be RGB images of one size");
  return ok();
}

/// `flag` (CV_8UC1, 0/255) opened with `kernel` (empty: no opening), then only its 8-connected
/// components of at least `min_px` pixels, as a mask.
ImageU8 large_components(cv::Mat flag, const cv::Mat& kernel, double min_px) {
  if (!kernel.empty()) cv::morphologyEx(flag, flag, cv::MORPH_OPEN, kernel);
  cv::Mat labels, stats, centroids;
  cv::connectedComponentsWithStats(flag, labels, stats, centroids, 8, CV_32S);
  ImageU8 out(flag.cols, flag.rows, 1);
  for (int y = 0; y < flag.rows; ++y)
    for (int x = 0; x < flag.cols; ++x) {
      const int c = labels.at<int>(y, x);
      if (c > 0 && stats.at<int>(c, cv::CC_STAT_AREA) >= min_px) out.at(x, y) = 255;
    }
  return out;
}

}  // namespace

Result<void> EmptySpaceOptions::validate() const {
  if (!(max_alpha > 0 && max_alpha <= 1))
    return fail(ErrorCode::kInvalidArgument, "empty space: max alpha must be in (0, 1]");
  if (!(min_residual > 0 && min_residual < 1))
    return fail(ErrorCode::kInvalidArgument, "empty space: min residual must be in (0, 1)");
  if (min_component_px < 1)
    return fail(ErrorCode::kInvalidArgument, "empty space: min component must be >= 1 px");
  return ok();
}

Result<ImageU8> empty_space_mask(const ImageF& photo, const ImageF& render_rgb,
                                 const ImageF& render_alpha, const EmptySpaceOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  MVGSR_TRY_VOID(check_rgb_pair(photo, render_rgb, "empty space"));
  const int w = photo.width(), h = photo.height();
  if (render_alpha.width() != w || render_alpha.height() != h || render_alpha.channels() != 1)
    return fail(ErrorCode::kInvalidArgument,
                "empty space: the render's alpha must be one channel of the photo's size");
  if (!o.enabled) return ImageU8(w, h, 1);
  cv::Mat flag = residual_above(photo, render_rgb, o.min_residual);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (render_alpha.at(x, y) >= o.max_alpha) flag.at<std::uint8_t>(y, x) = 0;
  return large_components(flag, cv::Mat::ones(3, 3, CV_8UC1), o.min_component_px);
}

Result<void> RenderVetoOptions::validate() const {
  if (!(max_explained > 0 && max_explained < 1))
    return fail(ErrorCode::kInvalidArgument, "render veto: max explained must be in (0, 1)");
  if (close_px < 1 || close_px % 2 == 0)
    return fail(ErrorCode::kInvalidArgument, "render veto: the closing must be odd and >= 1 px");
  if (min_views < 1)
    return fail(ErrorCode::kInvalidArgument, "render veto: min views must be >= 1");
  if (!(support_weight > 0 && support_weight < 1))
    return fail(ErrorCode::kInvalidArgument, "render veto: the support weight must be in (0, 1)");
  return ok();
}

Result<GaussianSet> multiview_supported(splat::Rasterizer& rasterizer, const GaussianSet& model,
                                        std::span<const Camera> cameras, const RenderVetoOptions& o,
                                        int threads) {
  MVGSR_TRY_VOID(o.validate());
  if (o.min_views <= 1) return model;
  splat::ForwardOutput scratch;
  const auto counts =
      MVGSR_TRY(splat::count_contributing_views(rasterizer, model, cameras, {.threads = threads},
                                                static_cast<float>(o.support_weight), scratch));
  const auto min_views = static_cast<std::uint32_t>(o.min_views);
  std::vector<std::size_t> kept;
  for (std::size_t i = 0; i < model.size(); ++i)
    if (counts[i] >= min_views) kept.push_back(i);
  return gather_gaussians(model, kept);
}

Result<ImageU8> render_veto_mask(const ImageF& photo, const ImageF& render_rgb,
                                 const RenderVetoOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  MVGSR_TRY_VOID(check_rgb_pair(photo, render_rgb, "render veto"));
  const int w = photo.width(), h = photo.height();
  if (!o.enabled) return ImageU8(w, h, 1, 255);
  cv::Mat unexplained = residual_above(photo, render_rgb, o.max_explained);
  if (o.close_px > 1)
    cv::morphologyEx(unexplained, unexplained, cv::MORPH_CLOSE,
                     cv::getStructuringElement(cv::MORPH_ELLIPSE, {o.close_px, o.close_px}));
  ImageU8 out(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) out.at(x, y) = unexplained.at<std::uint8_t>(y, x);
  return out;
}

Result<void> ResidualMaskOptions::validate() const {
  if (!(min_residual > 0 && min_residual < 1))
    return fail(ErrorCode::kInvalidArgument, "residual mask: min residual must be in (0, 1)");
  if (open_px < 1 || open_px % 2 == 0)
    return fail(ErrorCode::kInvalidArgument, "residual mask: the opening must be odd and >= 1 px");
  if (!(min_area >= 0 && min_area < 1))
    return fail(ErrorCode::kInvalidArgument, "residual mask: min area must be in [0, 1)");
  if (sh_degree < 0 || sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument, "residual mask: the SH degree must be 0..3");
  if (agreement_views < 0)
    return fail(ErrorCode::kInvalidArgument, "residual mask: agreement views must be >= 0");
  if (!(agreement_max_difference > 0 && agreement_max_difference < 1))
    return fail(ErrorCode::kInvalidArgument,
                "residual mask: the agreement's max difference must be in (0, 1)");
  return ok();
}

Result<ImageU8> photo_agreement(const Camera& camera, const ImageF& photo, const ImageF& depth,
                                std::span<const PhotoNeighbour> neighbours, double max_difference,
                                int threads) {
  if (!(max_difference > 0 && max_difference < 1))
    return fail(ErrorCode::kInvalidArgument,
                "photo agreement: the max difference must be in (0, 1)");
  MVGSR_TRY_VOID(camera.intrinsics.validate());
  const int w = camera.intrinsics.width, h = camera.intrinsics.height;
  MVGSR_TRY_VOID(check_map(photo, w, h, 3, "photo agreement: reference photo"));
  MVGSR_TRY_VOID(check_map(depth, w, h, 1, "photo agreement: reference depth"));
  struct Pair {
    Mat3 KR;  // K_n R_rel K_r^-1: a pixel ray of the reference into the neighbour's pixels
    Vec3 Kt;  // K_n t_rel
  };
  std::vector<Pair> pairs;
  pairs.reserve(neighbours.size());
  const Mat3 K_r_inv = camera.intrinsics.K().inverse();
  for (std::size_t k = 0; k < neighbours.size(); ++k) {
    const PhotoNeighbour& nb = neighbours[k];
    MVGSR_TRY_VOID(nb.camera.intrinsics.validate());
    MVGSR_TRY_VOID(check_map(nb.photo, nb.camera.intrinsics.width, nb.camera.intrinsics.height, 3,
                             "photo agreement: neighbour " + std::to_string(k) + " photo"));
    const Mat3 R_rel = nb.camera.cam_from_world.R * camera.cam_from_world.R.transpose();
    const Vec3 t_rel = nb.camera.cam_from_world.t - R_rel * camera.cam_from_world.t;
    const Mat3 K_n = nb.camera.intrinsics.K();
    pairs.push_back({K_n * R_rel * K_r_inv, K_n * t_rel});
  }
  const auto limit = static_cast<float>(max_difference);
  ImageU8 out(w, h, 1);
  parallel_for(h, threads, [&](std::int64_t yi) {
    const int y = static_cast<int>(yi);
    for (int x = 0; x < w; ++x) {
      const float z = depth.at(x, y);
      if (!(z > 0) || !std::isfinite(z)) continue;
      const Vec3 pixel(x + 0.5, y + 0.5, 1.0);
      int agree = 0;
      for (std::size_t k = 0; k < neighbours.size(); ++k) {
        const ImageF& np = neighbours[k].photo;
        const Vec3 q = pairs[k].KR * (z * pixel) + pairs[k].Kt;
        if (!(q.z() > 0)) continue;
        const double un = q.x() / q.z(), vn = q.y() / q.z();
        if (!(un >= 0 && vn >= 0 && un < np.width() && vn < np.height())) continue;
        const int cx = static_cast<int>(un), cy = static_cast<int>(vn);
        float best = 1e9f;
        for (int yy = std::max(cy - 1, 0); yy <= std::min(cy + 1, np.height() - 1); ++yy)
          for (int xx = std::max(cx - 1, 0); xx <= std::min(cx + 1, np.width() - 1); ++xx) {
            float d = 0;
            for (int c = 0; c < 3; ++c)
              d = std::max(d, std::abs(photo.at(x, y, c) - np.at(xx, yy, c)));
            best = std::min(best, d);
          }
        if (best <= limit) ++agree;
      }
      out.at(x, y) = static_cast<std::uint8_t>(std::min(agree, 255));
    }
  });
  return out;
}

Result<ImageU8> residual_mask(const ImageF& photo, const ImageF& supported_rgb,
                              const ResidualMaskOptions& o, const ImageF* full_rgb,
                              const ImageU8* agreement) {
  MVGSR_TRY_VOID(o.validate());
  MVGSR_TRY_VOID(check_rgb_pair(photo, supported_rgb, "residual mask"));
  if (full_rgb) MVGSR_TRY_VOID(check_rgb_pair(photo, *full_rgb, "residual mask (full-SH render)"));
  const int w = photo.width(), h = photo.height();
  if (agreement &&
      (agreement->width() != w || agreement->height() != h || agreement->channels() != 1))
    return fail(ErrorCode::kInvalidArgument,
                "residual mask: the photo-agreement map must be 1 channel of the photo's size");
  if (!o.enabled) return ImageU8(w, h, 1);
  cv::Mat flag = residual_above(photo, supported_rgb, o.min_residual);
  if (agreement && o.agreement_views > 0)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if (agreement->at(x, y) >= o.agreement_views) flag.at<std::uint8_t>(y, x) = 0;
  if (full_rgb && o.view_dependent_exempt)
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        if (flag.at<std::uint8_t>(y, x) &&
            view_dependent_only(photo, supported_rgb, *full_rgb, x, y, o.min_residual,
                                o.view_dependent_darker))
          flag.at<std::uint8_t>(y, x) = 0;
  const cv::Mat kernel = o.open_px > 1
                             ? cv::getStructuringElement(cv::MORPH_ELLIPSE, {o.open_px, o.open_px})
                             : cv::Mat();
  return large_components(flag, kernel,
                          o.min_area * static_cast<double>(w) * static_cast<double>(h));
}

ImageU8 dilate_mask(ImageU8 mask, int radius_px) {
  MVGSR_CHECK(mask.channels() == 1 && radius_px >= 0, "dilate_mask: bad input");
  if (radius_px == 0 || mask.empty()) return mask;
  cv::Mat m(mask.height(), mask.width(), CV_8UC1, mask.data().data());
  const int d = 2 * radius_px + 1;
  cv::dilate(m, m, cv::getStructuringElement(cv::MORPH_ELLIPSE, {d, d}));
  return mask;
}

std::size_t fill_holes(ImageU8& mask, double max_area) {
  MVGSR_CHECK(mask.channels() == 1 && max_area >= 0 && max_area <= 1, "fill_holes: bad input");
  const int w = mask.width(), h = mask.height();
  if (max_area <= 0 || w == 0 || h == 0) return 0;
  cv::Mat unset(h, w, CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (!mask.at(x, y)) unset.at<std::uint8_t>(y, x) = 255;
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(unset, labels, stats, centroids, 4, CV_32S);
  std::vector<std::uint8_t> fill(static_cast<std::size_t>(n), 0);
  const double max_px = max_area * static_cast<double>(w) * static_cast<double>(h);
  for (int i = 1; i < n; ++i) {
    const int x0 = stats.at<int>(i, cv::CC_STAT_LEFT), y0 = stats.at<int>(i, cv::CC_STAT_TOP);
    const int x1 = x0 + stats.at<int>(i, cv::CC_STAT_WIDTH),
              y1 = y0 + stats.at<int>(i, cv::CC_STAT_HEIGHT);
    const bool touches_border = x0 == 0 || y0 == 0 || x1 == w || y1 == h;
    fill[static_cast<std::size_t>(i)] =
        !touches_border && stats.at<int>(i, cv::CC_STAT_AREA) <= max_px;
  }
  std::size_t filled = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (fill[static_cast<std::size_t>(labels.at<int>(y, x))]) {
        mask.at(x, y) = 255;
        ++filled;
      }
  return filled;
}

namespace {
/// `into` ∪ `part` (same size).
void add_mask(ImageU8& into, const ImageU8& part) {
  MVGSR_CHECK(into.width() == part.width() && into.height() == part.height() &&
                  into.channels() == 1 && part.channels() == 1,
              "add_mask: masks of different sizes");
  const auto s = part.data();
  auto d = into.data();
  for (std::size_t p = 0; p < d.size(); ++p) d[p] = s[p] ? 255 : d[p];
}
}  // namespace

Result<ComposedMask> compose_mask_sam(const ImageF& photo, const MaskParts& parts,
                                      PromptSegmenter& segmenter, const ComposeOptions& options) {
  ComposedMask out;
  out.sam = parts.mv;
  if (options.refine) {
    auto r = MVGSR_TRY(refine_mask(photo, parts.mv, segmenter, options.refine_options));
    out.components = r.components;
    out.refined = r.refined;
    out.sam = std::move(r.mask);
    // What the veto protects: the seeds of the cuts.
    ImageU8 seeds = parts.mv;
    if (options.refine_residual) {
      ImageU8 residual = parts.res;
      add_mask(residual, parts.empty);
      auto rr = MVGSR_TRY(refine_mask(photo, residual, segmenter, options.refine_options));
      out.components += rr.components;
      out.refined += rr.refined;
      add_mask(out.sam, rr.mask);
      add_mask(seeds, residual);
    }
    if (parts.veto_keep) {
      out.vetoed = out.sam;
      out.vetoed_pixels = apply_render_veto(out.sam, seeds, *parts.veto_keep);
      const auto after = out.sam.data();
      auto d = out.vetoed.data();
      for (std::size_t p = 0; p < d.size(); ++p) d[p] = d[p] && !after[p] ? 255 : 0;
    }
  }
  add_mask(out.sam, parts.empty);
  add_mask(out.sam, parts.res);
  return out;
}

std::size_t apply_render_veto(ImageU8& mask, const ImageU8& mask_mv, const ImageU8& keep) {
  MVGSR_CHECK(mask.width() == keep.width() && mask.height() == keep.height() &&
                  mask_mv.width() == keep.width() && mask_mv.height() == keep.height() &&
                  mask.channels() == 1 && keep.channels() == 1 && mask_mv.channels() == 1,
              "apply_render_veto: masks of different sizes");
  const auto k = keep.data(), mv = mask_mv.data();
  auto d = mask.data();
  std::size_t cleared = 0;
  for (std::size_t p = 0; p < d.size(); ++p)
    if (d[p] && !k[p] && !mv[p]) {
      d[p] = 0;
      ++cleared;
    }
  return cleared;
}

std::optional<double> MaskScore::precision() const {
  if (predicted == 0) return std::nullopt;
  return static_cast<double>(intersection) / static_cast<double>(predicted);
}
std::optional<double> MaskScore::recall() const {
  if (truth == 0) return std::nullopt;
  return static_cast<double>(intersection) / static_cast<double>(truth);
}
std::optional<double> MaskScore::iou() const {
  if (union_size == 0) return std::nullopt;
  return static_cast<double>(intersection) / static_cast<double>(union_size);
}
MaskScore& MaskScore::operator+=(const MaskScore& o) {
  predicted += o.predicted;
  truth += o.truth;
  intersection += o.intersection;
  union_size += o.union_size;
  missed_far += o.missed_far;
  largest_miss = std::max(largest_miss, o.largest_miss);
  return *this;
}

MaskScore score_mask(const ImageU8& predicted, const ImageU8& truth) {
  MVGSR_CHECK(predicted.width() == truth.width() && predicted.height() == truth.height() &&
                  predicted.channels() == 1 && truth.channels() == 1,
              "score_mask: masks of different sizes");
  MaskScore s;
  const auto p = predicted.data(), t = truth.data();
  for (std::size_t i = 0; i < p.size(); ++i) {
    const bool a = p[i] != 0, b = t[i] != 0;
    s.predicted += a;
    s.truth += b;
    s.intersection += a && b;
    s.union_size += a || b;
  }
  if (s.intersection == s.truth) return s;  // nothing missed
  const int w = truth.width(), h = truth.height();
  cv::Mat missed(h, w, CV_8U), not_predicted(h, w, CV_8U);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      missed.at<std::uint8_t>(y, x) = truth.at(x, y) != 0 && predicted.at(x, y) == 0;
      not_predicted.at<std::uint8_t>(y, x) = predicted.at(x, y) == 0;
    }
  // Distance of every pixel to the nearest predicted one (none predicted: all far).
  cv::Mat distance;
  if (s.predicted > 0)
    cv::distanceTransform(not_predicted, distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      s.missed_far += missed.at<std::uint8_t>(y, x) &&
                      (s.predicted == 0 || distance.at<float>(y, x) > MaskScore::kMissRimPx);
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(missed, labels, stats, centroids, 8, CV_32S);
  for (int c = 1; c < n; ++c)
    s.largest_miss =
        std::max(s.largest_miss, static_cast<std::size_t>(stats.at<int>(c, cv::CC_STAT_AREA)));
  return s;
}

namespace {

/// Pixels of `mask` with a 4-neighbour outside it, grown to `width` px.
cv::Mat outline(const ImageU8& mask, int width) {
  const int w = mask.width(), h = mask.height();
  cv::Mat edge(h, w, CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (!mask.at(x, y)) continue;
      const bool e = (x > 0 && !mask.at(x - 1, y)) || (x + 1 < w && !mask.at(x + 1, y)) ||
                     (y > 0 && !mask.at(x, y - 1)) || (y + 1 < h && !mask.at(x, y + 1));
      if (e) edge.at<std::uint8_t>(y, x) = 255;
    }
  if (width > 1) cv::dilate(edge, edge, cv::Mat(), cv::Point(-1, -1), width - 1);
  return edge;
}

}  // namespace

ImageF mask_overlay(const ImageF& photo, const ImageU8& mask_mv, const ImageU8& mask_sam,
                    const ImageU8& vetoed) {
  ImageF out = photo;
  if (!vetoed.empty()) {
    MVGSR_CHECK(vetoed.width() == photo.width() && vetoed.height() == photo.height() &&
                    vetoed.channels() == 1,
                "mask_overlay: the vetoed mask's size differs from the photo");
    static constexpr float kCyan[3] = {0.f, 0.9f, 1.f};
    for (int y = 0; y < out.height(); ++y)
      for (int x = 0; x < out.width(); ++x)
        if (vetoed.at(x, y))
          for (int c = 0; c < 3; ++c) out.at(x, y, c) = 0.4f * out.at(x, y, c) + 0.6f * kCyan[c];
  }
  const int width = 1 + std::min(photo.width(), photo.height()) / 400;
  const cv::Mat mv = outline(mask_mv, width), sam = outline(mask_sam, width);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      const float* colour = nullptr;
      static constexpr float kYellow[3] = {1.f, 0.9f, 0.f}, kMagenta[3] = {1.f, 0.f, 1.f};
      if (mv.at<std::uint8_t>(y, x)) colour = kYellow;
      if (sam.at<std::uint8_t>(y, x)) colour = kMagenta;
      if (colour)
        for (int c = 0; c < 3; ++c) out.at(x, y, c) = colour[c];
    }
  return out;
}

}  // namespace mvgsr::tools
