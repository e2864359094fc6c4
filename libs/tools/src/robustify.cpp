#include "mvgsr/tools/robustify.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <optional>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/core/random.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/tools/import.h"

namespace mvgsr::tools {

Result<void> RobustifyOptions::validate() const {
  if (input_run.empty() || output_run.empty())
    return fail(ErrorCode::kInvalidArgument, "need an input and an output run dir");
  if (fs::weakly_canonical(input_run) == fs::weakly_canonical(output_run))
    return fail(ErrorCode::kInvalidArgument, "the output run dir must differ from the input");
  if (!(rate > 0 && rate <= 1)) return fail(ErrorCode::kInvalidArgument, "rate must be in (0, 1]");
  if (min_shapes < 1 || max_shapes < min_shapes)
    return fail(ErrorCode::kInvalidArgument, "need 1 <= shapes.min <= shapes.max");
  if (!(min_size > 0 && max_size >= min_size && max_size < 1))
    return fail(ErrorCode::kInvalidArgument, "need 0 < shapes.min-size <= shapes.max-size < 1");
  if (mode == DistractorMode::kSprites) {
    if (sprites.empty())
      return fail(ErrorCode::kInvalidArgument, "sprites mode needs --sprites DIR");
    if (min_sprites < 1 || max_sprites < min_sprites)
      return fail(ErrorCode::kInvalidArgument, "need 1 <= sprites.min <= sprites.max");
    if (!(min_sprite_height > 0 && max_sprite_height >= min_sprite_height &&
          max_sprite_height <= 1))
      return fail(ErrorCode::kInvalidArgument,
                  "need 0 < sprites.min-height <= sprites.max-height <= 1");
  }
  return ok();
}

namespace {

/// A cut-out with a soft matte, in 0..1 RGB.
struct Sprite {
  ImageF rgb;
  ImageF alpha;  // 1 channel
};

Result<std::vector<Sprite>> load_sprites(const fs::path& dir) {
  std::vector<Sprite> out;
  std::error_code ec;
  const bool pairs = fs::is_directory(dir / "image", ec) && fs::is_directory(dir / "mask", ec);
  const fs::path image_dir = pairs ? dir / "image" : dir;
  if (!fs::is_directory(image_dir, ec))
    return fail(ErrorCode::kNotFound, dir.string() + ": sprite folder does not exist");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(image_dir, ec))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  for (const auto& f : files) {
    auto img = read_image(f);
    if (!img) continue;  // not an image file
    ImageU8 matte;
    if (pairs) {
      // DTU names masks 000.png for image 000000.png: match by numeric value when names differ.
      std::optional<fs::path> m = find_image_file(dir / "mask", f.stem().string());
      if (!m) {
        const std::string stem = f.stem().string();
        const auto digits = stem.find_first_not_of('0');
        const std::string num = digits == std::string::npos ? "0" : stem.substr(digits);
        for (const auto& e : fs::directory_iterator(dir / "mask", ec)) {
          const std::string ms = e.path().stem().string();
          const auto d2 = ms.find_first_not_of('0');
          if ((d2 == std::string::npos ? "0" : ms.substr(d2)) == num) m = e.path();
        }
      }
      if (!m)
        return fail(ErrorCode::kNotFound,
                    (dir / "mask").string() + ": no matte for sprite " + f.filename().string());
      matte = MVGSR_TRY(read_mask(*m));
    } else if (img->alpha) {
      matte = *img->alpha;
    } else {
      continue;  // an image without a matte cannot be a sprite
    }
    if (matte.width() != img->rgb.width() || matte.height() != img->rgb.height())
      return fail(ErrorCode::kInconsistent,
                  f.string() + ": sprite matte has a different size than the image");
    // Crop to the matte's bounding box.
    int x0 = matte.width(), y0 = matte.height(), x1 = -1, y1 = -1;
    for (int y = 0; y < matte.height(); ++y)
      for (int x = 0; x < matte.width(); ++x)
        if (matte.at(x, y)) {
          x0 = std::min(x0, x);
          y0 = std::min(y0, y);
          x1 = std::max(x1, x);
          y1 = std::max(y1, y);
        }
    if (x1 < x0) continue;
    Sprite s{ImageF(x1 - x0 + 1, y1 - y0 + 1, 3), ImageF(x1 - x0 + 1, y1 - y0 + 1, 1)};
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        for (int c = 0; c < 3; ++c) s.rgb.at(x - x0, y - y0, c) = img->rgb.at(x, y, c);
        s.alpha.at(x - x0, y - y0) = matte.at(x, y) ? 1.f : 0.f;
      }
    out.push_back(std::move(s));
  }
  if (out.empty())
    return fail(ErrorCode::kNotFound,
                dir.string() + ": no sprites (RGBA images, or image/ + mask/ pairs)");
  return out;
}

