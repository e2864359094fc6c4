// mvgsr-mask: the Mask_mv vote on an analytic textured-plane scene (a pasted square is found, a
// pixel flagged by one neighbour is not, pixels hidden in a neighbour do not vote), the GrabCut
// refinement on a blurry prior, and the stage end to end on a robustified sample scene.
#include <doctest/doctest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <tuple>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/random.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/tools/distractor_masks.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/mask_tool.h"
#include "mvgsr/tools/robustify.h"
#include "mvgsr/tools/train_tool.h"
#include "mvgsr/train/multiview.h"
#include "test_util.h"

using namespace mvgsr;
namespace fs = std::filesystem;

namespace {

const tools::ToolContext kQuiet{.tool = "test", .progress_style = ProgressOptions::Style::kSilent};

/// A weight-free stand-in for libs/features in these tests: per 2×2 cell, the mean colour embedded
/// by Gaussian kernels around the 8 corners of the RGB cube (σ = 0.35), L2-normalised. Similar
/// colours give cosines near 1, colours from different corners near 0.
class ColourExtractor final : public features::FeatureExtractor {
 public:
  [[nodiscard]] std::string name() const override { return "test-colour"; }
  Result<features::FeatureMap> extract(const ImageF& rgb) override {
    constexpr int kCell = 2;
    features::FeatureMap f;
    f.width = rgb.width() / kCell;
    f.height = rgb.height() / kCell;
    f.channels = 8;
    f.stride_x = f.stride_y = kCell;
    f.data.assign(static_cast<std::size_t>(f.width) * f.height * f.channels, 0.f);
    for (int cy = 0; cy < f.height; ++cy)
      for (int cx = 0; cx < f.width; ++cx) {
        float mean[3] = {0, 0, 0};
        for (int y = cy * kCell; y < (cy + 1) * kCell; ++y)
          for (int x = cx * kCell; x < (cx + 1) * kCell; ++x)
            for (int c = 0; c < 3; ++c) mean[c] += rgb.at(x, y, c) / (kCell * kCell);
        float* out = f.data.data() + (static_cast<std::size_t>(cy) * f.width + cx) * 8;
        double norm = 0;
        for (int k = 0; k < 8; ++k) {
          double d2 = 0;
          for (int c = 0; c < 3; ++c) {
            const double corner = (k >> c) & 1;
            d2 += (mean[c] - corner) * (mean[c] - corner);
          }
          out[k] = static_cast<float>(std::exp(-d2 / (0.35 * 0.35)));
          norm += out[k] * out[k];
        }
        for (int k = 0; k < 8; ++k) out[k] = static_cast<float>(out[k] / std::sqrt(norm));
      }
    return f;
  }
};

/// Texture of the plane z = 0 (reds, magentas and blues; never green).
Eigen::Vector3f plane_texture(double X, double Y) {
  return {static_cast<float>(0.75 + 0.2 * std::sin(6 * X)),
          static_cast<float>(0.25 + 0.15 * std::sin(5 * Y)),
          static_cast<float>(0.6 + 0.3 * std::cos(4 * X + 3 * Y))};
}
const Eigen::Vector3f kGreen(0.1f, 0.9f, 0.1f);

/// An analytic "render" of the textured plane z = 0: what the rasterizer gives for a perfectly
/// flat, opaque model (N = camera-space normal facing the camera, D = plane distance, planar
/// depth, alpha 1), and the plane point of every pixel.
struct PlaneView {
  Camera camera;
  splat::ForwardOutput render;
  std::vector<Vec3> points;  ///< world point per pixel
};

PlaneView render_plane(const Vec3& eye) {
  constexpr int kW = 80, kH = 60;
  PlaneView v;
  v.camera = {{kW, kH, 70, 70, kW / 2.0, kH / 2.0}, look_at(eye, Vec3(0, 0, 0), Vec3(0, 1, 0))};
  auto& r = v.render;
  r.rgb = ImageF(kW, kH, 3);
  r.alpha = ImageF(kW, kH, 1, 1.f);
  r.normal = ImageF(kW, kH, 3);
  r.distance = ImageF(kW, kH, 1);
  r.depth = ImageF(kW, kH, 1);
  v.points.resize(static_cast<std::size_t>(kW) * kH);
  const Vec3 c = v.camera.center_in_world();
  Vec3 n = v.camera.cam_from_world.R * Vec3(0, 0, 1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const Vec3 dir = v.camera.ray_in_world(x + 0.5, y + 0.5);  // camera z = 1
      const double t = -c.z() / dir.z();
      const Vec3 X = c + t * dir;
      const Vec3 p_cam = v.camera.cam_from_world * X;
      const Vec3 nc = n.dot(p_cam) < 0 ? n : Vec3(-n);
      for (int k = 0; k < 3; ++k) r.normal.at(x, y, k) = static_cast<float>(nc[k]);
      r.distance.at(x, y) = static_cast<float>(-nc.dot(p_cam));
      r.depth.at(x, y) = static_cast<float>(p_cam.z());
      const auto col = plane_texture(X.x(), X.y());
      for (int k = 0; k < 3; ++k) r.rgb.at(x, y, k) = col[k];
      v.points[static_cast<std::size_t>(y) * kW + x] = X;
    }
  return v;
}

void paint(ImageF& img, int x0, int y0, int x1, int y1, const Eigen::Vector3f& colour) {
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      for (int c = 0; c < 3; ++c) img.at(x, y, c) = colour[c];
}

ImageU8 box_mask(int w, int h, int x0, int y0, int x1, int y1) {
  ImageU8 m(w, h, 1);
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) m.at(x, y) = 255;
  return m;
}

/// Fills the pixels of `where` (all pixels when null) with (r, g, b) + uniform noise of `amp` on
/// every channel (`sign` −1 subtracts it from red and green, as an object painted over a
/// background).
void paint_noisy(ImageF& img, Rng& rng, const ImageU8* where, float r, float g, float b, double amp,
                 float sign = 1.f) {
  for (int y = 0; y < img.height(); ++y)
    for (int x = 0; x < img.width(); ++x) {
      if (where && !where->at(x, y)) continue;
      const float n = static_cast<float>(amp * rng.uniform());
      img.at(x, y, 0) = r + sign * n, img.at(x, y, 1) = g + sign * n, img.at(x, y, 2) = b + n;
    }
}

/// A 128×96 noisy green background with a 60×50 distractor box (30, 20)–(90, 70) of colour
/// (r, g, b) and noise `amp` painted over it: the refinement tests' photo and its GT mask.
struct BoxPhoto {
  static constexpr int kW = 128, kH = 96;
  ImageF img{kW, kH, 3};
  ImageU8 gt = box_mask(kW, kH, 30, 20, 90, 70);
  BoxPhoto(std::uint64_t seed, float r, float g, float b, double amp) {
    Rng rng(seed);
    paint_noisy(img, rng, nullptr, 0.2f, 0.5f, 0.3f, 0.1);
    paint_noisy(img, rng, &gt, r, g, b, amp, -1.f);
  }
};

