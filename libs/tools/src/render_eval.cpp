#include "mvgsr/tools/render_eval.h"

#include <Eigen/SVD>
#include <cmath>
#include <map>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/metrics/image_metrics.h"
#include "mvgsr/recon/geometry_eval.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/train/multiview.h"

namespace mvgsr::tools {

namespace {

/// Whether a photo view of `split` belongs to `views` (kTrain, kTest or kAll).
bool in_view_set(ViewSet views, Split split) {
  return views == ViewSet::kAll || (views == ViewSet::kTrain) == (split == Split::kTrain);
}

const char* view_set_name(ViewSet views) {
  switch (views) {
    case ViewSet::kTrain:
      return "train";
    case ViewSet::kAll:
      return "all";
    case ViewSet::kOrbit:
      return "orbit";
    case ViewSet::kTest:
      break;
  }
  return "test";
}

}  // namespace

Result<void> RenderToolOptions::validate() const {
  MVGSR_TRY_VOID(validate_stage_folders(run_dir, out_stage, model_stage, model, "the renders",
                                        "mvgsr-render", "--out-stage"));
  if (views == ViewSet::kOrbit && orbit_frames < 1)
    return fail(ErrorCode::kInvalidArgument, "orbit needs >= 1 frame");
  if (sh_degree < -1 || sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument, "--sh-degree must be -1..3");
  return ok();
}

OrbitFrame orbit_frame(std::span<const Camera> train) {
  OrbitFrame f;
  Vec3 up = Vec3::Zero();
  for (const auto& c : train) up -= c.cam_from_world.R.row(1).transpose();
  f.up = up.norm() > 0 ? Vec3(up.normalized()) : Vec3(0, 0, 1);
  if (train.empty()) return f;
  // The point nearest to all optical axes (least squares): what the cameras look at. The
  // normalised origin is the centroid of the camera centres, which for a hemisphere of views
  // lies above the object.
  Mat3 A = Mat3::Zero();
  Vec3 b = Vec3::Zero();
  for (const auto& c : train) {
    const Vec3 d = c.view_dir_in_world();
    const Mat3 P = Mat3::Identity() - d * d.transpose();
    A += P;
    b += P * c.center_in_world();
  }
  const Eigen::JacobiSVD<Mat3> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  if (svd.singularValues()[2] > 1e-3 * svd.singularValues()[0]) f.target = svd.solve(b);
  f.height = 0;
  f.radius = 0;
  for (const auto& c : train) {
    const Vec3 rel = c.center_in_world() - f.target;
    f.height += rel.dot(f.up) / static_cast<double>(train.size());
    f.radius += (rel - rel.dot(f.up) * f.up).norm() / static_cast<double>(train.size());
  }
  return f;
}

Rigid3 OrbitFrame::pose(double angle) const {
  const Vec3 a = up.unitOrthogonal(), b = up.cross(a);
  const Vec3 eye = target + height * up + radius * (std::cos(angle) * a + std::sin(angle) * b);
  return look_at(eye, target, up);
}

std::vector<Camera> orbit_cameras(std::span<const Camera> train, int frames) {
  const OrbitFrame orbit = orbit_frame(train);
  std::vector<Camera> out;
  for (int f = 0; f < frames; ++f)
    out.push_back({train.front().intrinsics, orbit.pose(2 * std::numbers::pi * f / frames)});
  return out;
}

namespace {

Result<GaussianSet> load_model(const RunDir& run, const fs::path& model, const std::string& stage) {
  const fs::path path = model_path(run, model, stage);
  return read_gaussian_ply(path);
}

/// The SH degree to render `model` at: its own for −1, else `requested` capped at its own.
int render_degree(const GaussianSet& model, int requested) {
  return requested < 0 ? model.sh_degree : std::min(requested, model.sh_degree);
}

/// Turbo-like colour map of depth between the 2nd and 98th percentile of the valid pixels.
ImageF colour_depth(const ImageF& depth) {
  std::vector<float> valid;
  for (float d : depth.data())
    if (d > 0) valid.push_back(d);
  ImageF out(depth.width(), depth.height(), 3);
  if (valid.empty()) return out;
  std::sort(valid.begin(), valid.end());
  const float lo = valid[valid.size() / 50],
              hi = std::max(valid[valid.size() * 49 / 50], lo + 1e-6f);
  cv::Mat grey(depth.height(), depth.width(), CV_8UC1);
  for (int y = 0; y < depth.height(); ++y)
    for (int x = 0; x < depth.width(); ++x)
      grey.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(
          255.f * std::clamp((depth.at(x, y) - lo) / (hi - lo), 0.f, 1.f));
  cv::Mat bgr;
  cv::applyColorMap(grey, bgr, cv::COLORMAP_TURBO);
  for (int y = 0; y < depth.height(); ++y)
    for (int x = 0; x < depth.width(); ++x)
      if (depth.at(x, y) > 0)
        for (int c = 0; c < 3; ++c) out.at(x, y, c) = bgr.at<cv::Vec3b>(y, x)[2 - c] / 255.f;
  return out;
}

Result<void> write_frame(const fs::path& dir, const std::string& name,
                         const splat::ForwardOutput& f) {
  MVGSR_TRY_VOID(write_image(dir / (name + "_rgb.png"), f.rgb));
  MVGSR_TRY_VOID(write_image(dir / (name + "_alpha.png"), f.alpha));
  ImageF normal(f.normal.width(), f.normal.height(), 3);
  for (int y = 0; y < normal.height(); ++y)
    for (int x = 0; x < normal.width(); ++x) {
      const Eigen::Vector3f n(f.normal.at(x, y, 0), f.normal.at(x, y, 1), f.normal.at(x, y, 2));
      if (n.norm() < 1e-6f) continue;
      const Eigen::Vector3f u = n.normalized();
      for (int c = 0; c < 3; ++c) normal.at(x, y, c) = 0.5f * (u[c] + 1.f);
    }
  MVGSR_TRY_VOID(write_image(dir / (name + "_normal.png"), normal));
  MVGSR_TRY_VOID(write_image(dir / (name + "_depth.png"), colour_depth(f.depth)));
  return write_float_tiff(dir / (name + "_depth.tiff"), f.depth);
}

Result<RenderSummary> run_render_impl(const RenderToolOptions& o, const ToolContext& ctx) {
  const RunDir run(o.run_dir);
  const Scene scene = MVGSR_TRY(load_scene(run));
  const GaussianSet model = MVGSR_TRY(load_model(run, o.model, o.model_stage));
  std::vector<std::pair<std::string, Camera>> frames;
  std::string set = "test";
  if (o.views == ViewSet::kOrbit) {
    std::vector<Camera> train;
    for (const auto idx : scene.indices(Split::kTrain)) train.push_back(scene.view(idx).camera);
    if (train.empty()) return fail(ErrorCode::kInvalidArgument, "orbit needs training cameras");
    const auto cams = orbit_cameras(train, o.orbit_frames);
    for (std::size_t i = 0; i < cams.size(); ++i) {
      char name[32];
      std::snprintf(name, sizeof name, "orbit_%04zu", i);
      frames.emplace_back(name, cams[i]);
    }
    set = "orbit";
  } else {
    for (const auto& v : scene.views)
      if (in_view_set(o.views, v.split)) frames.emplace_back(v.name, v.camera);
    set = view_set_name(o.views);
  }
  if (frames.empty())
    return fail(ErrorCode::kInvalidArgument,
                run.scene().scene_json().string() + ": no " + set +
                    " views to render (the existing renders are kept)");
  auto raster = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  // The frames go into a staging folder swapped in for <stage>/<set> when all are written: a
  // failed or killed render leaves the previous frames (or none), never a partial set. The other
  // sets rendered into the stage stay.
  const fs::path stage_dir = run.stage_dir(o.out_stage);
  auto staging = MVGSR_TRY(StagingDir::create(stage_dir / set));
  const fs::path& dir = staging.path();
  Progress progress("render", frames.size(),
                    {.jsonl_path = run.progress_jsonl(), .style = ctx.progress_style});
  splat::ForwardOutput f;
  const Stopwatch timer;
  double render_s = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const Stopwatch t;
    MVGSR_TRY_VOID(raster->forward(model, frames[i].second,
                                   {.background = o.background,
                                    .sh_degree = render_degree(model, o.sh_degree),
                                    .threads = o.threads},
                                   f));
    render_s += t.seconds();
    MVGSR_TRY_VOID(write_frame(dir, frames[i].first, f));
    progress.update(i + 1, frames[i].first);
  }
  progress.finish();
  Manifest m{.stage = o.out_stage,
             .tool = ctx.tool,
             .argv = ctx.argv,
             .inputs = {fs::absolute(model_path(run, o.model, o.model_stage)).string()},
             .outputs = {o.out_stage + "/" + set + "/"}};
  m.summary = {{"frames", frames.size()},
               {"sh_degree", render_degree(model, o.sh_degree)},
               {"ms_per_frame",
                frames.empty() ? 0.0 : 1000 * render_s / static_cast<double>(frames.size())}};
  m.elapsed_s = timer.seconds();
  // The manifest describes the set last rendered: the old one goes before the swap, so a stage
  // interrupted between the two has none (unfinished) rather than one about other frames.
  std::error_code ec;
  fs::remove(manifest_in(stage_dir), ec);
  MVGSR_TRY_VOID(staging.commit());
  MVGSR_TRY_VOID(write_manifest(stage_dir, m));
  return RenderSummary{frames.size(),
                       frames.empty() ? 0.0 : 1000 * render_s / static_cast<double>(frames.size())};
}

}  // namespace