/// Draws random filled squares (rotated), circles and triangles; returns the distractor mask.
ImageU8 draw_shapes(ImageF& img, Rng& rng, const RobustifyOptions& o) {
  const int w = img.width(), h = img.height();
  cv::Mat mask(h, w, CV_8UC1, cv::Scalar(0));
  cv::Mat colour_idx(h, w, CV_8UC1, cv::Scalar(0));
  const int count = static_cast<int>(rng.uniform_int(o.min_shapes, o.max_shapes));
  std::vector<cv::Vec3f> colours;
  const double base = std::min(w, h);
  for (int s = 0; s < count; ++s) {
    const int kind = static_cast<int>(rng.uniform_int(0, 2));
    const double size = rng.uniform(o.min_size, o.max_size) * base;
    const cv::Point2d c(rng.uniform(0, w), rng.uniform(0, h));
    const double rot = rng.uniform(0, 2 * std::numbers::pi);
    colours.emplace_back(static_cast<float>(rng.uniform()), static_cast<float>(rng.uniform()),
                         static_cast<float>(rng.uniform()));
    const auto id = static_cast<std::uint8_t>(s + 1);
    cv::Mat layer(h, w, CV_8UC1, cv::Scalar(0));
    if (kind == 1) {
      cv::circle(layer, cv::Point(static_cast<int>(c.x), static_cast<int>(c.y)),
                 static_cast<int>(size), cv::Scalar(255), cv::FILLED);
    } else {
      const int corners = kind == 0 ? 4 : 3;
      const double r =
          kind == 0 ? size * std::sqrt(2.0) : size;  // square: half side → circumradius
      std::vector<cv::Point> pts;
      for (int k = 0; k < corners; ++k) {
        const double a = rot + 2 * std::numbers::pi * k / corners;
        pts.emplace_back(static_cast<int>(std::lround(c.x + r * std::cos(a))),
                         static_cast<int>(std::lround(c.y + r * std::sin(a))));
      }
      cv::fillConvexPoly(layer, pts, cv::Scalar(255));
    }
    colour_idx.setTo(cv::Scalar(id), layer);
    mask.setTo(cv::Scalar(255), layer);
  }
  ImageU8 out(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int id = colour_idx.at<std::uint8_t>(y, x);
      if (id == 0) continue;
      out.at(x, y) = 255;
      for (int ch = 0; ch < 3; ++ch)
        img.at(x, y, ch) = colours[static_cast<std::size_t>(id - 1)][ch];
    }
  return out;
}