/// A reference view above the plane and four neighbours around it.
struct PlaneScene {
  PlaneView ref;
  std::vector<PlaneView> nbs;
  ImageF photo;  ///< the reference "photo" (with whatever the test pastes)
  PlaneScene() : ref(render_plane({0, 0, 2})) {
    for (const Vec3& eye :
         {Vec3(0.45, 0, 2), Vec3(-0.45, 0, 2), Vec3(0, 0.45, 2), Vec3(0, -0.45, 2)})
      nbs.push_back(render_plane(eye));
    photo = ref.render.rgb;
  }
  /// Pixels of neighbour k whose plane point lies in the world box [x0, x1] × [y0, y1].
  template <typename Fn>
  void for_world_box(std::size_t k, double x0, double y0, double x1, double y1, Fn&& fn) {
    PlaneView& v = nbs[k];
    for (int y = 0; y < v.camera.intrinsics.height; ++y)
      for (int x = 0; x < v.camera.intrinsics.width; ++x) {
        const Vec3& X = v.points[static_cast<std::size_t>(y) * v.camera.intrinsics.width + x];
        if (X.x() >= x0 && X.x() <= x1 && X.y() >= y0 && X.y() <= y1) fn(v, x, y);
      }
  }
  tools::MaskMvResult run(const tools::MaskMvOptions& o = {}) {
    ColourExtractor ex;
    const auto f_ref = ex.extract(photo).value();
    std::vector<features::FeatureMap> f_nb;
    for (const auto& v : nbs) f_nb.push_back(ex.extract(v.render.rgb).value());
    std::vector<tools::MaskNeighbour> list;
    for (std::size_t k = 0; k < nbs.size(); ++k)
      list.push_back({nbs[k].camera, f_nb[k], nbs[k].render.depth});
    auto r = tools::multiview_mask({ref.camera, f_ref, ref.render}, list, o);
    REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
    return std::move(*r);
  }
  /// World box seen by reference pixels [x0, x1) × [y0, y1).
  void world_box_of(int x0, int y0, int x1, int y1, double box[4]) const {
    box[0] = box[1] = 1e9;
    box[2] = box[3] = -1e9;
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) {
        const Vec3& X = ref.points[static_cast<std::size_t>(y) * 80 + x];
        box[0] = std::min(box[0], X.x()), box[1] = std::min(box[1], X.y());
        box[2] = std::max(box[2], X.x()), box[3] = std::max(box[3], X.y());
      }
  }
};

std::size_t count_in(const ImageU8& m, int x0, int y0, int x1, int y1, int value = -1) {
  std::size_t n = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x) n += value < 0 ? (m.at(x, y) != 0) : (m.at(x, y) == value);
  return n;
}

}  // namespace

TEST_CASE("tools/mask: the plane homography of a rendered pixel lands where its depth projects") {
  const PlaneScene s;
  const auto& r = s.ref.render;
  for (const auto& nb : s.nbs)
    for (const auto& [x, y] :
         std::initializer_list<std::pair<int, int>>{{3, 4}, {40, 30}, {75, 55}}) {
      const Vec3 N(r.normal.at(x, y, 0), r.normal.at(x, y, 1), r.normal.at(x, y, 2));
      const Vec3 q = train::plane_homography(s.ref.camera, nb.camera, N, r.distance.at(x, y)) *
                     Vec3(x + 0.5, y + 0.5, 1);
      const Vec3 p = nb.camera.project(s.ref.points[static_cast<std::size_t>(y) * 80 + x]);
      CHECK(q.x() / q.z() == doctest::Approx(p.x()).epsilon(1e-6));
      CHECK(q.y() / q.z() == doctest::Approx(p.y()).epsilon(1e-6));
    }
  // The public reprojection check: a consistent plane reprojects with ~0 error everywhere visible.
  const auto e =
      train::reprojection_error_map(s.ref.camera, r.depth, s.nbs[0].camera, s.nbs[0].render.depth)
          .value();
  std::size_t valid = 0;
  float worst = 0;
  for (const float v : e.data())
    if (v >= 0) ++valid, worst = std::max(worst, v);
  CHECK(valid > e.pixel_count() / 2);
  CHECK(worst < 1e-3f);
}

TEST_CASE("tools/mask: Mask_mv covers a square pasted into the reference photo") {
  PlaneScene s;
  paint(s.photo, 44, 22, 60, 38, kGreen);
  const auto gt = box_mask(80, 60, 44, 22, 60, 38);
  const auto r = s.run();
  const auto score = tools::score_mask(r.mask, gt);
  MESSAGE("Mask_mv: " << score.predicted << " px, IoU " << score.iou().value_or(0) << ", precision "
                      << score.precision().value_or(0) << ", recall " << score.recall().value_or(0)
                      << "; surface " << r.surface << " / " << r.evaluated);
  CHECK(r.surface == r.evaluated);
  CHECK(score.iou().value_or(0) > 0.7);
  CHECK(score.precision().value_or(0) > 0.9);
  // The square is visible in all four neighbours near the centre, so each flags it there.
  CHECK(r.visible.at(52, 30) == 4);
  CHECK(r.votes.at(52, 30) == 4);
  CHECK(r.votes.at(10, 10) == 0);

  // A stride grid gives nearly the same mask at a quarter of the evaluations.
  const auto strided = s.run({.stride = 2});
  CHECK(strided.evaluated == r.evaluated / 4);
  CHECK(tools::score_mask(strided.mask, gt).iou().value_or(0) > 0.7);
  // Without the paper's two-neighbour rule nothing changes here; with five required it can never
  // fire (only four neighbours).
  CHECK(tools::score_mask(s.run({.min_votes = 5}).mask, gt).predicted == 0);
}

TEST_CASE("tools/mask: the score counts far misses and the largest missed region") {
  // Truth: a 20x20 square (covered but for a 1-px rim) and a separate 6x5 block nothing covers.
  ImageU8 truth(64, 48, 1, 0), predicted(64, 48, 1, 0);
  for (int y = 4; y < 24; ++y)
    for (int x = 4; x < 24; ++x) {
      truth.at(x, y) = 255;
      if (x > 4 && y > 4 && x < 23 && y < 23) predicted.at(x, y) = 255;
    }
  for (int y = 30; y < 35; ++y)
    for (int x = 50; x < 56; ++x) truth.at(x, y) = 255;
  const auto s = tools::score_mask(predicted, truth);
  CHECK(s.truth == 400 + 30);
  CHECK(s.truth - s.intersection == 76 + 30);  // the rim (20·4 − 4) and the block
  CHECK(s.missed_far == 30);                   // the rim lies 1 px from the mask
  CHECK(s.largest_miss == 76);                 // the rim is one 8-connected ring
  // Nothing predicted: every missed pixel is far; the pooled sum adds counts, keeps the largest.
  const auto none = tools::score_mask(ImageU8(64, 48, 1, 0), truth);
  CHECK(none.missed_far == 430);
  CHECK(none.largest_miss == 400);
  auto pooled = s;
  pooled += none;
  CHECK(pooled.missed_far == 460);
  CHECK(pooled.largest_miss == 400);
  // A perfect mask misses nothing.
  const auto exact = tools::score_mask(truth, truth);
  CHECK((exact.missed_far == 0 && exact.largest_miss == 0));
}

