#include "mvgsr/tools/pipeline.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/memory.h"
#include "mvgsr/core/run_dir.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/render_eval.h"
#include "mvgsr/tools/report.h"

namespace mvgsr::tools {

PipelineOptions PipelineOptions::mvgsr_defaults() {
  PipelineOptions o;
  o.coarse.stage = "coarse";
  o.coarse.masks = TrainMasks::kNone;
  o.coarse.train.iterations = 7000;
  o.coarse.train.densify_until = 7000;
  o.coarse.train.mv_weight = 0;  // the coarse model only has to render the static scene
  o.coarse.train.mv_prune = train::MvPrune::kOff;
  // The masks read the distractors the coarse model baked in; the observation trim would remove
  // them (Gaussians that one view sees), and the masks were measured without it.
  o.coarse.train.observe_prune_views = 0;
  o.coarse.train.weight_prune_at = 0;  // (7,000 is its last iteration: skipped anyway)
  o.coarse.checkpoint_every = 1000;
  // A kill loses at most 15 minutes of a stage however slow its iterations (800×600 on two
  // cores: 2,000 final-training iterations take hours).
  o.coarse.checkpoint_minutes = 15;
  o.coarse.snapshot_every = 1000;
  o.coarse.log_every = 50;
  o.masks.model_stage = "coarse";
  o.train.stage = "train";
  o.train.masks = TrainMasks::kMvgsrSam;
  o.train.train.iterations = 30000;
  o.train.train.mv_prune = train::MvPrune::kReset;
  // PGSR's observation trim (off in the trainer's defaults): with masks at 7k it gained 0.64 dB
  // at r = 1.0 (README, DTU-Robust coverage); at 30k on 200×150 it cost 0.2–0.9 dB. Kept on
  // until the masked 400×300 30k A/B is measured.
  o.train.train.observe_prune_views = 2;
  o.train.checkpoint_every = 2000;
  o.train.checkpoint_minutes = 15;
  o.train.snapshot_every = 1000;
  o.train.log_every = 50;
  // The held-out curve of the final training (a few renders per 1,000 iterations; no effect on
  // the model, not in the stage key).
  o.train.eval_every = 1000;
  o.mesh.model_stage = "train";
  return o;
}

void scale_schedule(train::TrainOptions& t, int iterations, std::optional<int> densify_until) {
  const train::TrainOptions d;  // the 30k defaults
  const auto at = [&](int point) {
    return std::max(1, static_cast<int>(static_cast<long long>(point) * iterations / d.iterations));
  };
  t.iterations = iterations;
  t.normal_from_iteration = at(d.normal_from_iteration);
  t.mv_from_iteration = at(d.mv_from_iteration);
  // Half the run (PGSR's 15,000 of 30,000) for short runs, at most the default 3,500.
  t.densify_until = densify_until.value_or(std::min(d.densify_until, std::max(1, iterations / 2)));
  t.opacity_reset_every = at(d.opacity_reset_every);
  t.mv_prune_from = at(d.mv_prune_from);
  t.mv_prune_every = at(d.mv_prune_every);
  // The observation trim: as many per densifying stretch as the 30k schedule's (every 1,000 of
  // 3,500); the weight prune: after densifying by the 30k schedule's gap (3,500 → 7,000), scaled
  // (a 3,000-iteration run: trims at 428, 856, 1,284, the prune at 1,850; before the thirty-ninth
  // session one trim at 1,000 and no prune, 7,000 lying past the run).
  const auto dense = static_cast<long long>(t.densify_until);
  t.observe_prune_every =
      std::max(1, static_cast<int>(dense * d.observe_prune_every / d.densify_until));
  if (t.weight_prune_at > 0)  // 0 stays off
    t.weight_prune_at = t.densify_until + at(d.weight_prune_at - d.densify_until);
}

Result<void> PipelineOptions::validate() const {
  if (input.empty()) return fail(ErrorCode::kInvalidArgument, "no input given");
  if (run_dir.empty()) return fail(ErrorCode::kInvalidArgument, "no run directory given");
  if (coarse.stage == train.stage)
    return fail(ErrorCode::kInvalidArgument, "coarse and final training need different stages");
  // Every stage's options as the stages will see them, before the first stage runs (a bad mask
  // option must not wait for the end of the coarse training).
  TrainToolOptions c = coarse, t = train;
  c.run_dir = t.run_dir = run_dir;
  MVGSR_TRY_VOID_CTX(c.validate(), "coarse training options");
  MVGSR_TRY_VOID_CTX(t.validate(), "final training options");
  if (final_masks == PipelineMasks::kMvgsr) {
    MaskToolOptions m = masks;
    m.run_dir = run_dir;
    m.model_stage = coarse.stage;
    MVGSR_TRY_VOID_CTX(m.validate(), "mask options");
  }
  MeshToolOptions me = mesh;
  me.run_dir = run_dir;
  me.model_stage = train.stage;
  MVGSR_TRY_VOID_CTX(me.validate(), "mesh options");
  return ok();
}

namespace {

/// L_mv's part of a training's stage key.
Json mv_key(const train::TrainOptions& t) {
  Json key = Json::array({t.mv.patch_size, static_cast<int>(t.mv.max_samples)});
  if (t.mv_cached_neighbour_depth) key.push_back(1);
  if (t.mv.sample_share < 1) key.push_back(t.mv.sample_share);
  // The options below change nothing while L_mv is off (the coarse training): they join only
  // when it is on, so that a new default of theirs leaves the coarse stage's key alone.
  // The geometric term alone reads the reprojection threshold too.
  if (t.mv_weight <= 0 && t.mv_geometric_weight <= 0) return key;
  // The sparse patch joins only when on (object form, so it cannot read as another entry).
  if (t.mv.patch_step != 1) key.push_back(Json{{"patch_step", t.mv.patch_step}});
  // Settable on mvgsr run since the thirty-fifth session: joins only when not the default.
  if (t.mv.max_reprojection_error_px != train::MultiViewOptions{}.max_reprojection_error_px)
    key.push_back(Json{{"max_reprojection_error_px", t.mv.max_reprojection_error_px}});
  return key;
}

/// Options that decide a training stage's result (not its logging cadence).
Json train_key(const TrainToolOptions& o) {
  const auto& t = o.train;
  Json key{{"iterations", t.iterations},
           {"seed", t.seed},
           {"masks", static_cast<int>(o.masks)},
           {"mask_dilate_px", o.mask_dilate_px},
           {"ssim_fill_masked", t.ssim_fill_masked},
           {"densify_masked_centres", t.densify_masked_centres},
           {"lr",
            {t.lr_position_init, t.lr_position_final, t.lr_sh_dc, t.lr_sh_rest, t.lr_opacity,
             t.lr_scaling, t.lr_rotation, t.lr_exposure}},
           {"exposure", t.exposure},
           {"spatial_sort", t.spatial_sort},
           {"loss",
            {t.lambda_dssim, t.flatten_weight, t.normal_weight,
             static_cast<double>(t.normal_from_iteration), t.mv_weight, t.mv_geometric_weight,
             static_cast<double>(t.mv_from_iteration)}},
           // The cached neighbour depth joins the key only when on, and the sample share only when
           // below 1, so that keys of runs made before the options existed still match.
           {"mv", mv_key(t)},
           {"mv_prune",
            {static_cast<int>(t.mv_prune), t.mv_prune_views, t.mv_prune_opacity,
             static_cast<double>(t.mv_prune_from), static_cast<double>(t.mv_prune_every)}},
           {"trim", {t.observe_prune_views, t.observe_prune_every, t.observe_transmittance}},
           {"densify", {t.densify_from, t.densify_until, t.densify_every, t.opacity_reset_every}},
           {"densify_thresholds",
            {t.densify.grad_threshold, t.densify.abs_grad_threshold, t.densify.percent_dense,
             t.densify.min_opacity, static_cast<double>(t.densify.max_gaussians)}},
           {"init",
            {static_cast<double>(o.init.random_points), o.init.random_radius,
             static_cast<double>(o.init.background_points), o.init.background_far}},
           {"sh", {t.max_sh_degree, t.sh_increase_every}},
           {"threads", t.threads}};  // results are deterministic per thread count
  // Only when it runs (on, and not in the training's final stretch), so that keys of runs made
  // before the option existed, and of runs too short for it, still match.
  if (t.weight_prune_applies()) key["weight_prune"] = {t.weight_prune_at, t.weight_prune_min};
  if (t.sparse_adam) key["sparse_adam"] = true;  // (settable on mvgsr run since then too)
  // Only when set (forty-first session), so that keys of runs made before it still match.
  if (t.observe_prune_until > 0) key["trim_until"] = t.observe_prune_until;
  // Only with masks (it changes nothing without): since the thirty-seventh session.
  if (o.masks != TrainMasks::kNone) key["counts_skip_masked"] = t.counts_skip_masked;
  return key;
}

/// The GrabCut options of the masks stage's key; the region limit joins only when set, so that
/// keys of runs made before it existed still match.
Json grabcut_key(const GrabCutOptions& g) {
  Json key = Json::array(
      {static_cast<double>(g.iterations), static_cast<double>(g.point_radius), g.box_margin});
  if (g.max_pixels > 0) key.push_back(static_cast<double>(g.max_pixels));
  return key;
}

class Driver {
 public:
  Driver(const PipelineOptions& o, const ToolContext& ctx)
      : o_(o), ctx_(ctx), run_(o.run_dir), record_path_(o.run_dir / "pipeline.json") {}