Result<RenderSummary> run_render(const RenderToolOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  return remove_new_dir_on_failure(RunDir(o.run_dir).stage_dir(o.out_stage),
                                   [&] { return run_render_impl(o, ctx); });
}

ViewScore score_image(std::string name, const ImageF& render, const ImageF& photo,
                      const ImageU8* object, int threads) {
  ViewScore s{std::move(name),
              psnr(render, photo, nullptr, threads),
              ssim(render, photo, threads),
              {},
              {},
              {}};
  // An object mask with no pixel set has no PSNR (NaN): the view then has none inside the
  // object, rather than a NaN in the mean.
  if (object != nullptr) {
    const double p = psnr(render, photo, object, threads);
    if (!std::isnan(p)) s.psnr_object = p;
  }
  return s;
}

namespace {

/// kInconsistent unless `w`x`h`, the size of `what` in `path`, is the size of `view`'s camera.
Result<void> check_view_size(const fs::path& path, const char* what, int w, int h,
                             const View& view) {
  const Intrinsics& k = view.camera.intrinsics;
  if (w == k.width && h == k.height) return ok();
  return fail(ErrorCode::kInconsistent, path.string() + ": " + what + " is " + std::to_string(w) +
                                            "x" + std::to_string(h) + " but the camera of view " +
                                            view.name + " is " + std::to_string(k.width) + "x" +
                                            std::to_string(k.height));
}

}  // namespace