/// Pastes 1..n sprites scaled to a random height at random positions (alpha compositing).
ImageU8 paste_sprites(ImageF& img, Rng& rng, const RobustifyOptions& o,
                      const std::vector<Sprite>& sprites) {
  const int w = img.width(), h = img.height();
  ImageU8 mask(w, h, 1);
  const int count = static_cast<int>(rng.uniform_int(o.min_sprites, o.max_sprites));
  for (int s = 0; s < count; ++s) {
    const auto& sp = sprites[static_cast<std::size_t>(
        rng.uniform_int(0, static_cast<std::int64_t>(sprites.size()) - 1))];
    const double target_h = rng.uniform(o.min_sprite_height, o.max_sprite_height) * h;
    const double scale = target_h / sp.rgb.height();
    const int sw = std::max(1, static_cast<int>(sp.rgb.width() * scale)),
              sh = std::max(1, static_cast<int>(sp.rgb.height() * scale));
    const ImageF rgb = resize_area(sp.rgb, sw, sh);
    const ImageF alpha = resize_area(sp.alpha, sw, sh);
    const bool flip = rng.uniform() < 0.5;
    const int ox = static_cast<int>(rng.uniform(-0.25 * sw, w - 0.75 * sw));
    const int oy = static_cast<int>(rng.uniform(-0.25 * sh, h - 0.75 * sh));
    for (int y = 0; y < sh; ++y)
      for (int x = 0; x < sw; ++x) {
        const int tx = ox + x, ty = oy + y;
        if (tx < 0 || ty < 0 || tx >= w || ty >= h) continue;
        const int sx = flip ? sw - 1 - x : x;
        const float a = alpha.at(sx, y);
        if (a <= 0) continue;
        for (int c = 0; c < 3; ++c)
          img.at(tx, ty, c) = a * rgb.at(sx, y, c) + (1 - a) * img.at(tx, ty, c);
        if (a >= 0.5f) mask.at(tx, ty) = 255;
      }
  }
  return mask;
}