TEST_CASE("tools/mask: precision/recall/IoU and the miss figures match a numpy/scipy reference") {
  // Random blob masks (truth, and a prediction that shifts, grows and speckles it); the
  // reference computes every figure of score_mask independently: numpy counts,
  // scipy.ndimage's exact Euclidean distance transform for the far misses and its 8-connected
  // labelling for the largest missed region.
  if (!test::have_command("/usr/bin/python3") ||
      test::run_command("/usr/bin/python3 -c 'import numpy, scipy.ndimage, cv2' 2>/dev/null") !=
          0) {
    MESSAGE("skipped: /usr/bin/python3 with numpy, scipy and cv2 not available");
    return;
  }
  test::ScratchDir dir("mask_score_ref");
  Rng rng(Rng::mix(41));
  const int w = 96, h = 72;
  std::vector<tools::MaskScore> ours;
  std::string list;
  for (int k = 0; k < 4; ++k) {
    ImageU8 truth(w, h, 1, 0), pred(w, h, 1, 0);
    for (int b = 0; b < 5; ++b) {
      const double cx = rng.uniform() * w, cy = rng.uniform() * h, r = 3 + rng.uniform() * 12;
      const double dx = (rng.uniform() - 0.5) * 8, dy = (rng.uniform() - 0.5) * 8;
      const double grow = (rng.uniform() - 0.3) * 4;
      const bool found = rng.uniform() < 0.7 || k == 3;  // some blobs go unpredicted
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          if (std::hypot(x - cx, y - cy) < r) truth.at(x, y) = 255;
          if (found && std::hypot(x - cx - dx, y - cy - dy) < r + grow) pred.at(x, y) = 255;
        }
    }
    for (int n = 0; n < 40; ++n)
      pred.at(static_cast<int>(rng.uniform() * w), static_cast<int>(rng.uniform() * h)) = 255;
    if (k == 2) pred = ImageU8(w, h, 1, 0);  // nothing predicted
    const fs::path tp = dir / ("truth" + std::to_string(k) + ".png"),
                   pp = dir / ("pred" + std::to_string(k) + ".png");
    REQUIRE(write_mask(tp, truth));
    REQUIRE(write_mask(pp, pred));
    list += " " + pp.string() + " " + tp.string();
    ours.push_back(tools::score_mask(pred, truth));
  }
  const fs::path script = dir / "ref.py", out = dir / "ref.txt";
  REQUIRE(write_file_atomic(script, std::string_view(R"PY(
import sys, numpy as np, cv2, scipy.ndimage as nd
a = sys.argv[1:]
for pp, tp in zip(a[0::2], a[1::2]):
    P = cv2.imread(pp, cv2.IMREAD_UNCHANGED) > 127
    G = cv2.imread(tp, cv2.IMREAD_UNCHANGED) > 127
    inter, union = int((P & G).sum()), int((P | G).sum())
    miss = G & ~P
    if P.any():
        dist = nd.distance_transform_edt(~P)
        far = int((miss & (dist > 3.0)).sum())
    else:
        far = int(miss.sum())
    lab, n = nd.label(miss, structure=np.ones((3, 3)))
    largest = int(np.bincount(lab.ravel())[1:].max()) if n else 0
    print(int(P.sum()), int(G.sum()), inter, union, far, largest)
)PY")));
  REQUIRE(test::run_command("/usr/bin/python3 " + script.string() + list + " > " + out.string()) ==
          0);
  std::istringstream ref(read_file_text(out).value());
  for (const auto& s : ours) {
    std::size_t p = 0, g = 0, i = 0, u = 0, far = 0, largest = 0;
    ref >> p >> g >> i >> u >> far >> largest;
    REQUIRE(ref);
    CHECK(s.predicted == p);
    CHECK(s.truth == g);
    CHECK(s.intersection == i);
    CHECK(s.union_size == u);
    CHECK(s.missed_far == far);
    CHECK(s.largest_miss == largest);
    if (p > 0) CHECK(*s.precision() == doctest::Approx(double(i) / double(p)).epsilon(1e-15));
    CHECK_EQ(s.precision().has_value(), p > 0);
    CHECK(*s.recall() == doctest::Approx(double(i) / double(g)).epsilon(1e-15));
    CHECK(*s.iou() == doctest::Approx(double(i) / double(u)).epsilon(1e-15));
  }
  CHECK(ours[2].predicted == 0);
  CHECK(ours[3].missed_far > 0);
}

TEST_CASE("tools/mask: a pixel flagged by only one neighbour is not a distractor") {
  PlaneScene s;
  // Neighbour 0's render shows something green on the plane area seen by reference pixels
  // [30, 46) x [8, 22); the reference photo itself is clean there.
  double box[4];
  s.world_box_of(30, 8, 46, 22, box);
  s.for_world_box(0, box[0], box[1], box[2], box[3], [](PlaneView& v, int x, int y) {
    for (int c = 0; c < 3; ++c) v.render.rgb.at(x, y, c) = kGreen[c];
  });
  const auto r = s.run();
  const std::size_t inner = 12 * 10;  // [32, 44) x [10, 20): away from the feature blur
  CHECK(count_in(r.votes, 32, 10, 44, 20, 1) == inner);
  CHECK(count_in(r.mask, 30, 8, 46, 22) == 0);
  // With one vote enough (not the paper's rule) the same pixels would be distractors.
  CHECK(count_in(s.run({.min_votes = 1}).mask, 32, 10, 44, 20) == inner);
}

TEST_CASE("tools/mask: pixels hidden in a neighbour do not vote there") {
  PlaneScene s;
  // An occluder in front of the plane in neighbours 1 and 2 (half the depth, green), over the
  // plane area of reference pixels [30, 46) x [36, 50). Without the visibility test both would
  // flag those pixels, which would make them distractors.
  double box[4];
  s.world_box_of(30, 36, 46, 50, box);
  for (const std::size_t k : {std::size_t{1}, std::size_t{2}})
    s.for_world_box(k, box[0], box[1], box[2], box[3], [](PlaneView& v, int x, int y) {
      v.render.depth.at(x, y) *= 0.5f;
      for (int c = 0; c < 3; ++c) v.render.rgb.at(x, y, c) = kGreen[c];
    });
  for (const auto vis : {tools::Visibility::kReprojection, tools::Visibility::kDepth}) {
    CAPTURE(static_cast<int>(vis));
    const auto r = s.run({.visibility = vis});
    CHECK(count_in(r.mask, 32, 38, 44, 48) == 0);
    CHECK(count_in(r.votes, 32, 38, 44, 48, 0) == 12 * 10);
    // At the occluder's rim the depth test (nearest depth pixel) may accept pixels whose
    // feature samples are blurred with the occluder's; the reprojection test's bilinear depth
    // taps reject them.
    if (vis == tools::Visibility::kReprojection) CHECK(count_in(r.mask, 30, 36, 46, 50) == 0);
    CHECK(r.visible.at(38, 43) == 2);  // neighbours 1 and 2 do not see the plane there
    CHECK(r.visible.at(60, 10) == 4);
  }
  // A visibility test that accepts everything lets the occluder vote twice.
  const auto blind = s.run({.max_reprojection_error_px = 1e9});
  CHECK(count_in(blind.mask, 32, 38, 44, 48) == 12 * 10);
}

TEST_CASE("tools/mask: GrabCut refinement snaps a blurry prior to the object's boundary") {
  constexpr int kW = 96, kH = 72;
  Rng rng(3);
  ImageF img(kW, kH, 3);
  paint_noisy(img, rng, nullptr, 0.3f, 0.45f, 0.6f, 0.1);
  // The object: an orange rectangle with a notch.
  ImageU8 gt = box_mask(kW, kH, 30, 20, 66, 52);
  for (int y = 20; y < 32; ++y)
    for (int x = 44; x < 52; ++x) gt.at(x, y) = 0;
  paint_noisy(img, rng, &gt, 0.9f, 0.55f, 0.1f, 0.08, -1.f);
  // A blurry, shifted prior: the blurred mask thresholded low, moved by (3, -2) px.
  cv::Mat m(kH, kW, CV_32F), blurred;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) m.at<float>(y, x) = gt.at(x, y) ? 1.f : 0.f;
  cv::GaussianBlur(m, blurred, cv::Size(0, 0), 4.0);
  ImageU8 prior(kW, kH, 1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const int sx = x - 3, sy = y + 2;
      if (sx >= 0 && sy < kH && blurred.at<float>(sy, sx) > 0.3f) prior.at(x, y) = 255;
    }
  const double prior_iou = tools::score_mask(prior, gt).iou().value();
  auto seg = tools::make_grabcut_segmenter().value();
  const auto r = tools::refine_mask(img, prior, *seg, {.seed = 1});
  REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
  const double refined_iou = tools::score_mask(r->mask, gt).iou().value();
  MESSAGE("IoU prior " << prior_iou << " -> refined " << refined_iou << " (" << r->components
                       << " components, " << r->refined << " refined)");
  CHECK(r->components == 1);
  CHECK(r->refined == 1);
  CHECK(refined_iou > prior_iou + 0.1);
  CHECK(refined_iou > 0.9);
  // Deterministic: GrabCut's k-means is seeded from the prompt, not OpenCV's running thread RNG.
  CHECK(tools::refine_mask(img, prior, *seg, {.seed = 1}).value().mask == r->mask);

  // Specks below min_component_px are dropped; an empty mask stays empty.
  ImageU8 speck(kW, kH, 1);
  speck.at(5, 5) = 255;
  const auto d = tools::refine_mask(img, speck, *seg).value();
  CHECK(d.dropped == 1);
  CHECK(tools::score_mask(d.mask, d.mask).predicted == 0);
  CHECK(tools::refine_mask(img, ImageU8(kW, kH, 1), *seg).value().components == 0);
  // Bad options are refused.
  CHECK_FALSE(tools::refine_mask(img, prior, *seg, {.top_k = 2, .min_votes = 3}));
  CHECK_FALSE(tools::make_segmenter("nope"));
  CHECK(tools::make_segmenter("sam").error().code() == ErrorCode::kUnsupported);
}