  Result<PipelineSummary> run() {
    const Stopwatch total;
    MVGSR_TRY_VOID(load_record());
    const bool have_scene = std::filesystem::exists(o_.input / "scene" / "scene.json");
    std::string key;

    // 1. Import (an input that is already a run dir is used as it is).
    if (have_scene) {
      if (std::filesystem::weakly_canonical(o_.input) !=
          std::filesystem::weakly_canonical(o_.run_dir))
        return fail(ErrorCode::kInvalidArgument,
                    o_.input.string() +
                        ": is a run directory; pass it as both input and --run-dir (or pass the "
                        "dataset folder)");
      key = "existing:" + std::to_string(std::filesystem::last_write_time(run_.scene().scene_json())
                                             .time_since_epoch()
                                             .count());
      summary_.stages.push_back({"import", 0, true, "existing run dir"});
    } else {
      ImportOptions io = o_.import;
      io.input = o_.input;
      io.run_dir = o_.run_dir;
      io.threads = o_.threads;
      key = Json{{"input", std::filesystem::absolute(o_.input).string()},
                 {"downscale", io.downscale},
                 {"test_every", io.split.test_every},
                 {"test_offset", io.split.test_offset}}
                .dump();
      MVGSR_TRY_VOID(stage("import", "scene", key, [&]() -> Result<std::string> {
        const auto s = MVGSR_TRY(run_import(io, sub("mvgsr-import")));
        return std::to_string(s.views) + " views " + std::to_string(s.width) + "x" +
               std::to_string(s.height);
      }));
    }

    // 2. Coarse training without masks.
    const bool need_masks = o_.final_masks == PipelineMasks::kMvgsr;
    if (need_masks) {
      TrainToolOptions c = o_.coarse;
      c.run_dir = o_.run_dir;
      c.resume = true;
      key = key + "|" + train_key(c).dump();
      MVGSR_TRY_VOID(stage(c.stage, c.stage, key, [&]() -> Result<std::string> {
        const auto s = MVGSR_TRY(run_train(c, sub("mvgsr-train")));
        carried_ = Carried{s.total_seconds, s.peak_rss_bytes};
        return std::to_string(s.gaussians) + " Gaussians";
      }));
      // 3. Distractor masks from the coarse model.
      MaskToolOptions m = o_.masks;
      m.run_dir = o_.run_dir;
      m.model_stage = c.stage;
      m.threads = o_.threads;
      key = key + "|" +
            Json{{"features", m.features.backend},
                 {"weights", m.features.weights.string()},
                 {"near", m.mv.near_threshold},
                 {"votes", m.mv.min_votes},
                 {"stride", m.mv.stride},
                 {"mv",
                  {m.mv.absolute_cosine ? 1.0 : 0.0, m.mv.min_alpha, m.mv.max_reprojection_error_px,
                   m.mv.max_relative_depth_error,
                   static_cast<double>(static_cast<int>(m.mv.visibility))}},
                 {"segmenter", m.segmenter},
                 {"refine", !m.no_refine},
                 {"points",
                  {m.refine.positive_points, m.refine.negative_points, m.refine.top_k,
                   m.refine.min_votes}},
                 {"growth",
                  {static_cast<double>(m.refine.min_component_px), m.refine.max_growth,
                   static_cast<double>(m.refine.max_roi_expansions)}},
                 {"grabcut", grabcut_key(m.grabcut)},
                 {"empty",
                  {m.empty.enabled ? 1.0 : 0.0, m.empty.max_alpha, m.empty.min_residual,
                   static_cast<double>(m.empty.min_component_px)}},
                 {"veto",
                  {m.veto.enabled ? 1.0 : 0.0, m.veto.max_explained,
                   static_cast<double>(m.veto.close_px), static_cast<double>(m.veto.min_views),
                   m.veto.support_weight}},
                 {"residual",
                  {m.residual.enabled ? 1.0 : 0.0, m.residual.min_residual,
                   static_cast<double>(m.residual.open_px), m.residual.min_area,
                   static_cast<double>(m.residual.sh_degree),
                   m.residual.view_dependent_exempt ? 1.0 : 0.0,
                   m.residual.view_dependent_darker ? 1.0 : 0.0,
                   static_cast<double>(m.residual.agreement_views),
                   m.residual.agreement_max_difference}},
                 {"max_hole", m.max_hole}}
                .dump();
      if (m.refine_residual) key += "|refine_residual";  // a key without it: made without
      MVGSR_TRY_VOID(stage("masks", m.out_stage, key, [&]() -> Result<std::string> {
        const auto s = MVGSR_TRY(run_mask(m, sub("mvgsr-mask")));
        char note[160];
        if (s.has_gt && s.pooled_sam.iou() && s.pooled_mv.iou())
          std::snprintf(note, sizeof note, "IoU Mask_mv %.3f, Mask_sam %.3f (pooled)",
                        *s.pooled_mv.iou(), *s.pooled_sam.iou());
        else
          std::snprintf(note, sizeof note, "%zu views", s.views.size());
        return std::string(note);
      }));
    }

    // 4. Final training with the masks, L_mv and MV-Prune.
    TrainToolOptions t = o_.train;
    t.run_dir = o_.run_dir;
    t.resume = true;
    t.masks = o_.final_masks == PipelineMasks::kMvgsr         ? TrainMasks::kMvgsrSam
              : o_.final_masks == PipelineMasks::kGroundTruth ? TrainMasks::kDistractorGt
                                                              : TrainMasks::kNone;
    const bool have_test_views = !MVGSR_TRY(load_scene(run_)).indices(Split::kTest).empty();
    if (!have_test_views) t.eval_every = 0;  // nothing held out to score
    key = key + "|" + train_key(t).dump();
    MVGSR_TRY_VOID(stage(t.stage, t.stage, key, [&]() -> Result<std::string> {
      const auto s = MVGSR_TRY(run_train(t, sub("mvgsr-train")));
      carried_ = Carried{s.total_seconds, s.peak_rss_bytes};
      return std::to_string(s.gaussians) + " Gaussians";
    }));
    const std::string train_key_str = key;

    // 5. Mesh.
    MeshToolOptions me = o_.mesh;
    me.run_dir = o_.run_dir;
    me.model_stage = t.stage;
    me.threads = o_.threads;
    key = train_key_str + "|" +
          Json{{"voxel", me.voxel},           {"trunc", me.sdf_trunc},
               {"depth", me.depth_trunc},     {"alpha", me.min_alpha},
               {"components", me.components}, {"object_masks", me.object_masks},
               {"all", me.all_views}}
              .dump();
    MVGSR_TRY_VOID(stage("mesh", me.out_stage, key, [&]() -> Result<std::string> {
      const auto s = MVGSR_TRY(run_mesh(me, sub("mvgsr-mesh")));
      return std::to_string(s.faces) + " faces";
    }));

    // 6. Test renders and image metrics (cheap: always rerun; skipped when the split holds no
    // test view), geometry when a GT mesh exists.
    if (!have_test_views) {
      log::warn("{}: the scene has no test views: no test renders or image metrics", ctx_.tool);
      summary_.stages.push_back({"eval", 0, false, "no test views", 0});
    } else {
      const Stopwatch sw;
      reset_peak_rss();
      RenderToolOptions ro;
      ro.run_dir = o_.run_dir;
      ro.model_stage = t.stage;
      ro.threads = o_.threads;
      MVGSR_TRY_VOID(run_render(ro, sub("mvgsr-render")));
      EvalImagesOptions eo;
      eo.run_dir = o_.run_dir;
      eo.model_stage = t.stage;
      eo.threads = o_.threads;
      const auto e = MVGSR_TRY(run_eval_images(eo, sub("mvgsr-eval")));
      summary_.test_psnr = e.mean_psnr;
      summary_.test_ssim = e.mean_ssim;
      char note[160];
      std::snprintf(note, sizeof note, "test PSNR %.2f dB, SSIM %.4f", e.mean_psnr, e.mean_ssim);
      std::string n = note;
      if (const auto clean = clean_source_run()) {
        eo.views = ViewSet::kTrain;
        eo.reference = *clean;
        const auto c = MVGSR_TRY(run_eval_images(eo, sub("mvgsr-eval")));
        summary_.train_clean_psnr = c.mean_psnr;
        summary_.train_clean_ssim = c.mean_ssim;
        std::snprintf(note, sizeof note, "; training views vs clean photos %.2f dB", c.mean_psnr);
        n += note;
      }
      if (std::filesystem::exists(run_.scene().gt_mesh_ply())) {
        EvalGeometryOptions go;
        go.run_dir = o_.run_dir;
        go.mesh = run_.stage_dir(me.out_stage) / "mesh.ply";
        go.threads = o_.threads;
        const auto g = MVGSR_TRY(run_eval_geometry(go, sub("mvgsr-eval")));
        std::snprintf(note, sizeof note, "; Chamfer %.5f, F1 %.3f", g.chamfer, g.f1);
        n += note;
      }
      summary_.stages.push_back({"eval", sw.seconds(), false, n, note_peak()});
    }

    // 7. Report (optional: a missing web bundle only warns).
    if (o_.report) {
      const Stopwatch sw;
      reset_peak_rss();
      ReportOptions rep;
      rep.run_dir = o_.run_dir;
      rep.web_dirs = o_.web_dirs;
      auto r = run_report(rep, sub("mvgsr-report"));
      if (r) {
        summary_.report = r->html;
        summary_.stages.push_back({"report", sw.seconds(), false, r->html.string(), note_peak()});
      } else {
        log::warn("{}: no report: {}", ctx_.tool, r.error().what());
        summary_.stages.push_back(
            {"report", sw.seconds(), false, "not written (see warning)", note_peak()});
      }
    }
    summary_.seconds = total.seconds();
    return summary_;
  }