Result<ImageF> read_view_photo(const SceneLayout& scene, const View& view) {
  const fs::path path = scene.image(view.name);
  ImageF photo = MVGSR_TRY(read_image(path)).rgb;
  MVGSR_TRY_VOID(check_view_size(path, "the photo", photo.width(), photo.height(), view));
  return photo;
}

Result<ImageU8> read_view_object_mask(const SceneLayout& scene, const View& view) {
  const fs::path path = scene.mask(MaskKind::kObject, view.name);
  ImageU8 mask = MVGSR_TRY(read_mask(path));
  MVGSR_TRY_VOID(check_view_size(path, "the object mask", mask.width(), mask.height(), view));
  return mask;
}

Result<EvalImagesSummary> run_eval_images(const EvalImagesOptions& o, const ToolContext& ctx) {
  const RunDir run(o.run_dir);
  const Scene scene = MVGSR_TRY(load_scene(run));
  const GaussianSet model = MVGSR_TRY(load_model(run, o.model, o.model_stage));
  if (o.views == ViewSet::kOrbit)
    return fail(ErrorCode::kInvalidArgument, "mvgsr-eval images: orbit frames have no photos");
  if (o.sh_degree < -1 || o.sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument, "mvgsr-eval images: --sh-degree must be -1..3");
  const int degree = render_degree(model, o.sh_degree);
  const char* set = view_set_name(o.views);
  std::vector<ViewIdx> test;  // the views scored (test, train or all)
  for (std::size_t i = 0; i < scene.views.size(); ++i)
    if (in_view_set(o.views, scene.views[i].split))
      test.emplace_back(static_cast<std::uint32_t>(i));
  if (test.empty())
    return fail(ErrorCode::kInvalidArgument,
                run.scene().scene_json().string() + ": the scene has no " + set + " views");
  // Where the GT photos come from: this run's scene, or the reference run's (same view names and
  // sizes). A robustified scene's training photos hold the injected distractors: scoring them
  // needs the clean originals.
  std::optional<RunDir> ref_run;
  std::map<std::string, const View*> ref_views;
  std::optional<Scene> ref_scene;
  if (!o.reference.empty()) {
    ref_run.emplace(o.reference);
    ref_scene = MVGSR_TRY(load_scene(*ref_run));
    for (const auto& v : ref_scene->views) ref_views[v.name] = &v;
  }
  const SceneLayout gt_scene = ref_run ? ref_run->scene() : run.scene();
  for (const auto idx : test) {
    const View& v = scene.view(idx);
    if (ref_run) {
      const auto it = ref_views.find(v.name);
      if (it == ref_views.end())
        return fail(ErrorCode::kInconsistent, ref_run->scene().scene_json().string() +
                                                  ": the reference has no view " + v.name);
      if (it->second->camera.intrinsics.width != v.camera.intrinsics.width ||
          it->second->camera.intrinsics.height != v.camera.intrinsics.height)
        return fail(ErrorCode::kInconsistent, ref_run->scene().scene_json().string() + ": view " +
                                                  v.name + " has another image size");
    } else if (v.split == Split::kTrain &&
               fs::exists(run.scene().mask(MaskKind::kDistractorGt, v.name))) {
      return fail(ErrorCode::kInvalidArgument,
                  run.scene().mask(MaskKind::kDistractorGt, v.name).string() + ": training view " +
                      v.name +
                      " shows injected distractors; score it against the clean photos with "
                      "--reference <the clean run dir>");
    }
  }
  auto raster = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  EvalImagesSummary s;
  splat::ForwardOutput f;
  double depth_sum = 0, normal_sum = 0, object_sum = 0;
  std::size_t geometry_views = 0, object_views = 0;
  for (const auto idx : test) {
    const View& v = scene.view(idx);
    const ImageF gt = MVGSR_TRY(read_view_photo(gt_scene, v));
    const fs::path gt_maps = run.scene().gt_maps(v.name);
    const bool has_maps = fs::exists(gt_maps);
    MVGSR_TRY_VOID(raster->forward(model, v.camera,
                                   {.background = o.background,
                                    .sh_degree = degree,
                                    .threads = o.threads,
                                    .geometry = has_maps},
                                   f));
    std::optional<ImageU8> object;
    if (v.has_object_mask) object = MVGSR_TRY(read_view_object_mask(run.scene(), v));
    ViewScore score = score_image(v.name, f.rgb, gt, object ? &*object : nullptr, o.threads);
    if (score.psnr_object) {
      object_sum += *score.psnr_object;
      ++object_views;
    }
    if (has_maps) {
      const auto maps = MVGSR_TRY(read_npz(gt_maps));
      const auto d = maps.find("depth"), n = maps.find("normal");
      const std::size_t pixels = static_cast<std::size_t>(f.depth.width()) * f.depth.height();
      if (d == maps.end() || n == maps.end() || d->second.size() != pixels ||
          n->second.size() != 3 * pixels)
        return fail(ErrorCode::kParse,
                    gt_maps.string() + ": needs 'depth' (H, W) and 'normal' (H, W, 3) arrays of " +
                        "the view's size");
      const Mat3 world_from_cam = v.camera.cam_from_world.R.transpose();
      double de = 0, ne = 0;
      std::size_t count = 0;
      for (std::size_t p = 0; p < pixels; ++p) {
        const double gz = d->second.data[p];
        const int x = static_cast<int>(p % static_cast<std::size_t>(f.depth.width()));
        const int y = static_cast<int>(p / static_cast<std::size_t>(f.depth.width()));
        if (!(gz > 0) || f.alpha.at(x, y) < 0.5f || !(f.depth.at(x, y) > 0)) continue;
        const Vec3 nr =
            world_from_cam * Vec3(f.normal.at(x, y, 0), f.normal.at(x, y, 1), f.normal.at(x, y, 2));
        const Vec3 ng(n->second.data[3 * p], n->second.data[3 * p + 1], n->second.data[3 * p + 2]);
        if (nr.norm() < 1e-12 || ng.norm() < 1e-12) continue;
        de += std::abs(f.depth.at(x, y) - gz);
        ne += std::acos(std::clamp(nr.normalized().dot(ng.normalized()), -1.0, 1.0)) * 180 /
              std::numbers::pi;
        ++count;
      }
      if (count > 0) {
        score.depth_abs_error = de / static_cast<double>(count);
        score.normal_angle_deg = ne / static_cast<double>(count);
        depth_sum += *score.depth_abs_error;
        normal_sum += *score.normal_angle_deg;
        ++geometry_views;
      }
    }
    s.mean_psnr += score.psnr / static_cast<double>(test.size());
    s.mean_ssim += score.ssim / static_cast<double>(test.size());
    s.views.push_back(score);
  }
  if (object_views > 0) s.mean_psnr_object = object_sum / static_cast<double>(object_views);
  if (geometry_views > 0) {
    s.mean_depth_abs_error = depth_sum / static_cast<double>(geometry_views);
    s.mean_normal_angle_deg = normal_sum / static_cast<double>(geometry_views);
  }
  std::string csv = "view,psnr,ssim\n";
  Json per_view = Json::array();
  for (const auto& v : s.views) {
    char line[128];
    std::snprintf(line, sizeof line, "%s,%.4f,%.5f\n", v.name.c_str(), v.psnr, v.ssim);
    csv += line;
    Json jv{{"view", v.name}, {"psnr", v.psnr}, {"ssim", v.ssim}};
    if (v.psnr_object) jv["psnr_object"] = *v.psnr_object;
    if (v.depth_abs_error) jv["depth_abs_error"] = *v.depth_abs_error;
    if (v.normal_angle_deg) jv["normal_angle_deg"] = *v.normal_angle_deg;
    per_view.push_back(jv);
  }
  char mean[96];
  std::snprintf(mean, sizeof mean, "mean,%.4f,%.5f\n", s.mean_psnr, s.mean_ssim);
  csv += mean;
  const fs::path dir = run.stage_dir("eval");
  // A lowered SH degree is a diagnostic: its scores go beside the model's own (images_sh0.json).
  std::string stem = o.views == ViewSet::kTest ? "images" : std::string("images_") + set;
  if (degree < model.sh_degree) stem += "_sh" + std::to_string(degree);
  MVGSR_TRY_VOID(write_file_atomic(dir / (stem + ".csv"), csv));
  Json out{{"model", fs::absolute(model_path(run, o.model, o.model_stage)).string()},
           {"views_set", set},
           {"sh_degree", degree},
           {"reference", ref_run ? fs::absolute(o.reference).string() : std::string()},
           {"mean_psnr", s.mean_psnr},
           {"mean_ssim", s.mean_ssim},
           {"views", per_view},
           {"ssim_convention", "scikit-image gaussian_weights sigma 1.5, no sample covariance"}};
  if (s.mean_psnr_object) {
    out["mean_psnr_object"] = *s.mean_psnr_object;
    log::info("{}: PSNR inside the object masks {:.2f} dB ({} views)", ctx.tool,
              *s.mean_psnr_object, object_views);
  }
  if (s.mean_depth_abs_error) {
    out["mean_depth_abs_error"] = *s.mean_depth_abs_error;
    out["mean_normal_angle_deg"] = *s.mean_normal_angle_deg;
    log::info("{}: against the GT maps: mean depth error {:.5f}, normal error {:.2f} deg", ctx.tool,
              *s.mean_depth_abs_error, *s.mean_normal_angle_deg);
  }
  MVGSR_TRY_VOID(write_json(dir / (stem + ".json"), out));
  log::info("{}: {} {} views, mean PSNR {:.2f} dB, SSIM {:.4f} -> {}", ctx.tool, s.views.size(),
            set, s.mean_psnr, s.mean_ssim, (dir / (stem + ".csv")).string());
  return s;
}