TEST_CASE("tools/mask: GrabCut cuts a large region at a reduced size (max_pixels)") {
  constexpr int kW = 256, kH = 192;
  Rng rng(7);
  ImageF img(kW, kH, 3);
  paint_noisy(img, rng, nullptr, 0.25f, 0.5f, 0.55f, 0.1);
  // The object: a disc of radius 40 joined to a 70×24 bar; Mask_mv saw its eroded inside.
  ImageU8 gt(kW, kH, 1), prior(kW, kH, 1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) {
      const double r = std::hypot(x + 0.5 - 110, y + 0.5 - 96);
      const bool bar = x >= 110 && x < 180 && y >= 84 && y < 108;
      if (r < 40 || bar) gt.at(x, y) = 255;
      if (r < 30 || (x >= 110 && x < 171 && y >= 89 && y < 103)) prior.at(x, y) = 255;
    }
  paint_noisy(img, rng, &gt, 0.9f, 0.6f, 0.15f, 0.08, -1.f);
  const auto refine = [&](int max_pixels) {
    tools::GrabCutOptions go;
    go.max_pixels = max_pixels;
    auto s = tools::make_grabcut_segmenter(go).value();
    auto r = tools::refine_mask(img, prior, *s, {.seed = 1});
    REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
    CHECK(r->refined == 1);
    return std::move(r->mask);
  };
  // The component's region is 181 × 150 px (an odd width: the last column of blocks is clipped):
  // 12,000 cuts it at 1/2, 4,000 at 1/3.
  const ImageU8 full = refine(0), half = refine(12000), third = refine(4000);
  // A reduced cut lands where the full one does. Blocks that straddle the object's edge may go
  // either way, up to half a block per side, but on both sides alike: the box's midpoint stays
  // (a half-block shift in the expansion would move it by f / 2 px).
  const auto midpoint = [](const ImageU8& m) {
    int x0 = m.width(), x1 = -1, y0 = m.height(), y1 = -1;
    for (int y = 0; y < m.height(); ++y)
      for (int x = 0; x < m.width(); ++x)
        if (m.at(x, y))
          x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    return std::pair{0.5 * (x0 + x1), 0.5 * (y0 + y1)};
  };
  const auto [fx, fy] = midpoint(full);
  for (const ImageU8* m : {&half, &third}) {
    const auto [cx, cy] = midpoint(*m);
    MESSAGE("box midpoint shift " << cx - fx << ", " << cy - fy << " px");
    CHECK(std::abs(cx - fx) <= 0.5);
    CHECK(std::abs(cy - fy) <= 0.5);
  }
  const double iou_full = tools::score_mask(full, gt).iou().value();
  const double iou_half = tools::score_mask(half, gt).iou().value();
  const double iou_third = tools::score_mask(third, gt).iou().value();
  MESSAGE("IoU against the object: full " << iou_full << ", 1/2 " << iou_half << ", 1/3 "
                                          << iou_third << "; 1/2 against full "
                                          << tools::score_mask(half, full).iou().value());
  CHECK(iou_full > 0.95);
  CHECK(iou_half > 0.93);
  CHECK(iou_third > 0.9);
  CHECK(tools::score_mask(half, full).iou().value() > 0.93);
  CHECK_FALSE(half == full);  // the reduced cut did run
  CHECK_FALSE(tools::make_grabcut_segmenter({.max_pixels = -1}));
  CHECK_FALSE(tools::make_grabcut_segmenter({.max_pixels = 63}));  // no room for the mixtures
}

namespace {

/// The sample scene at 64x48, robustified at rate 1.0, with a briefly trained coarse model (once
/// per test process).
const fs::path& robust_run() {
  static const test::ScratchDir scratch("mask_sample-" + std::to_string(::getpid()));
  static const fs::path dir = [] {
    tools::ImportOptions io;
    io.input = test::source_dir() / "data" / "sample";
    io.run_dir = scratch.path() / "clean";
    io.downscale = 4;
    REQUIRE(tools::run_import(io, kQuiet));
    const fs::path d = scratch.path() / "run";
    REQUIRE(tools::run_robustify(
        {.input_run = io.run_dir, .output_run = d, .rate = 1.0, .seed = 1, .threads = 2}, kQuiet));
    tools::TrainToolOptions to;
    to.run_dir = d;
    to.stage = "coarse";
    to.masks = tools::TrainMasks::kNone;
    to.train.iterations = 300;
    to.train.densify_from = 30;
    to.train.densify_every = 30;
    to.train.densify_until = 300;
    to.train.opacity_reset_every = 1000000;
    to.train.normal_from_iteration = 150;
    to.train.sh_increase_every = 60;
    to.train.threads = 2;
    to.snapshot_every = 0;
    to.checkpoint_every = 0;
    const auto t = tools::run_train(to, kQuiet);
    REQUIRE_MESSAGE(t, (t ? "" : t.error().what()));
    return d;
  }();
  return dir;
}

std::string bin(const char* tool) {
  return (test::bin_dir() / tool).string();
}

}  // namespace

TEST_CASE("tools/mask: a small seed grows to its whole distractor (box margin, ROI expansion)") {
  // A 60×50 magenta distractor; Mask_mv found only a 40×34 patch of it.
  const BoxPhoto photo(5, 0.85f, 0.15f, 0.8f, 0.08);
  const ImageF& img = photo.img;
  const ImageU8& gt = photo.gt;
  const ImageU8 seed = box_mask(BoxPhoto::kW, BoxPhoto::kH, 40, 28, 80, 62);
  const auto iou_with = [&](double box_margin, int expansions) {
    tools::GrabCutOptions go;
    go.box_margin = box_margin;
    auto s = tools::make_grabcut_segmenter(go).value();
    tools::RefineOptions ro;
    ro.seed = 1;
    ro.max_roi_expansions = expansions;
    ro.max_growth = 40;
    return tools::score_mask(tools::refine_mask(img, seed, *s, ro).value().mask, gt).iou().value();
  };
  const double narrow = iou_with(0.05, 0), wide = iou_with(1.0, 0), grown = iou_with(1.0, 3);
  MESSAGE("IoU: box margin 0.05 " << narrow << ", 1.0 " << wide << ", + ROI expansions " << grown);
  CHECK(narrow < 0.6);  // the GrabCut box (seed box + 5 %) cannot hold the distractor
  CHECK(grown > 0.9);
  CHECK(grown >= wide);
}