 private:
  /// The run dir a robustified scene (one with injected-distractor masks) was made from: its
  /// scene manifest's one input, when that still holds a scene.
  [[nodiscard]] std::optional<std::filesystem::path> clean_source_run() const {
    if (!std::filesystem::is_directory(run_.scene().masks_dir(MaskKind::kDistractorGt)))
      return std::nullopt;
    const auto m = read_manifest(run_, "scene");
    if (!m || m->inputs.size() != 1) return std::nullopt;
    const std::filesystem::path scene_dir = m->inputs.front();
    if (!std::filesystem::exists(scene_dir / "scene.json")) return std::nullopt;
    return scene_dir.parent_path();
  }

  /// This stage's peak resident memory, folded into the invocation's.
  std::size_t note_peak() {
    const std::size_t peak = peak_rss_since_reset_bytes();
    summary_.peak_rss_bytes = std::max(summary_.peak_rss_bytes, peak);
    return peak;
  }

  ToolContext sub(const char* tool) const {
    ToolContext c = ctx_;
    c.tool = tool;
    return c;
  }

  Result<void> load_record() {
    if (!std::filesystem::exists(record_path_)) return ok();
    const auto text = MVGSR_TRY(read_file_text(record_path_));
    record_ = Json::parse(text, nullptr, false);
    if (record_.is_discarded() || !record_.is_object())
      return fail(ErrorCode::kParse, record_path_.string() + ": not a JSON object");
    return ok();
  }