Result<EvalGeometrySummary> run_eval_geometry(const EvalGeometryOptions& o,
                                              const ToolContext& ctx) {
  const RunDir run(o.run_dir);
  const fs::path gt_path = o.gt.empty() ? run.scene().gt_mesh_ply() : o.gt;
  const auto pred = MVGSR_TRY(read_mesh(o.mesh));
  const auto gt = MVGSR_TRY(read_mesh(gt_path));
  const auto r = MVGSR_TRY(recon::evaluate_meshes(
      pred, gt, o.spacing,
      {.max_distance = o.max_distance, .f1_threshold = o.f1_threshold, .threads = o.threads}));
  EvalGeometrySummary s{r.accuracy, r.completeness, r.chamfer, r.precision, r.recall, r.f1};
  MVGSR_TRY_VOID(write_json(run.stage_dir("eval") / "geometry.json",
                            Json{{"mesh", fs::absolute(o.mesh).string()},
                                 {"gt", fs::absolute(gt_path).string()},
                                 {"spacing", o.spacing},
                                 {"max_distance", o.max_distance},
                                 {"f1_threshold", o.f1_threshold},
                                 {"accuracy", s.accuracy},
                                 {"completeness", s.completeness},
                                 {"chamfer", s.chamfer},
                                 {"precision", s.precision},
                                 {"recall", s.recall},
                                 {"f1", s.f1}}));
  log::info("{}: accuracy {:.5f} completeness {:.5f} chamfer {:.5f} F1@{} {:.3f}", ctx.tool,
            s.accuracy, s.completeness, s.chamfer, o.f1_threshold, s.f1);
  return s;
}