TEST_CASE("tools/mask: a cut of Mask_res completes the distractor it covers in part") {
  // A uniform 60×50 distractor: Mask_res covers its left 40 % (the part other views contradict),
  // Mask_mv only a 6×6 speck in the rest. Cut from Mask_mv alone, the speck's prompts cover
  // nothing beyond it and Mask_sam is little more than Mask_res; with Mask_res cut too, its cut
  // follows the colour over the whole distractor (MaskToolOptions::refine_residual).
  constexpr int kW = BoxPhoto::kW, kH = BoxPhoto::kH;
  const BoxPhoto photo(7, 0.55f, 0.55f, 0.12f, 0.04);
  const ImageF& img = photo.img;
  const ImageU8& gt = photo.gt;
  const ImageU8 res = box_mask(kW, kH, 30, 20, 54, 70);
  const ImageU8 mv = box_mask(kW, kH, 70, 40, 76, 46);
  const ImageU8 empty(kW, kH, 1, 0);
  auto seg = tools::make_grabcut_segmenter().value();
  const auto compose = [&](bool refine_residual, const ImageU8* keep) {
    tools::ComposeOptions co{.refine_residual = refine_residual};
    co.refine_options.seed = 3;
    return tools::compose_mask_sam(img, {mv, res, empty, keep}, *seg, co).value();
  };
  const auto alone = compose(false, nullptr), seeded = compose(true, nullptr);
  const double iou_alone = tools::score_mask(alone.sam, gt).iou().value();
  const double iou_seeded = tools::score_mask(seeded.sam, gt).iou().value();
  MESSAGE("IoU: Mask_mv cut " << iou_alone << ", Mask_res cut too " << iou_seeded);
  // Both contain Mask_res (it is added after the cut either way).
  for (const auto* m : {&alone, &seeded})
    CHECK(tools::score_mask(m->sam, res).intersection == tools::score_mask(res, res).truth);
  CHECK(iou_alone < 0.5);
  CHECK(iou_seeded > 0.9);
  CHECK(seeded.components == 2);  // Mask_res's box and the speck
  // The veto protects both seeds: a keep-set of nothing removes only the growth beyond them.
  const ImageU8 none(kW, kH, 1, 0);
  const auto vetoed = compose(true, &none);
  CHECK(vetoed.vetoed_pixels > 0);
  CHECK(tools::score_mask(vetoed.sam, gt).iou().value() ==
        doctest::Approx(tools::score_mask(res, gt).iou().value()).epsilon(0.02));
  // No cut: the plain union.
  tools::ComposeOptions plain{.refine = false};
  const auto u = tools::compose_mask_sam(img, {mv, res, empty, nullptr}, *seg, plain).value();
  const auto area = [](const ImageU8& m) { return tools::score_mask(m, m).truth; };
  CHECK(area(u.sam) == area(res) + area(mv));
}

TEST_CASE("tools/mask: Mask_empty flags photo content where the model renders empty space") {
  constexpr int kW = 64, kH = 48;
  ImageF photo(kW, kH, 3), render(kW, kH, 3), alpha(kW, kH, 1);
  // The model: a surface on the left half (alpha 1, rendered as the photo shows it), empty space
  // on the right (alpha 0, black background).
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW / 2; ++x) {
      alpha.at(x, y) = 1.f;
      for (int c = 0; c < 3; ++c) photo.at(x, y, c) = render.at(x, y, c) = 0.5f;
    }
  // A distractor over empty space, one over the surface (Mask_mv's job, not this one's), and a
  // 2×2 speck of noise over empty space.
  for (int y = 10; y < 30; ++y)
    for (int x = 40; x < 56; ++x) photo.at(x, y, 0) = 0.9f;
  for (int y = 10; y < 20; ++y)
    for (int x = 5; x < 15; ++x) photo.at(x, y, 1) = 0.95f;
  for (int y = 40; y < 42; ++y)
    for (int x = 60; x < 62; ++x) photo.at(x, y, 2) = 1.f;
  const ImageU8 m = tools::empty_space_mask(photo, render, alpha).value();
  const tools::MaskScore s = tools::score_mask(m, box_mask(kW, kH, 40, 10, 56, 30));
  CHECK(s.iou().value() == doctest::Approx(1.0));
  CHECK(m.at(10, 15) == 0);
  CHECK(m.at(60, 40) == 0);
  // A faint difference is not content; disabled gives an empty mask; bad input is refused.
  tools::EmptySpaceOptions strict;
  strict.min_residual = 0.95;
  CHECK(tools::score_mask(tools::empty_space_mask(photo, render, alpha, strict).value(), m)
            .predicted == 0);
  strict.enabled = false;
  strict.min_residual = 0.15;
  CHECK(tools::score_mask(tools::empty_space_mask(photo, render, alpha, strict).value(), m)
            .predicted == 0);
  CHECK_FALSE(tools::empty_space_mask(photo, render, ImageF(kW, kH, 3)));
  CHECK_FALSE(tools::empty_space_mask(photo, render, alpha, {.min_residual = 0}));
}

TEST_CASE("tools/mask: the render veto removes growth the coarse render explains") {
  constexpr int kW = 64, kH = 48;
  ImageF photo(kW, kH, 3), render(kW, kH, 3);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      for (int c = 0; c < 3; ++c) photo.at(x, y, c) = render.at(x, y, c) = 0.8f;  // a white table
  // A distractor the render does not explain, with a one-pixel line of table colour across it
  // inside it (the closing fills it) and a faint render error (explained).
  for (int y = 10; y < 30; ++y)
    for (int x = 10; x < 30; ++x) photo.at(x, y, 1) = x == 20 && y > 11 && y < 28 ? 0.8f : 0.2f;
  for (int y = 35; y < 45; ++y)
    for (int x = 40; x < 60; ++x) photo.at(x, y, 0) = 0.83f;
  const ImageU8 keep = tools::render_veto_mask(photo, render).value();
  CHECK(tools::score_mask(keep, box_mask(kW, kH, 10, 10, 30, 30)).iou().value() ==
        doctest::Approx(1.0));
  // A cut that leaked from the distractor into the table keeps only the distractor, and the
  // Mask_mv seed (here a pixel the render explains) stays whatever the veto says.
  ImageU8 sam = box_mask(kW, kH, 5, 5, 50, 40), mv = box_mask(kW, kH, 44, 36, 46, 38);
  const std::size_t cleared = tools::apply_render_veto(sam, mv, keep);
  CHECK(cleared == 45u * 35u - 20u * 20u - 2u * 2u);
  CHECK(tools::score_mask(sam, box_mask(kW, kH, 10, 10, 30, 30)).intersection == 400u);
  CHECK(sam.at(45, 37) == 255);
  CHECK(sam.at(7, 7) == 0);
  // The overlay tints what the veto removed cyan; without that mask the pixel is the photo's.
  ImageU8 vetoed(kW, kH, 1);
  vetoed.at(7, 7) = 255;
  const ImageF overlay = tools::mask_overlay(photo, mv, sam, vetoed);
  CHECK(overlay.at(7, 7, 0) == doctest::Approx(0.32f));
  CHECK(overlay.at(7, 7, 2) == doctest::Approx(0.92f));
  CHECK(tools::mask_overlay(photo, mv, sam).at(7, 7, 0) == photo.at(7, 7, 0));
  // Disabled keeps everything; bad options and sizes are refused.
  tools::RenderVetoOptions off;
  off.enabled = false;
  CHECK(tools::score_mask(tools::render_veto_mask(photo, render, off).value(),
                          box_mask(kW, kH, 0, 0, kW, kH))
            .iou()
            .value() == doctest::Approx(1.0));
  CHECK_FALSE(tools::render_veto_mask(photo, render, {.max_explained = 0}));
  CHECK_FALSE(tools::render_veto_mask(photo, render, {.close_px = 4}));
  CHECK_FALSE(tools::render_veto_mask(photo, ImageF(kW, kH + 1, 3)));
}