  Result<void> save_record() { return write_file_atomic(record_path_, record_.dump(2) + "\n"); }

  /// Runs `body` unless the stage finished before with the same key (its manifest present).
  template <typename Body>
  Result<void> stage(const std::string& name, const std::string& folder, const std::string& key,
                     Body&& body) {
    const bool finished = read_manifest(run_, folder).has_value();
    if (finished && record_.contains(name) && json_value_or(record_[name], "key", "") == key &&
        json_value_or(record_[name], "finished", false)) {
      summary_.stages.push_back({name, json_value_or(record_[name], "seconds", 0.0), true,
                                 json_value_or(record_[name], "note", ""),
                                 json_value_or(record_[name], "peak_rss_bytes", std::size_t{0})});
      log::info("{}: {} is up to date (skipped)", ctx_.tool, name);
      return ok();
    }
    if (!record_.contains(name) || json_value_or(record_[name], "key", "") != key) {
      // Options changed, or the checkpoints are another invocation's (a standalone
      // mvgsr-train into the same folder, killed): they must not be resumed under this key.
      std::error_code ec;
      std::filesystem::remove_all(run_.stage_dir(folder) / "checkpoints", ec);
    }
    record_[name] = Json{{"key", key}, {"finished", false}};
    MVGSR_TRY_VOID(save_record());
    log::info("{}: stage {}", ctx_.tool, name);
    const Stopwatch sw;
    reset_peak_rss();
    carried_.reset();
    const std::string note = MVGSR_TRY_CTX(body(), "stage " + name);
    // A resumed training reports its time and peak over all its invocations.
    const double s = carried_ ? carried_->seconds : sw.seconds();
    std::size_t peak = note_peak();
    if (carried_) peak = std::max(peak, carried_->peak_rss_bytes);
    summary_.peak_rss_bytes = std::max(summary_.peak_rss_bytes, peak);
    carried_.reset();
    const double unix_s =
        std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
    record_[name] = Json{{"key", key},   {"finished", true},       {"seconds", s},
                         {"note", note}, {"peak_rss_bytes", peak}, {"finished_unix", unix_s}};
    MVGSR_TRY_VOID(save_record());
    finished_any_ = true;
    summary_.stages.push_back({name, s, false, note, peak});
    return ok();
  }