Result<RobustifySummary> robustify_impl(const RobustifyOptions& o, const ToolContext& ctx) {
  const Stopwatch timer;
  const RunDir in(o.input_run), out(o.output_run);
  Scene scene = MVGSR_TRY(load_scene(in));
  std::vector<Sprite> sprites;
  if (o.mode == DistractorMode::kSprites) sprites = MVGSR_TRY(load_sprites(o.sprites));

  MVGSR_TRY_VOID(ensure_dir(out.root()));
  auto staging = MVGSR_TRY(StagingDir::create(out.scene().dir()));
  const SceneLayout layout(staging.path());
  std::error_code ec;
  fs::copy(in.scene().dir(), layout.dir(),
           fs::copy_options::recursive | fs::copy_options::overwrite_existing, ec);
  if (ec) return fail(ErrorCode::kIo, "copying " + in.scene().dir().string() + ": " + ec.message());
  fs::remove(manifest_in(layout.dir()), ec);

  // Choose exactly round(rate · N_train) training views by a seeded shuffle.
  const auto train = scene.indices(Split::kTrain);
  std::vector<std::size_t> order(train.size());
  std::iota(order.begin(), order.end(), 0);
  Rng pick(Rng::mix(o.seed));
  for (std::size_t i = order.size(); i > 1; --i)
    std::swap(
        order[i - 1],
        order[static_cast<std::size_t>(pick.uniform_int(0, static_cast<std::int64_t>(i) - 1))]);
  const auto n_affected =
      static_cast<std::size_t>(std::lround(o.rate * static_cast<double>(train.size())));
  std::vector<bool> affected(scene.views.size(), false);
  for (std::size_t k = 0; k < n_affected; ++k) affected[train[order[k]].value()] = true;

  struct Counts {
    std::uint64_t pixels = 0, covered = 0, object = 0, object_covered = 0;
    bool has_object = false;
  };
  std::vector<Counts> counts(train.size());
  Progress progress("robustify", train.size(),
                    {.jsonl_path = out.progress_jsonl(), .style = ctx.progress_style});
  const auto run_one = [&](std::int64_t t) -> Result<void> {
    const auto ti = static_cast<std::size_t>(t);
    const View& v = scene.views[train[ti].value()];
    ImageF img = MVGSR_TRY_CTX(read_image(in.scene().image(v.name)), "view " + v.name).rgb;
    ImageU8 mask(img.width(), img.height(), 1);
    if (affected[train[ti].value()]) {
      Rng rng = Rng::for_item(o.seed, train[ti].value());
      mask = o.mode == DistractorMode::kShapes ? draw_shapes(img, rng, o)
                                               : paste_sprites(img, rng, o, sprites);
      MVGSR_TRY_VOID(write_image(layout.image(v.name), img));
    }
    MVGSR_TRY_VOID(write_mask(layout.mask(MaskKind::kDistractorGt, v.name), mask));
    Counts& c = counts[ti];
    c.pixels = mask.pixel_count();
    for (auto m : mask.data()) c.covered += m != 0;
    if (v.has_object_mask) {
      const ImageU8 obj =
          MVGSR_TRY_CTX(read_mask(in.scene().mask(MaskKind::kObject, v.name)), "view " + v.name);
      if (obj.width() != mask.width() || obj.height() != mask.height())
        return fail(ErrorCode::kInconsistent, in.scene().mask(MaskKind::kObject, v.name).string() +
                                                  ": object mask " + std::to_string(obj.width()) +
                                                  "x" + std::to_string(obj.height()) +
                                                  ", its image " + std::to_string(mask.width()) +
                                                  "x" + std::to_string(mask.height()));
      c.has_object = true;
      for (std::size_t p = 0; p < obj.pixel_count(); ++p) {
        c.object += obj.data()[p] != 0;
        c.object_covered += obj.data()[p] != 0 && mask.data()[p] != 0;
      }
    }
    return ok();
  };
  MVGSR_TRY_VOID(parallel_try_for(
      static_cast<std::int64_t>(train.size()), o.threads, run_one,
      [&](std::size_t d, std::int64_t t) {
        progress.update(d, scene.views[train[static_cast<std::size_t>(t)].value()].name);
      }));
  progress.finish();

  for (const auto idx : train) scene.views[idx.value()].has_distractor_gt = true;
  MVGSR_TRY_VOID(write_json(layout.scene_json(), scene_to_json(scene)));

  RobustifySummary s;
  s.train_views = train.size();
  s.affected_views = n_affected;
  Counts total;
  bool all_object = !counts.empty();
  for (const auto& c : counts) {
    total.pixels += c.pixels;
    total.covered += c.covered;
    total.object += c.object;
    total.object_covered += c.object_covered;
    all_object = all_object && c.has_object;
  }
  s.image_coverage =
      total.pixels ? static_cast<double>(total.covered) / static_cast<double>(total.pixels) : 0;
  if (all_object && total.object > 0)
    s.object_coverage =
        static_cast<double>(total.object_covered) / static_cast<double>(total.object);

  Manifest m;
  m.stage = "scene";
  m.tool = ctx.tool;
  m.argv = ctx.argv;
  m.inputs = {fs::absolute(in.scene().dir()).string()};
  m.outputs = {"scene/scene.json", "scene/images/", "scene/masks/distractor_gt/"};
  m.options = {{"rate", o.rate},
               {"seed", o.seed},
               {"mode", o.mode == DistractorMode::kShapes ? "shapes" : "sprites"},
               {"shapes.min", o.min_shapes},
               {"shapes.max", o.max_shapes},
               {"shapes.min_size", o.min_size},
               {"shapes.max_size", o.max_size}};
  m.summary = {{"train_views", s.train_views},
               {"affected_views", s.affected_views},
               {"image_coverage", s.image_coverage},
               {"object_coverage", s.object_coverage}};
  m.elapsed_s = timer.seconds();
  MVGSR_TRY_VOID(write_manifest(layout.dir(), m));
  MVGSR_TRY_VOID(staging.commit());
  return s;
}

}  // namespace

Result<RobustifySummary> run_robustify(const RobustifyOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  return remove_new_dir_on_failure(o.output_run, [&] { return robustify_impl(o, ctx); });
}

}  // namespace mvgsr::tools