TEST_CASE("tools/mask: Mask_res keeps large strong residual regions only") {
  constexpr int kW = 80, kH = 60;  // 4800 px: the default min area (2 %) is 96 px
  ImageF photo(kW, kH, 3), render(kW, kH, 3);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      for (int c = 0; c < 3; ++c) photo.at(x, y, c) = render.at(x, y, c) = 0.05f;  // dark
  const auto paint = [&](int x0, int y0, int x1, int y1, float v) {
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) photo.at(x, y, 2) = v;
  };
  paint(10, 10, 26, 26, 0.9f);  // a baked-in distractor the supported render does not show
  paint(40, 10, 48, 18, 0.9f);  // strong but 64 px: below the min area
  paint(50, 30, 51, 60, 0.9f);  // a one-pixel line (misaligned edge): the opening removes it
  paint(10, 40, 30, 55, 0.2f);  // large but weak (0.15 < 0.2)
  const ImageU8 res = tools::residual_mask(photo, render).value();
  // Only the distractor is kept; the opening rounds its corners.
  const auto score = tools::score_mask(res, box_mask(kW, kH, 10, 10, 26, 26));
  CHECK(score.precision().value() == doctest::Approx(1.0));
  CHECK(score.recall().value() > 0.9);
  CHECK(res.at(41, 12) == 0);
  CHECK(tools::residual_mask(photo, render, {.open_px = 1, .min_area = 0}).value().at(41, 12) ==
        255);
  CHECK(tools::residual_mask(photo, render, {.min_residual = 0.1}).value().at(20, 47) == 255);
  CHECK(tools::residual_mask(photo, render, {.open_px = 1, .min_area = 0}).value().at(50, 45) ==
        255);
  tools::ResidualMaskOptions off;
  off.enabled = false;
  const ImageU8 none = tools::residual_mask(photo, render, off).value();
  CHECK(std::all_of(none.data().begin(), none.data().end(), [](auto v) { return v == 0; }));
  CHECK_FALSE(tools::residual_mask(photo, render, {.min_residual = 1}));
  CHECK_FALSE(tools::residual_mask(photo, render, {.open_px = 2}));
  CHECK_FALSE(tools::residual_mask(photo, render, {.min_area = 1}));
  CHECK_FALSE(tools::residual_mask(photo, ImageF(kW + 1, kH, 3)));
}

TEST_CASE("tools/mask: Mask_res exempts what only view-dependent colour explains") {
  // The photo against a degree-0 render and the same Gaussians at full SH. Four 16x16 regions
  // that the degree-0 render does not explain: (a) a Gaussian its higher bands hide in this view
  // (degree 0 bright, full SH as dark as the photo); (b) a grey highlight the full SH renders;
  // (c) a distractor painted on through the higher bands (magenta in the photo and the full
  // render, dark at degree 0); (e) bright at degree 0 and in the full render, dark in the photo.
  // Only (c) and (e) are distractor-like: the full render shows (c) and does not explain (e).
  constexpr int kW = 80, kH = 60;
  ImageF photo(kW, kH, 3), dc(kW, kH, 3), full(kW, kH, 3);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      for (int c = 0; c < 3; ++c) photo.at(x, y, c) = dc.at(x, y, c) = full.at(x, y, c) = 0.05f;
  const auto fill = [&](ImageF& img, int x0, int y0, std::array<float, 3> rgb) {
    for (int y = y0; y < y0 + 16; ++y)
      for (int x = x0; x < x0 + 16; ++x)
        for (int c = 0; c < 3; ++c) img.at(x, y, c) = rgb[static_cast<std::size_t>(c)];
  };
  fill(dc, 4, 4, {0.5f, 0.5f, 0.9f});      // (a)
  fill(photo, 30, 4, {0.9f, 0.9f, 0.9f});  // (b)
  fill(dc, 30, 4, {0.6f, 0.6f, 0.62f});
  fill(full, 30, 4, {0.85f, 0.85f, 0.86f});
  fill(photo, 4, 36, {0.9f, 0.1f, 0.9f});  // (c)
  fill(full, 4, 36, {0.9f, 0.1f, 0.9f});
  fill(dc, 56, 36, {0.5f, 0.5f, 0.9f});  // (e)
  fill(full, 56, 36, {0.5f, 0.5f, 0.9f});
  const tools::ResidualMaskOptions o{.open_px = 1, .min_area = 0};
  const ImageU8 with = tools::residual_mask(photo, dc, o, &full).value();
  const ImageU8 without = tools::residual_mask(photo, dc, o).value();
  tools::ResidualMaskOptions no_exempt = o;
  no_exempt.view_dependent_exempt = false;
  const ImageU8 off = tools::residual_mask(photo, dc, no_exempt, &full).value();
  for (const auto& [x, y, flagged] : {std::tuple{10, 10, false}, std::tuple{36, 10, false},
                                      std::tuple{10, 42, true}, std::tuple{62, 42, true}}) {
    CAPTURE(x);
    CAPTURE(y);
    CHECK((with.at(x, y) == 255) == flagged);
    CHECK(without.at(x, y) == 255);
    CHECK(off.at(x, y) == 255);
  }
  const auto set = [](const ImageU8& m) {
    return std::count(m.data().begin(), m.data().end(), std::uint8_t{255});
  };
  CHECK(set(with) == 2 * 256);
  CHECK(set(without) == 4 * 256);
  // Without the darker half only the grey highlight (b) is spared.
  tools::ResidualMaskOptions no_darker = o;
  no_darker.view_dependent_darker = false;
  const ImageU8 highlight_only = tools::residual_mask(photo, dc, no_darker, &full).value();
  CHECK(highlight_only.at(10, 10) == 255);
  CHECK(highlight_only.at(36, 10) == 0);
  CHECK(set(highlight_only) == 3 * 256);
  const ImageF small(kW - 1, kH, 3);
  CHECK_FALSE(tools::residual_mask(photo, dc, o, &small));
}

TEST_CASE("tools/mask: photo agreement counts the neighbours whose photo shows the same colour") {
  // The reference photo of the textured plane with a green square pasted in; the neighbours'
  // photos are the clean plane, and the depth is the plane's.
  PlaneScene s;
  paint(s.photo, 44, 22, 60, 38, kGreen);
  std::vector<tools::PhotoNeighbour> nbs;
  for (const auto& v : s.nbs) nbs.push_back({v.camera, v.render.rgb});
  const auto run = [&](const ImageF& depth, std::span<const tools::PhotoNeighbour> list) {
    auto r = tools::photo_agreement(s.ref.camera, s.photo, depth, list, 0.1, 2);
    REQUIRE_MESSAGE(r, (r ? "" : r.error().what()));
    return std::move(*r);
  };
  const ImageU8 a = run(s.ref.render.depth, nbs);
  CHECK(a.at(30, 30) == 4);  // static texture, inside every neighbour
  CHECK(a.at(52, 30) == 0);  // the square: no neighbour shows green there
  CHECK(count_in(a, 44, 22, 60, 38, 0) == 16 * 16);
  // A neighbour whose own photo has the square at the same plane point agrees there (and only
  // it): the count is of photos, so one other view's coincidence is one vote.
  ImageF nb0 = s.nbs[0].render.rgb;
  double box[4];
  s.world_box_of(44, 22, 60, 38, box);
  s.for_world_box(0, box[0], box[1], box[2], box[3],
                  [&](PlaneView&, int x, int y) { paint(nb0, x, y, x + 1, y + 1, kGreen); });
  std::vector<tools::PhotoNeighbour> with_copy{{s.nbs[0].camera, nb0}};
  for (std::size_t k = 1; k < s.nbs.size(); ++k) with_copy.push_back(nbs[k]);
  CHECK(run(s.ref.render.depth, with_copy).at(52, 30) == 1);
  // Pixels without depth, or whose point falls behind or outside every neighbour, count 0.
  ImageF no_depth = s.ref.render.depth;
  no_depth.at(30, 30) = 0;
  no_depth.at(31, 30) = std::numeric_limits<float>::quiet_NaN();
  const ImageU8 b = run(no_depth, nbs);
  CHECK(b.at(30, 30) == 0);
  CHECK(b.at(31, 30) == 0);
  CHECK(b.at(32, 30) == 4);
  const ImageU8 alone = run(s.ref.render.depth, {});  // no neighbours: nothing agrees
  CHECK(std::all_of(alone.data().begin(), alone.data().end(), [](auto v) { return v == 0; }));
  // Bad input.
  CHECK_FALSE(tools::photo_agreement(s.ref.camera, s.photo, s.ref.render.depth, nbs, 0));
  CHECK_FALSE(tools::photo_agreement(s.ref.camera, s.photo, s.ref.render.depth, nbs, 1));
  const ImageF small(79, 60, 3);
  CHECK_FALSE(tools::photo_agreement(s.ref.camera, small, s.ref.render.depth, nbs, 0.1));
  const std::vector<tools::PhotoNeighbour> bad{{s.nbs[0].camera, small}};
  CHECK_FALSE(tools::photo_agreement(s.ref.camera, s.photo, s.ref.render.depth, bad, 0.1));
}