  const PipelineOptions& o_;
  const ToolContext& ctx_;
  RunDir run_;
  std::filesystem::path record_path_;
  Json record_ = Json::object();
  PipelineSummary summary_;
  /// Set by a stage body whose figures span earlier invocations (a resumed training).
  struct Carried {
    double seconds = 0;
    std::size_t peak_rss_bytes = 0;
  };
  std::optional<Carried> carried_;
  bool finished_any_ = false;

 public:
  /// Whether a stage finished in this invocation (its outputs are worth keeping on a failure).
  [[nodiscard]] bool finished_any() const { return finished_any_; }
};

}  // namespace

Result<PipelineSummary> run_pipeline(const PipelineOptions& options, const ToolContext& ctx) {
  MVGSR_TRY_VOID(options.validate());
  if (!std::filesystem::exists(options.input))
    return fail(ErrorCode::kNotFound, options.input.string() + ": no such dataset or run dir");
  // A run dir this call created goes again on a failure, unless a stage finished in it: hours
  // of finished stages are kept, and the next invocation resumes after them.
  bool keep = false;
  auto r = remove_new_dir_on_failure(
      options.run_dir,
      [&]() -> Result<PipelineSummary> {
        MVGSR_TRY_VOID(ensure_dir(options.run_dir));
        Driver d(options, ctx);
        auto s = d.run();
        keep = d.finished_any();
        return s;
      },
      [&] { return keep; });
  if (!r && keep)
    log::warn("{}: the finished stages stay in {}; run the same command again to resume", ctx.tool,
              options.run_dir.string());
  return r;
}

std::string format_timings(const PipelineSummary& s) {
  // The paper's runtime table (RTX 4090, DTU scan24): coarse 123 s, render 20 s, features 42 s,
  // Mask_mv 92 s, Mask_sam 90 s, 30k training 2029 s, total 39.9 min.
  const auto paper = [](const std::string& stage) -> std::string {
    if (stage == "coarse") return "123 s";
    if (stage == "masks") return "244 s (render+features+mv+sam)";
    if (stage == "train") return "2029 s";
    return "";
  };
  // Peak memory per stage; the paper gives 4.45 GB for the whole MVGSR run (GPU memory).
  std::string out = "stage        seconds  peak GB  status    paper (RTX 4090, scan24)  note\n";
  char line[512];
  for (const auto& st : s.stages) {
    std::snprintf(line, sizeof line, "%-12s %7.1f  %7.2f  %-8s  %-24s  %s\n", st.stage.c_str(),
                  st.seconds, static_cast<double>(st.peak_rss_bytes) / 1e9,
                  st.skipped ? "skipped" : "ran", paper(st.stage).c_str(), st.note.c_str());
    out += line;
  }
  // The run's total is the sum of its stages (each as recorded: a skipped stage's time from when
  // it ran, a resumed training's over all its invocations), and its peak the largest stage peak;
  // this invocation's wall time differs when stages were skipped or resumed.
  double stage_sum = 0;
  std::size_t peak = s.peak_rss_bytes;
  for (const auto& st : s.stages) {
    stage_sum += st.seconds;
    peak = std::max(peak, st.peak_rss_bytes);
  }
  std::snprintf(line, sizeof line, "%-12s %7.1f  %7.2f  %-8s  %-24s\n", "total", stage_sum,
                static_cast<double>(peak) / 1e9, "", "2394 s (39.9 min), 4.45 GB");
  out += line;
  if (std::abs(stage_sum - s.seconds) > 1.0) {
    std::snprintf(line, sizeof line, "(this invocation: %.1f s; the rest ran earlier)\n",
                  s.seconds);
    out += line;
  }
  return out;
}

}  // namespace mvgsr::tools