Result<EvalConsistencySummary> run_eval_consistency(const EvalConsistencyOptions& o,
                                                    const ToolContext& ctx) {
  if (o.neighbors < 1) return fail(ErrorCode::kInvalidArgument, "--neighbors must be >= 1");
  const RunDir run(o.run_dir);
  const Scene scene = MVGSR_TRY(load_scene(run));
  const auto neighbors = MVGSR_TRY(load_neighbors(run, scene));
  const GaussianSet model = MVGSR_TRY(load_model(run, o.model, o.model_stage));
  auto raster = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  // Planar depth (0 where alpha < 0.5) of every view that is a reference or a neighbour.
  std::map<std::size_t, ImageF> depth;
  std::map<std::size_t, ImageF> alpha;
  const auto render = [&](std::size_t vi) -> Result<void> {
    if (depth.count(vi)) return ok();
    splat::ForwardOutput f;
    MVGSR_TRY_VOID(raster->forward(model, scene.views[vi].camera, {.threads = o.threads}, f));
    for (std::size_t p = 0; p < f.depth.pixel_count(); ++p)
      if (f.alpha.data()[p] < 0.5f) f.depth.data()[p] = 0;
    depth[vi] = std::move(f.depth);
    alpha[vi] = std::move(f.alpha);
    return ok();
  };
  std::vector<float> errors;
  std::size_t candidates = 0, failed = 0, pairs = 0;
  for (const ViewIdx ri : scene.indices(Split::kTrain)) {
    const std::size_t r = ri.value();
    const View& v = scene.views[r];
    std::optional<ImageU8> object;
    if (o.object_masks && v.has_object_mask)
      object = MVGSR_TRY(read_view_object_mask(run.scene(), v));
    MVGSR_TRY_VOID(render(r));
    const auto& nbs = neighbors[r];
    for (std::size_t k = 0; k < nbs.size() && static_cast<int>(k) < o.neighbors; ++k) {
      const std::size_t n = nbs[k].value();
      MVGSR_TRY_VOID(render(n));
      const ImageF e = MVGSR_TRY(train::reprojection_error_map(
          v.camera, depth[r], scene.views[n].camera, depth[n], o.threads));
      ++pairs;
      for (int y = 0; y < e.height(); ++y)
        for (int x = 0; x < e.width(); ++x) {
          if (alpha[r].at(x, y) < 0.5f) continue;
          if (object && object->at(x, y) == 0) continue;
          ++candidates;
          const float ev = e.at(x, y);
          if (ev < 0) {
            ++failed;
            continue;
          }
          errors.push_back(ev);
        }
    }
  }
  if (errors.empty())
    return fail(ErrorCode::kInconsistent,
                run.root().string() + ": no training-view pixel could be reprojected into a " +
                    "neighbour (empty model or no neighbours)");
  EvalConsistencySummary s;
  s.pairs = pairs;
  s.pixels = errors.size();
  double sum = 0;
  std::size_t w1 = 0, w05 = 0;
  for (float e : errors) {
    sum += std::min(e, 10.f);
    w1 += e < 1.f;
    w05 += e < 0.5f;
  }
  const auto nn = static_cast<double>(errors.size());
  s.mean_error_px = sum / nn;
  s.within_1px = static_cast<double>(w1) / nn;
  s.within_05px = static_cast<double>(w05) / nn;
  s.unprojectable = static_cast<double>(failed) / static_cast<double>(candidates);
  std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(errors.size() / 2),
                   errors.end());
  s.median_error_px = errors[errors.size() / 2];
  const Json out{{"model", fs::absolute(model_path(run, o.model, o.model_stage)).string()},
                 {"pairs", s.pairs},
                 {"pixels", s.pixels},
                 {"mean_error_px_clamped_10", s.mean_error_px},
                 {"median_error_px", s.median_error_px},
                 {"within_1px", s.within_1px},
                 {"within_0_5px", s.within_05px},
                 {"unprojectable", s.unprojectable},
                 {"neighbors", o.neighbors},
                 {"object_masks", o.object_masks}};
  const fs::path dir = run.stage_dir("eval");
  MVGSR_TRY_VOID(write_json(dir / "consistency.json", out));
  log::info(
      "{}: {} view pairs, {} pixels: forward-backward reprojection error mean {:.3f} px (clamped "
      "at 10), median {:.3f} px, {:.1f} % < 1 px, {:.1f} % unprojectable -> {}",
      ctx.tool, s.pairs, s.pixels, s.mean_error_px, s.median_error_px, 100 * s.within_1px,
      100 * s.unprojectable, (dir / "consistency.json").string());
  return s;
}

}  // namespace mvgsr::tools