TEST_CASE("tools/mask: Mask_res exempts residuals that the neighbours' photos agree with") {
  // The coarse model got region A wrong (dark where the plane is textured: a model error that
  // every photo contradicts) and does not show the green square (a distractor, in this photo
  // only). Both are strong residuals; the photo agreement exempts A only.
  PlaneScene s;
  paint(s.photo, 44, 22, 60, 38, kGreen);
  ImageF render = s.ref.render.rgb;
  paint(render, 14, 20, 30, 36, {0.02f, 0.02f, 0.02f});
  std::vector<tools::PhotoNeighbour> nbs;
  for (const auto& v : s.nbs) nbs.push_back({v.camera, v.render.rgb});
  const ImageU8 agree =
      tools::photo_agreement(s.ref.camera, s.photo, s.ref.render.depth, nbs, 0.1).value();
  const tools::ResidualMaskOptions o{.open_px = 1, .min_area = 0, .agreement_views = 2};
  const ImageU8 with = tools::residual_mask(s.photo, render, o, nullptr, &agree).value();
  const ImageU8 without = tools::residual_mask(s.photo, render, o).value();
  CHECK(count_in(without, 14, 20, 30, 36) == 16 * 16);
  CHECK(count_in(without, 44, 22, 60, 38) == 16 * 16);
  CHECK(count_in(with, 14, 20, 30, 36) == 0);
  CHECK(count_in(with, 44, 22, 60, 38) == 16 * 16);
  // More agreeing views than there are neighbours: no exemption; 0: off.
  tools::ResidualMaskOptions five = o, off = o;
  five.agreement_views = 5;
  off.agreement_views = 0;
  CHECK(tools::residual_mask(s.photo, render, five, nullptr, &agree).value() == without);
  CHECK(tools::residual_mask(s.photo, render, off, nullptr, &agree).value() == without);
  const ImageU8 wrong(79, 60, 1);
  CHECK_FALSE(tools::residual_mask(s.photo, render, o, nullptr, &wrong));
  tools::ResidualMaskOptions bad = o;
  bad.agreement_views = -1;
  CHECK_FALSE(bad.validate());
  bad = o;
  bad.agreement_max_difference = 0;
  CHECK_FALSE(bad.validate());
}

TEST_CASE("tools/mask: dilate_mask grows a mask by a disk") {
  ImageU8 m(21, 21, 1);
  m.at(10, 10) = 255;
  CHECK(tools::dilate_mask(m, 0) == m);
  const ImageU8 d = tools::dilate_mask(m, 3);
  std::size_t n = 0;
  for (const auto v : d.data()) n += v != 0;
  CHECK(n >= 29);  // the 7 px elliptic kernel: a disk of radius 3 (29 px) up to its discretisation
  CHECK(n <= 37);
  CHECK(d.at(13, 10) == 255);
  CHECK(d.at(10, 7) == 255);
  CHECK(d.at(13, 13) == 0);
  CHECK(d.at(14, 10) == 0);
}

TEST_CASE("tools/mask: fill_holes closes small enclosed holes only") {
  constexpr int kW = 100, kH = 50;  // 5000 px: max area 0.01 = 50 px
  ImageU8 m = box_mask(kW, kH, 10, 10, 40, 40);
  const auto clear = [&](int x0, int y0, int x1, int y1) {
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) m.at(x, y) = 0;
  };
  clear(15, 15, 20, 20);  // 25 px hole: filled
  clear(25, 25, 33, 33);  // 64 px hole: too large
  // A ring open to the image border: its inside touches the border, so it is not a hole.
  for (int y = 0; y < 20; ++y)
    for (int x = 60; x < 80; ++x) m.at(x, y) = x < 62 || x >= 78 || y >= 18 ? 255 : 0;
  ImageU8 none = m;
  CHECK(tools::fill_holes(none, 0) == 0);
  CHECK(none == m);
  CHECK(tools::fill_holes(m, 0.01) == 25);
  CHECK(m.at(17, 17) == 255);
  CHECK(m.at(28, 28) == 0);
  CHECK(m.at(70, 5) == 0);
  CHECK(tools::fill_holes(m, 1.0) == 64);  // the ring's inside still touches the border
  CHECK(m.at(70, 5) == 0);
}

TEST_CASE("tools/mask: the render veto's model keeps only Gaussians that several views see") {
  // Three cameras above the origin; a large opaque Gaussian at the origin that all of them see,
  // and a small one just in front of camera 0, outside the others' fields of view (a distractor
  // the coarse model baked into view 0), with a third, faint one beside the first.
  std::vector<Camera> cams;
  for (const Vec3& eye : {Vec3(0, 0, 3), Vec3(0.5, 0, 3), Vec3(-0.5, 0, 3)})
    cams.push_back({{80, 60, 70, 70, 40, 30}, look_at(eye, Vec3(0, 0, 0), Vec3(0, 1, 0))});
  GaussianSet g;
  g.sh_degree = 0;
  g.resize(3);
  const std::array<Vec3, 3> means{Vec3(0, 0, 0), Vec3(0, 0, 2.5), Vec3(0.6, 0, 0)};
  const std::array<float, 3> log_scale{std::log(0.4f), std::log(0.01f), std::log(0.05f)},
      opacity{0.95f, 0.95f, 0.01f};
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) {
      g.means[3 * i + k] = static_cast<float>(means[i][k]);
      g.log_scales[3 * i + k] = log_scale[i];
      g.sh[3 * i + k] = 0.3f * static_cast<float>(i + 1);
    }
    g.quats[4 * i] = 1.f;
    g.opacity_logits[i] = std::log(opacity[i] / (1 - opacity[i]));
  }
  auto raster = splat::make_rasterizer(splat::Backend::kCpu).value();
  const auto supported = tools::multiview_supported(*raster, g, cams, {}, 1);
  REQUIRE_MESSAGE(supported, (supported ? "" : supported.error().what()));
  REQUIRE(supported->size() == 1);  // the baked-in one and the faint one are gone
  CHECK(supported->means[2] == doctest::Approx(0.0));
  CHECK(supported->sh[0] == doctest::Approx(0.3));
  // min_views = 1 keeps the whole model; a lower support weight keeps the faint Gaussian too
  // only if two views see it above that weight.
  CHECK(tools::multiview_supported(*raster, g, cams, {.min_views = 1}, 1).value() == g);
  CHECK(tools::multiview_supported(*raster, g, cams, {.support_weight = 1e-4}, 1)->size() == 2);
  // No camera sees enough: an empty model, which still renders (to black: the veto keeps all).
  const auto none = tools::multiview_supported(*raster, g, cams, {.min_views = 4}, 1);
  REQUIRE(none);
  CHECK(none->size() == 0);
  splat::ForwardOutput f;
  REQUIRE(raster->forward(*none, cams[0], {}, f));
  CHECK(f.rgb.at(40, 30, 0) == 0.f);
  CHECK_FALSE(tools::multiview_supported(*raster, g, cams, {.min_views = 0}, 1));
  CHECK_FALSE(tools::multiview_supported(*raster, g, cams, {.support_weight = 1}, 1));
}

