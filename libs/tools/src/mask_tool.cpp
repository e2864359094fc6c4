#include "mvgsr/tools/mask_tool.h"

#include <cstdio>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/core/progress.h"
#include "mvgsr/core/random.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/tools/import.h"

namespace mvgsr::tools {

Result<void> MaskToolOptions::validate() const {
  MVGSR_TRY_VOID(
      validate_stage_folders(run_dir, out_stage, model_stage, model, "the masks", "mvgsr-mask"));
  if (threads < 0) return fail(ErrorCode::kInvalidArgument, "--threads must be >= 0");
  MVGSR_TRY_VOID_CTX(features.validate(), "feature options");
  MVGSR_TRY_VOID_CTX(mv.validate(), "Mask_mv options");
  MVGSR_TRY_VOID_CTX(refine.validate(), "refinement options");
  MVGSR_TRY_VOID_CTX(empty.validate(), "empty-space options");
  MVGSR_TRY_VOID_CTX(veto.validate(), "render veto options");
  MVGSR_TRY_VOID_CTX(residual.validate(), "Mask_res options");
  if (!(max_hole >= 0 && max_hole <= 1))
    return fail(ErrorCode::kInvalidArgument, "--max-hole must be in [0, 1]");
  MVGSR_TRY_VOID_CTX(grabcut.validate(), "grabcut options");
  return ok();
}

namespace {

Json optional_json(const std::optional<double>& v) {
  return v ? Json(*v) : Json(nullptr);
}

Json score_json(const MaskScore& s) {
  return {{"pixels", s.predicted},
          {"gt_pixels", s.truth},
          {"intersection", s.intersection},
          {"precision", optional_json(s.precision())},
          {"recall", optional_json(s.recall())},
          {"iou", optional_json(s.iou())},
          {"missed_far_px", s.missed_far},
          {"largest_missed_region_px", s.largest_miss}};
}

Json means_json(const MaskSummary::Means& m) {
  return {{"precision", optional_json(m.precision)},
          {"recall", optional_json(m.recall)},
          {"iou", optional_json(m.iou)}};
}

/// Mean of each metric over the scores where it is defined.
MaskSummary::Means mean_of(const std::vector<MaskScore>& scores) {
  const auto mean = [&](auto metric) -> std::optional<double> {
    double sum = 0;
    std::size_t n = 0;
    for (const MaskScore& s : scores)
      if (const auto v = metric(s)) sum += *v, ++n;
    if (n == 0) return std::nullopt;
    return sum / static_cast<double>(n);
  };
  return {mean([](const MaskScore& s) { return s.precision(); }),
          mean([](const MaskScore& s) { return s.recall(); }),
          mean([](const MaskScore& s) { return s.iou(); })};
}

std::size_t count_set(const ImageU8& m) {
  std::size_t n = 0;
  for (const auto v : m.data()) n += v != 0;
  return n;
}

/// What phase 1 keeps of every training view.
struct ViewData {
  ImageF image;                   ///< the real photo (Mask_res's photo agreement; else empty)
  ImageF depth;                   ///< rendered planar depth
  features::FeatureMap rendered;  ///< features of the render
  features::FeatureMap photo;     ///< features of the real photo
};

}  // namespace

Result<MaskSummary> run_mask(const MaskToolOptions& o, const ToolContext& ctx,
                             features::FeatureExtractor& extractor, PromptSegmenter& segmenter) {
  MVGSR_TRY_VOID(o.validate());
  const Stopwatch timer;
  const RunDir run(o.run_dir);
  const Scene scene = MVGSR_TRY(load_scene(run));
  const fs::path model_file = model_path(run, o.model, o.model_stage);
  std::error_code ec;
  if (!fs::exists(model_file, ec))
    return fail(ErrorCode::kNotFound, model_file.string() +
                                          ": no coarse model (train one first: mvgsr-train " +
                                          o.run_dir.string() + " --stage " + o.model_stage +
                                          " --masks none --iterations 7000, or pass "
                                          "--model)");
  const GaussianSet model =
      MVGSR_TRY_CTX(read_gaussian_ply(model_file), "reading the coarse model");
  // An empty model renders black with alpha 0 everywhere: Mask_empty and Mask_res would mark
  // every bright pixel of every view as a distractor.
  if (model.size() == 0)
    return fail(ErrorCode::kInvalidArgument, model_file.string() + ": the model has no Gaussians");
  const auto train_idx = scene.indices(Split::kTrain);
  if (train_idx.empty())
    return fail(ErrorCode::kInvalidArgument,
                run.scene().scene_json().string() + ": no training views");
  const auto neighbors = MVGSR_TRY(load_neighbors(run, scene));
  std::vector<std::optional<std::size_t>> position(scene.views.size());
  for (std::size_t k = 0; k < train_idx.size(); ++k) position[train_idx[k].value()] = k;
  MaskMvOptions mv_options = o.mv;
  if (mv_options.threads == 0) mv_options.threads = o.threads;
  const std::size_t n_views = train_idx.size();
  MaskSummary sum;
  sum.feature_backend = extractor.name();
  sum.segmenter = o.no_refine ? "none" : segmenter.name();
  log::info(
      "{}: {} training views, {} Gaussians from {}; features {}, delta_near {} ({}), min votes "
      "{}, visibility {} {}, stride {}; refinement {} ({} positive / {} negative points, top {}, "
      ">= {} votes)",
      ctx.tool, n_views, model.size(), model_file.string(), sum.feature_backend,
      mv_options.near_threshold, mv_options.absolute_cosine ? "|cos|" : "cos", mv_options.min_votes,
      mv_options.visibility == Visibility::kReprojection ? "reprojection <=" : "depth <=",
      mv_options.visibility == Visibility::kReprojection ? mv_options.max_reprojection_error_px
                                                         : mv_options.max_relative_depth_error,
      mv_options.stride, sum.segmenter, o.refine.positive_points, o.refine.negative_points,
      o.refine.top_k, o.refine.min_votes);

  auto raster = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  // The render veto and Mask_res compare each photo with a render of the multi-view supported
  // Gaussians (min_views > 1), or with the model's own render.
  const bool veto = o.veto.enabled && !o.no_refine;
  std::optional<GaussianSet> veto_model;
  if ((veto || o.residual.enabled) && o.veto.min_views > 1) {
    const Stopwatch support_timer;
    std::vector<Camera> cameras;
    cameras.reserve(n_views);
    for (const ViewIdx i : train_idx) cameras.push_back(scene.view(i).camera);
    veto_model = MVGSR_TRY_CTX(multiview_supported(*raster, model, cameras, o.veto, o.threads),
                               "the multi-view supported Gaussians of the render veto");
    sum.veto_gaussians = veto_model->size();
    sum.render_s += support_timer.seconds();
    log::info(
        "{}: render veto and Mask_res against {} of {} Gaussians (blend weight > {} in >= {} "
        "views)",
        ctx.tool, veto_model->size(), model.size(), o.veto.support_weight, o.veto.min_views);
  }
  Progress progress("masks", 3 * n_views,
                    {.jsonl_path = run.progress_jsonl(), .style = ctx.progress_style});
  // Phase 1: every training view rendered once; features of its render and of its photo.
  std::vector<ViewData> data(n_views);
  splat::ForwardOutput f;
  for (std::size_t k = 0; k < n_views; ++k) {
    const View& v = scene.view(train_idx[k]);
    const ImageF photo = MVGSR_TRY(read_image(run.scene().image(v.name))).rgb;
    if (photo.width() != v.camera.intrinsics.width || photo.height() != v.camera.intrinsics.height)
      return fail(ErrorCode::kInconsistent,
                  run.scene().image(v.name).string() + ": the image size differs from scene.json");
    const Stopwatch render_timer;
    MVGSR_TRY_VOID_CTX(raster->forward(model, v.camera, {.threads = o.threads}, f),
                       "rendering view " + v.name);
    sum.render_s += render_timer.seconds();
    const Stopwatch feature_timer;
    data[k].rendered =
        MVGSR_TRY_CTX(extractor.extract(f.rgb), "features of the render of " + v.name);
    data[k].photo = MVGSR_TRY_CTX(extractor.extract(photo), "features of photo " + v.name);
    sum.features_s += feature_timer.seconds();
    data[k].depth = f.depth;
    if (o.residual.enabled && o.residual.agreement_views > 0) data[k].image = photo;
    progress.update(k + 1, "features " + v.name);
  }

  const fs::path out_dir = run.stage_dir(o.out_stage);
  auto staging = MVGSR_TRY(StagingDir::create(out_dir));
  for (const char* sub : {"mv", "sam", "empty", "res", "overlay"})
    MVGSR_TRY_VOID(ensure_dir(staging.path() / sub));
  // Phase 2: Mask_mv and Mask_empty of every reference view.
  std::vector<ImageU8> mv_masks(n_views), surface_masks(n_views), empty_masks(n_views),
      veto_keep(n_views), res_masks(n_views);
  sum.views.resize(n_views);
  for (std::size_t k = 0; k < n_views; ++k) {
    const View& v = scene.view(train_idx[k]);
    MaskViewResult& vr = sum.views[k];
    vr.view = v.name;
    const Stopwatch render_timer;
    MVGSR_TRY_VOID_CTX(raster->forward(model, v.camera, {.threads = o.threads}, f),
                       "rendering view " + v.name);
    sum.render_s += render_timer.seconds();
    std::vector<MaskNeighbour> nbs;
    std::vector<PhotoNeighbour> photo_nbs;
    for (const ViewIdx nb : neighbors[train_idx[k].value()]) {
      const auto pos = position[nb.value()];
      if (!pos || *pos == k) continue;
      nbs.push_back({scene.view(nb).camera, data[*pos].rendered, data[*pos].depth});
      if (!data[*pos].image.empty()) photo_nbs.push_back({scene.view(nb).camera, data[*pos].image});
    }
    vr.neighbours = nbs.size();
    const Stopwatch mv_timer;
    MaskMvResult mv = MVGSR_TRY_CTX(multiview_mask({v.camera, data[k].photo, f}, nbs, mv_options),
                                    "Mask_mv of " + v.name);
    sum.mv_s += mv_timer.seconds();
    vr.surface = mv.surface;
    vr.inside_pairs = mv.inside_pairs;
    vr.visible_pairs = mv.visible_pairs;
    vr.flagged_pairs = mv.flagged_pairs;
    vr.mean_similarity = mv.mean_similarity;
    vr.mv_pixels = count_set(mv.mask);
    log::debug(
        "{}: view {}: {} surface px, pairs inside {} visible {} flagged {}, mean similarity {:.3f}",
        ctx.tool, v.name, mv.surface, mv.inside_pairs, mv.visible_pairs, mv.flagged_pairs,
        mv.mean_similarity);
    mv_masks[k] = std::move(mv.mask);
    surface_masks[k] = std::move(mv.surface_mask);
    {
      // Phase 1 kept the photo when the photo agreement needs it; otherwise it is read again.
      ImageF reread;
      if (data[k].image.empty()) reread = MVGSR_TRY(read_image(run.scene().image(v.name))).rgb;
      const ImageF& photo = data[k].image.empty() ? reread : data[k].image;
      empty_masks[k] = MVGSR_TRY_CTX(empty_space_mask(photo, f.rgb, f.alpha, o.empty),
                                     "Mask_empty of " + v.name);
      vr.empty_pixels = count_set(empty_masks[k]);
      splat::ForwardOutput fv;
      if (veto_model) {
        const Stopwatch veto_timer;
        MVGSR_TRY_VOID_CTX(raster->forward(*veto_model, v.camera, {.threads = o.threads}, fv),
                           "rendering view " + v.name + " for the render veto");
        sum.render_s += veto_timer.seconds();
      }
      const ImageF& supported = veto_model ? fv.rgb : f.rgb;
      if (veto)
        veto_keep[k] =
            MVGSR_TRY_CTX(render_veto_mask(photo, supported, o.veto), "render veto of " + v.name);
      // Mask_res compares with the supported Gaussians' colour at its own SH degree (0 by
      // default: without the view-dependent bands that paint distractors onto the scene).
      const GaussianSet& res_model = veto_model ? *veto_model : model;
      const int res_degree = std::min(o.residual.sh_degree, res_model.sh_degree);
      const bool own_render = o.residual.enabled && res_degree < res_model.sh_degree;
      splat::ForwardOutput fr;
      if (own_render) {
        const Stopwatch res_timer;
        MVGSR_TRY_VOID_CTX(
            raster->forward(res_model, v.camera,
                            {.sh_degree = res_degree, .threads = o.threads, .geometry = false}, fr),
            "rendering view " + v.name + " for Mask_res");
        sum.render_s += res_timer.seconds();
      }
      // What the neighbours' photos agree on at the supported model's depth is static scene.
      std::optional<ImageU8> agreement;
      if (o.residual.enabled && o.residual.agreement_views > 0)
        agreement = MVGSR_TRY_CTX(
            photo_agreement(v.camera, photo, veto_model ? fv.depth : f.depth, photo_nbs,
                            o.residual.agreement_max_difference, o.threads),
            "photo agreement of " + v.name);
      res_masks[k] = MVGSR_TRY_CTX(
          residual_mask(photo, own_render ? fr.rgb : supported, o.residual,
                        own_render ? &supported : nullptr, agreement ? &*agreement : nullptr),
          "Mask_res of " + v.name);
      vr.res_pixels = count_set(res_masks[k]);
    }
    progress.update(n_views + k + 1, "Mask_mv " + v.name,
                    Json{{"view", v.name}, {"mv_pixels", vr.mv_pixels}});
  }
  // The features go; the photos the agreement kept serve phase 3 too.
  std::vector<ImageF> photos(n_views);
  for (std::size_t k = 0; k < n_views; ++k) photos[k] = std::move(data[k].image);
  data.clear();

  // Phase 3: refinement, GT scores and files; parallel over views when the segmenter allows.
  const int refine_threads = o.no_refine || segmenter.concurrent() ? o.threads : 1;
  std::vector<double> write_s(n_views, 0.0);
  const Stopwatch sam_timer;
  MVGSR_TRY_VOID(parallel_try_for(
      static_cast<std::int64_t>(n_views), refine_threads,
      [&](std::int64_t i) -> Result<void> {
        const auto k = static_cast<std::size_t>(i);
        const View& v = scene.view(train_idx[k]);
        MaskViewResult& vr = sum.views[k];
        const ImageU8& mv = mv_masks[k];
        ImageF reread;
        if (photos[k].empty()) reread = MVGSR_TRY(read_image(run.scene().image(v.name))).rgb;
        const ImageF& photo = photos[k].empty() ? reread : photos[k];
        ComposeOptions co{.refine = !o.no_refine,
                          .refine_residual = o.refine_residual,
                          .refine_options = o.refine};
        co.refine_options.seed = Rng::mix(o.refine.seed ^ Rng::mix(k));
        auto composed = MVGSR_TRY_CTX(
            compose_mask_sam(photo,
                             {mv, res_masks[k], empty_masks[k], veto ? &veto_keep[k] : nullptr},
                             segmenter, co),
            "refining the mask of " + v.name);
        vr.components = composed.components;
        vr.refined = composed.refined;
        vr.vetoed_pixels = composed.vetoed_pixels;
        ImageU8 sam = std::move(composed.sam);
        const ImageU8 vetoed = std::move(composed.vetoed);
        vr.filled_pixels = fill_holes(sam, o.max_hole);
        vr.sam_pixels = count_set(sam);
        if (v.has_distractor_gt) {
          const fs::path gt_path = run.scene().mask(MaskKind::kDistractorGt, v.name);
          const ImageU8 gt = MVGSR_TRY(read_mask(gt_path));
          if (gt.width() != mv.width() || gt.height() != mv.height())
            return fail(ErrorCode::kInconsistent,
                        gt_path.string() + ": the GT mask's size differs from the image");
          vr.mv = score_mask(mv, gt);
          vr.sam = score_mask(sam, gt);
          vr.empty = score_mask(empty_masks[k], gt);
          vr.res = score_mask(res_masks[k], gt);
          vr.gt_on_surface = score_mask(surface_masks[k], gt).intersection;
        }
        const Stopwatch write_timer;
        MVGSR_TRY_VOID(write_mask(staging.path() / "mv" / (v.name + ".png"), mv));
        MVGSR_TRY_VOID(write_mask(staging.path() / "sam" / (v.name + ".png"), sam));
        MVGSR_TRY_VOID(write_mask(staging.path() / "empty" / (v.name + ".png"), empty_masks[k]));
        MVGSR_TRY_VOID(write_mask(staging.path() / "res" / (v.name + ".png"), res_masks[k]));
        MVGSR_TRY_VOID(write_image(staging.path() / "overlay" / (v.name + ".png"),
                                   mask_overlay(photo, mv, sam, vetoed)));
        write_s[k] = write_timer.seconds();
        return ok();
      },
      [&](std::size_t done, std::int64_t i) {
        const MaskViewResult& vr = sum.views[static_cast<std::size_t>(i)];
        Json fields{{"view", vr.view}, {"sam_pixels", vr.sam_pixels}};
        if (vr.mv) {
          fields["mv_iou"] = optional_json(vr.mv->iou());
          fields["sam_iou"] = optional_json(vr.sam->iou());
        }
        progress.update(2 * n_views + done, "Mask_sam " + vr.view, fields);
      }));
  sum.sam_s = sam_timer.seconds();
  std::vector<MaskScore> mv_scores, sam_scores;
  for (std::size_t k = 0; k < n_views; ++k) {
    const MaskViewResult& vr = sum.views[k];
    sum.write_s += write_s[k];
    if (!vr.mv) continue;
    mv_scores.push_back(*vr.mv);
    sam_scores.push_back(*vr.sam);
    sum.pooled_mv += *vr.mv;
    sum.pooled_sam += *vr.sam;
    sum.pooled_empty += *vr.empty;
    sum.pooled_res += *vr.res;
    sum.gt_on_surface += vr.gt_on_surface;
  }
  std::size_t surface = 0, pixels = 0;
  for (std::size_t k = 0; k < n_views; ++k) {
    surface += sum.views[k].surface;
    pixels += scene.view(train_idx[k]).camera.intrinsics.width *
              static_cast<std::size_t>(scene.view(train_idx[k]).camera.intrinsics.height);
  }
  if (surface == 0)
    return fail(ErrorCode::kInvalidArgument,
                model_file.string() + ": the model renders no surface (alpha >= " +
                    std::to_string(mv_options.min_alpha) +
                    ") in any training view: the masks would mark every bright pixel (a model "
                    "right after an opacity reset, or of another scene?)");
  if (surface * 20 < pixels / static_cast<std::size_t>(mv_options.stride * mv_options.stride))
    log::warn(
        "{}: the model renders alpha >= {} on only {:.1f} % of the pixels: Mask_mv can only mark "
        "pixels on rendered surfaces (is {} a model right after an opacity reset?)",
        ctx.tool, mv_options.min_alpha,
        100.0 * static_cast<double>(surface) * mv_options.stride * mv_options.stride /
            static_cast<double>(pixels),
        model_file.string());
  sum.has_gt = !mv_scores.empty();
  sum.mean_mv = mean_of(mv_scores);
  sum.mean_sam = mean_of(sam_scores);

  Json per_view = Json::array();
  for (const MaskViewResult& vr : sum.views) {
    Json j{{"view", vr.view},
           {"neighbours", vr.neighbours},
           {"mv_pixels", vr.mv_pixels},
           {"sam_pixels", vr.sam_pixels},
           {"empty_pixels", vr.empty_pixels},
           {"res_pixels", vr.res_pixels},
           {"vetoed_pixels", vr.vetoed_pixels},
           {"filled_pixels", vr.filled_pixels},
           {"components", vr.components},
           {"refined", vr.refined},
           {"surface_pixels", vr.surface},
           {"pairs_inside", vr.inside_pairs},
           {"pairs_visible", vr.visible_pairs},
           {"pairs_flagged", vr.flagged_pairs},
           {"mean_similarity", vr.mean_similarity}};
    if (vr.mv) j["gt_on_surface"] = vr.gt_on_surface;
    if (vr.mv) {
      j["mv"] = score_json(*vr.mv);
      j["sam"] = score_json(*vr.sam);
      j["empty"] = score_json(*vr.empty);
      j["res"] = score_json(*vr.res);
    }
    per_view.push_back(std::move(j));
  }
  Json metrics{{"has_gt", sum.has_gt},
               {"gt", "scene/masks/distractor_gt"},
               {"definition",
                "precision = |M & GT| / |M|, recall = |M & GT| / |GT|, IoU = |M & GT| / |M | GT|; "
                "mean = over views where defined (null: undefined), pooled = over all pixels"},
               {"views", per_view}};
  if (sum.has_gt) {
    metrics["mean"] = {{"mv", means_json(sum.mean_mv)}, {"sam", means_json(sum.mean_sam)}};
    metrics["pooled"] = {{"mv", score_json(sum.pooled_mv)},
                         {"sam", score_json(sum.pooled_sam)},
                         {"empty", score_json(sum.pooled_empty)},
                         {"res", score_json(sum.pooled_res)},
                         {"gt_on_surface", sum.gt_on_surface}};
  }
  MVGSR_TRY_VOID(write_json(staging.path() / "metrics.json", metrics));

  sum.seconds = timer.seconds();
  Manifest m;
  m.stage = o.out_stage;
  m.tool = ctx.tool;
  m.argv = ctx.argv;
  m.inputs = {fs::absolute(model_file).string(), "scene/scene.json", "scene/neighbors.json"};
  m.outputs = {o.out_stage + "/mv/",  o.out_stage + "/sam/",     o.out_stage + "/empty/",
               o.out_stage + "/res/", o.out_stage + "/overlay/", o.out_stage + "/metrics.json"};
  const auto& mo = mv_options;
  m.options = {
      {"features",
       {{"backend", o.features.backend},
        {"weights", o.features.weights.string()},
        {"long_side", o.features.long_side},
        {"extractor", sum.feature_backend}}},
      {"mv",
       {{"near_threshold", mo.near_threshold},
        {"absolute_cosine", mo.absolute_cosine},
        {"min_votes", mo.min_votes},
        {"min_alpha", mo.min_alpha},
        {"visibility", mo.visibility == Visibility::kReprojection ? "reprojection" : "depth"},
        {"max_reprojection_error_px", mo.max_reprojection_error_px},
        {"max_relative_depth_error", mo.max_relative_depth_error},
        {"stride", mo.stride}}},
      {"refine",
       {{"segmenter", sum.segmenter},
        {"positive_points", o.refine.positive_points},
        {"negative_points", o.refine.negative_points},
        {"top_k", o.refine.top_k},
        {"min_votes", o.refine.min_votes},
        {"min_component_px", o.refine.min_component_px},
        {"max_growth", o.refine.max_growth},
        {"max_roi_expansions", o.refine.max_roi_expansions},
        {"seed", o.refine.seed},
        {"grabcut_iterations", o.grabcut.iterations},
        {"grabcut_point_radius", o.grabcut.point_radius},
        {"grabcut_box_margin", o.grabcut.box_margin},
        {"grabcut_max_pixels", o.grabcut.max_pixels}}},
      {"empty",
       {{"enabled", o.empty.enabled},
        {"max_alpha", o.empty.max_alpha},
        {"min_residual", o.empty.min_residual},
        {"min_component_px", o.empty.min_component_px}}},
      {"veto",
       {{"enabled", o.veto.enabled},
        {"max_explained", o.veto.max_explained},
        {"close_px", o.veto.close_px},
        {"min_views", o.veto.min_views},
        {"support_weight", o.veto.support_weight}}},
      {"residual",
       {{"enabled", o.residual.enabled},
        {"min_residual", o.residual.min_residual},
        {"open_px", o.residual.open_px},
        {"min_area", o.residual.min_area},
        {"sh_degree", o.residual.sh_degree},
        {"view_dependent_exempt", o.residual.view_dependent_exempt},
        {"view_dependent_darker", o.residual.view_dependent_darker},
        {"agreement_views", o.residual.agreement_views},
        {"agreement_max_difference", o.residual.agreement_max_difference}}},
      {"max_hole", o.max_hole},
      {"refine_residual", o.refine_residual},
      {"render_background", "black"}};
  std::size_t mv_total = 0, sam_total = 0, vetoed_total = 0;
  for (const auto& vr : sum.views)
    mv_total += vr.mv_pixels, sam_total += vr.sam_pixels, vetoed_total += vr.vetoed_pixels;
  m.summary = {{"views", sum.views.size()},
               {"mv_pixels", mv_total},
               {"sam_pixels", sam_total},
               {"has_gt", sum.has_gt},
               {"render_s", sum.render_s},
               {"features_s", sum.features_s},
               {"mv_s", sum.mv_s},
               {"sam_s", sum.sam_s},
               {"write_s", sum.write_s},
               {"vetoed_pixels", vetoed_total},
               {"veto_gaussians", sum.veto_gaussians}};
  if (sum.has_gt) {
    m.summary["gt_on_surface"] = sum.gt_on_surface;
    m.summary["pooled_mv"] = score_json(sum.pooled_mv);
    m.summary["pooled_sam"] = score_json(sum.pooled_sam);
    m.summary["pooled_empty"] = score_json(sum.pooled_empty);
    m.summary["pooled_res"] = score_json(sum.pooled_res);
    m.summary["mean_mv"] = means_json(sum.mean_mv);
    m.summary["mean_sam"] = means_json(sum.mean_sam);
  }
  m.elapsed_s = timer.seconds();
  MVGSR_TRY_VOID(write_manifest(staging.path(), m));
  MVGSR_TRY_VOID(staging.commit());
  progress.finish(std::to_string(mv_total) + " Mask_mv / " + std::to_string(sam_total) +
                  " Mask_sam pixels");
  sum.seconds = timer.seconds();
  return sum;
}

std::string format_mask_table(const MaskSummary& s) {
  const auto num = [](const std::optional<double>& v) {
    char b[16];
    if (!v) return std::string("     -");
    std::snprintf(b, sizeof b, "%6.3f", *v);
    return std::string(b);
  };
  std::string out;
  char line[256];
  std::snprintf(line, sizeof line, "%-12s %3s %8s | %8s %6s %6s %6s | %8s %6s %6s %6s\n", "view",
                "nb", "gt_px", "mv_px", "P", "R", "IoU", "sam_px", "P", "R", "IoU");
  out += line;
  for (const auto& v : s.views) {
    const std::string gt = v.mv ? std::to_string(v.mv->truth) : "-";
    std::snprintf(line, sizeof line, "%-12s %3zu %8s | %8zu %s %s %s | %8zu %s %s %s\n",
                  v.view.c_str(), v.neighbours, gt.c_str(), v.mv_pixels,
                  num(v.mv ? v.mv->precision() : std::nullopt).c_str(),
                  num(v.mv ? v.mv->recall() : std::nullopt).c_str(),
                  num(v.mv ? v.mv->iou() : std::nullopt).c_str(), v.sam_pixels,
                  num(v.sam ? v.sam->precision() : std::nullopt).c_str(),
                  num(v.sam ? v.sam->recall() : std::nullopt).c_str(),
                  num(v.sam ? v.sam->iou() : std::nullopt).c_str());
    out += line;
  }
  if (s.has_gt) {
    std::snprintf(line, sizeof line, "%-12s %3s %8s | %8s %s %s %s | %8s %s %s %s\n", "mean", "",
                  "", "", num(s.mean_mv.precision).c_str(), num(s.mean_mv.recall).c_str(),
                  num(s.mean_mv.iou).c_str(), "", num(s.mean_sam.precision).c_str(),
                  num(s.mean_sam.recall).c_str(), num(s.mean_sam.iou).c_str());
    out += line;
    std::snprintf(line, sizeof line, "%-12s %3s %8zu | %8zu %s %s %s | %8zu %s %s %s\n", "pooled",
                  "", s.pooled_mv.truth, s.pooled_mv.predicted,
                  num(s.pooled_mv.precision()).c_str(), num(s.pooled_mv.recall()).c_str(),
                  num(s.pooled_mv.iou()).c_str(), s.pooled_sam.predicted,
                  num(s.pooled_sam.precision()).c_str(), num(s.pooled_sam.recall()).c_str(),
                  num(s.pooled_sam.iou()).c_str());
    out += line;
    const MaskScore& ps = s.pooled_sam;
    std::snprintf(line, sizeof line,
                  "Mask_sam misses %zu GT pixels: %zu of them farther than %.0f px from the mask "
                  "(regions it never reached, not rims); the largest missed region %zu px\n",
                  ps.truth - ps.intersection, ps.missed_far, MaskScore::kMissRimPx,
                  ps.largest_miss);
    out += line;
    std::snprintf(line, sizeof line,
                  "GT pixels on rendered surface (alpha >= min alpha; Mask_mv's reach): %zu of %zu "
                  "(%.1f %%)\n",
                  s.gt_on_surface, s.pooled_mv.truth,
                  s.pooled_mv.truth ? 100.0 * static_cast<double>(s.gt_on_surface) /
                                          static_cast<double>(s.pooled_mv.truth)
                                    : 0.0);
    out += line;
  }
  return out;
}

}  // namespace mvgsr::tools