TEST_CASE("tools/mask: the stage end to end on a robustified sample scene") {
  const fs::path run = robust_run();
  ColourExtractor ex;
  auto seg = tools::make_grabcut_segmenter().value();
  tools::MaskToolOptions o{.run_dir = run, .threads = 2};
  const auto s = tools::run_mask(o, kQuiet, ex, *seg);
  REQUIRE_MESSAGE(s, (s ? "" : s.error().what()));
  MESSAGE("\n"
          << tools::format_mask_table(*s) << "render " << s->render_s << " s, features "
          << s->features_s << " s, Mask_mv " << s->mv_s << " s, Mask_sam " << s->sam_s
          << " s, total " << s->seconds << " s");
  const auto scene = tools::load_scene(RunDir(run)).value();
  const auto train_idx = scene.indices(Split::kTrain);
  REQUIRE(s->views.size() == train_idx.size());
  CHECK(s->has_gt);
  for (const auto idx : train_idx) {
    const auto& name = scene.view(idx).name;
    for (const char* sub : {"mv", "sam", "empty", "res"}) {
      const auto m = read_mask(run / "masks" / sub / (name + ".png"));
      REQUIRE_MESSAGE(m, name);
      CHECK(m->width() == 64);
      CHECK(m->height() == 48);
    }
    CHECK(read_image(run / "masks" / "overlay" / (name + ".png")));
    // Mask_sam contains Mask_empty and Mask_res.
    const auto sam = read_mask(run / "masks" / "sam" / (name + ".png")).value();
    for (const char* sub : {"empty", "res"}) {
      const auto part = read_mask(run / "masks" / sub / (name + ".png")).value();
      CHECK_MESSAGE(
          tools::score_mask(sam, part).intersection == tools::score_mask(part, part).truth,
          name << " " << sub);
    }
  }
  const auto metrics = read_json(run / "masks" / "metrics.json").value();
  CHECK(metrics["has_gt"].get<bool>());
  CHECK(metrics["views"].size() == train_idx.size());
  CHECK(metrics["pooled"]["mv"]["iou"].get<double>() ==
        doctest::Approx(s->pooled_mv.iou().value()));
  CHECK(metrics["mean"]["sam"].contains("recall"));
  const auto manifest = read_manifest(RunDir(run), "masks").value();
  CHECK(manifest.stage == "masks");
  CHECK(manifest.options["mv"]["near_threshold"].get<double>() == 0.5);
  CHECK(manifest.options["residual"]["enabled"].get<bool>());
  CHECK(metrics["pooled"].contains("res"));
  CHECK(manifest.options["refine_residual"].get<bool>() == o.refine_residual);
  CHECK(manifest.summary["views"].get<std::size_t>() == train_idx.size());
  CHECK(read_file_text(run / "progress.jsonl").value().find("\"stage\":\"masks\"") !=
        std::string::npos);
  // Loose quality floor for a 300-iteration model at 64x48 with colour features: the masks find
  // a good part of the distractors and are mostly right where they fire.
  CHECK(s->pooled_mv.recall().value_or(0) > 0.3);
  CHECK(s->pooled_mv.precision().value_or(0) > 0.5);
  CHECK(s->pooled_sam.iou().value_or(0) > 0.3);

  // The real binary with the builtin features, when both are built.
  if (fs::exists(bin("mvgsr-mask"))) {
    const int rc = test::run_command(bin("mvgsr-mask") + " " + run.string() +
                                     " --stage masks_cli --features builtin -q -j 2");
    CHECK(rc == 0);
    CHECK(fs::exists(run / "masks_cli" / "metrics.json"));
    CHECK(fs::exists(run / "masks_cli" / "manifest.json"));
  } else {
    MESSAGE("mvgsr-mask not built: the CLI part is skipped");
  }
}

TEST_CASE("tools/mask: Mask_res compares with the supported render at its own SH degree") {
  // The coarse model with strong view-dependent colour added (every higher SH coefficient
  // +0.8): at degree 0 Mask_res sees exactly what it sees for the original model (the higher
  // bands are not rendered, and the supported set depends on blend weights only); at degree 3
  // the added colour shows and Mask_res fires on far more pixels.
  const fs::path run = robust_run();
  auto model = read_gaussian_ply(run / "coarse" / "point_cloud.ply").value();
  REQUIRE(model.sh_degree == 3);
  const int k = model.coeffs();
  for (std::size_t i = 0; i < model.size(); ++i)
    for (int c = 3; c < 3 * k; ++c) model.sh[i * static_cast<std::size_t>(3 * k) + c] += 0.8f;
  REQUIRE(write_gaussian_ply(run / "coarse_sh" / "point_cloud.ply", model));
  ColourExtractor ex;
  auto seg = tools::make_grabcut_segmenter().value();
  const auto res_pixels = [&](const char* stage, int degree, const char* out) {
    tools::MaskToolOptions o{.run_dir = run, .model_stage = stage, .out_stage = out, .threads = 2};
    o.residual.sh_degree = degree;
    // The exemption reads the full-SH render, which the painting changes (its own test below).
    o.residual.view_dependent_exempt = false;
    // The photo agreement would exempt the added colour too (the photos agree with each other
    // there: a model error, not a distractor); this test is of the SH degree alone.
    o.residual.agreement_views = 0;
    const auto s = tools::run_mask(o, kQuiet, ex, *seg);
    REQUIRE_MESSAGE(s, (s ? "" : s.error().what()));
    std::vector<std::size_t> px;
    for (const auto& v : s->views) px.push_back(v.res_pixels);
    return px;
  };
  const auto plain = res_pixels("coarse", 0, "masks_res0");
  const auto painted0 = res_pixels("coarse_sh", 0, "masks_res0_sh");
  const auto painted3 = res_pixels("coarse_sh", 3, "masks_res3_sh");
  CHECK(painted0 == plain);
  std::size_t sum0 = 0, sum3 = 0;
  for (std::size_t i = 0; i < plain.size(); ++i) {
    sum0 += painted0[i];
    sum3 += painted3[i];
  }
  MESSAGE("Mask_res pixels, painted model: degree 0 " << sum0 << ", degree 3 " << sum3);
  CHECK(sum3 > 2 * sum0 + 100);
  CHECK(read_manifest(RunDir(run), "masks_res3_sh").value().options["residual"]["sh_degree"] == 3);
  tools::MaskToolOptions bad{.run_dir = run, .threads = 2};
  bad.residual.sh_degree = 4;
  CHECK_FALSE(tools::run_mask(bad, kQuiet, ex, *seg));
}

TEST_CASE("tools/mask: a missing model fails naming the file and leaves no masks folder") {
  test::ScratchDir dir("mask_bad");
  tools::ImportOptions io;
  io.input = test::source_dir() / "data" / "sample";
  io.run_dir = dir / "run";
  io.downscale = 8;
  REQUIRE(tools::run_import(io, kQuiet));
  ColourExtractor ex;
  auto seg = tools::make_grabcut_segmenter().value();
  const auto r = tools::run_mask({.run_dir = dir / "run"}, kQuiet, ex, *seg);
  REQUIRE_FALSE(r);
  CHECK(r.error().code() == ErrorCode::kNotFound);
  CHECK(r.error().what().find("coarse/point_cloud.ply") != std::string::npos);
  CHECK_FALSE(fs::exists(dir / "run" / "masks"));
  const auto bad =
      tools::run_mask({.run_dir = dir / "run", .mv = {.near_threshold = 0}}, kQuiet, ex, *seg);
  CHECK(bad.error().code() == ErrorCode::kInvalidArgument);
  if (fs::exists(bin("mvgsr-mask"))) {
    const std::string log = (dir / "log.txt").string();
    CHECK(test::run_command(bin("mvgsr-mask") + " " + (dir / "run").string() + " -q 2> " + log) ==
          1);
    CHECK(read_file_text(log).value().find("point_cloud.ply") != std::string::npos);
    CHECK_FALSE(fs::exists(dir / "run" / "masks"));
  }
}
