#include "mvgsr/tools/train_tool.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <memory>
#include <optional>
#include <span>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/memory.h"
#include "mvgsr/core/progress.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/tools/distractor_masks.h"
#include "mvgsr/tools/import.h"
#include "mvgsr/tools/render_eval.h"

namespace mvgsr::tools {

Result<void> TrainToolOptions::validate() const {
  if (run_dir.empty()) return fail(ErrorCode::kInvalidArgument, "no run directory given");
  if (stage.empty() || stage == "scene")
    return fail(ErrorCode::kInvalidArgument, "stage name must not be empty or 'scene'");
  if (mask_dilate_px < 0) return fail(ErrorCode::kInvalidArgument, "--masks.dilate must be >= 0");
  if (snapshot_every < 0 || checkpoint_every < 0 || log_every < 1 || eval_every < 0 ||
      !(checkpoint_minutes >= 0) || !std::isfinite(checkpoint_minutes))
    return fail(ErrorCode::kInvalidArgument, "bad snapshot/checkpoint/log/eval interval");
  MVGSR_TRY_VOID(train.validate());
  return init.validate();
}

namespace {

fs::path checkpoint_path(const fs::path& dir, int iteration) {
  char name[32];
  std::snprintf(name, sizeof name, "ckpt_%06d.bin", iteration);
  return dir / name;
}

/// The timing record written next to a checkpoint: <ckpt>.json with the training's wall time
/// and peak memory up to that checkpoint, over all invocations.
fs::path checkpoint_record_path(const fs::path& ckpt) {
  fs::path p = ckpt;
  return p.replace_extension(".json");
}

void remove_checkpoint(const fs::path& ckpt) {
  std::error_code ec;
  fs::remove(ckpt, ec);
  fs::remove(checkpoint_record_path(ckpt), ec);
}

std::vector<fs::path> list_checkpoints(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const auto name = e.path().filename().string();
    if (name.starts_with("ckpt_") && name.ends_with(".bin")) out.push_back(e.path());
  }
  // By iteration, not by name: ckpt_%06d sorts by name only up to 999,999.
  const auto iteration_of = [](const fs::path& p) {
    return std::strtoll(p.filename().string().c_str() + 5, nullptr, 10);
  };
  std::sort(out.begin(), out.end(), [&](const fs::path& a, const fs::path& b) {
    return iteration_of(a) < iteration_of(b);
  });
  return out;
}

}  // namespace

Result<std::vector<train::TrainView>> load_train_views(const RunDir& run, const Scene& scene,
                                                       TrainMasks masks, int dilate_px) {
  std::vector<train::TrainView> views;
  for (const auto idx : scene.indices(Split::kTrain)) {
    const View& v = scene.view(idx);
    train::TrainView tv;
    tv.camera = v.camera;
    tv.image = MVGSR_TRY(read_view_photo(run.scene(), v));
    const auto size_text = [](int w, int h) { return std::to_string(w) + "x" + std::to_string(h); };
    std::optional<fs::path> mask;
    if (masks == TrainMasks::kMvgsrSam || masks == TrainMasks::kMvgsrMv) {
      mask = run.root() / "masks" / (masks == TrainMasks::kMvgsrSam ? "sam" : "mv") /
             (v.name + ".png");
      if (!fs::exists(*mask))
        return fail(ErrorCode::kNotFound, mask->string() + ": no distractor mask for view " +
                                              v.name + " (run mvgsr-mask)");
    }
    std::optional<MaskKind> kind;
    if (masks == TrainMasks::kIgnore || (masks == TrainMasks::kAuto && v.has_ignore_mask))
      kind = MaskKind::kIgnoreUser;
    if (masks == TrainMasks::kDistractorGt) kind = MaskKind::kDistractorGt;
    if (kind) {
      mask = run.scene().mask(*kind, v.name);
      const bool present = *kind == MaskKind::kIgnoreUser ? v.has_ignore_mask : v.has_distractor_gt;
      if (!present)
        return fail(ErrorCode::kNotFound,
                    mask->string() + ": the scene has no such mask for view " + v.name);
    }
    if (mask) {
      ImageU8 m = MVGSR_TRY(read_mask(*mask));
      if (m.width() != tv.image.width() || m.height() != tv.image.height())
        return fail(ErrorCode::kInconsistent,
                    mask->string() + ": the mask is " + size_text(m.width(), m.height()) +
                        ", its photo " + size_text(tv.image.width(), tv.image.height()));
      tv.ignore_mask = dilate_mask(std::move(m), dilate_px);
    }
    views.push_back(std::move(tv));
  }
  if (views.empty())
    return fail(ErrorCode::kInvalidArgument,
                run.scene().scene_json().string() + ": no training views");
  // Neighbours for the multi-view terms, as positions in the training list (test views never
  // take part in training).
  const auto neighbors = MVGSR_TRY(load_neighbors(run, scene));
  const auto train_idx = scene.indices(Split::kTrain);
  std::vector<std::optional<std::size_t>> position(scene.views.size());
  for (std::size_t k = 0; k < train_idx.size(); ++k) position[train_idx[k].value()] = k;
  for (std::size_t k = 0; k < train_idx.size(); ++k)
    for (const ViewIdx nb : neighbors[train_idx[k].value()])
      if (position[nb.value()]) views[k].neighbors.push_back(*position[nb.value()]);
  return views;
}

namespace {

/// A test view for the held-out evaluation (`eval_every`): its photo and object mask, loaded once.
struct HeldOutView {
  std::string name;
  Camera camera;
  ImageF photo;
  std::optional<ImageU8> object;
};

Result<std::vector<HeldOutView>> load_heldout(const RunDir& run, const Scene& scene) {
  std::vector<HeldOutView> out;
  for (const auto idx : scene.indices(Split::kTest)) {
    const View& v = scene.view(idx);
    HeldOutView h{v.name, v.camera, MVGSR_TRY(read_view_photo(run.scene(), v)), std::nullopt};
    if (v.has_object_mask) h.object = MVGSR_TRY(read_view_object_mask(run.scene(), v));
    out.push_back(std::move(h));
  }
  if (out.empty())
    return fail(ErrorCode::kInvalidArgument,
                run.scene().scene_json().string() +
                    ": --eval-every needs test views to score, and the scene has none");
  return out;
}

/// Mean PSNR / SSIM of `model` over the held-out views, rendered and scored as run_eval_images()
/// does with its defaults (the model's SH degree, black background), and each view's scores.
Result<Json> score_heldout(splat::Rasterizer& raster, const GaussianSet& model,
                           std::span<const HeldOutView> views, int threads, int iteration) {
  splat::ForwardOutput f;
  double psnr_sum = 0, ssim_sum = 0, object_sum = 0;
  std::size_t objects = 0;
  Json per_view = Json::array();
  for (const auto& v : views) {
    MVGSR_TRY_VOID(raster.forward(
        model, v.camera,
        {.background = Eigen::Vector3f::Zero(), .sh_degree = model.sh_degree, .threads = threads},
        f));
    const ViewScore s = score_image({}, f.rgb, v.photo, v.object ? &*v.object : nullptr, threads);
    psnr_sum += s.psnr;
    ssim_sum += s.ssim;
    Json jv{{"view", v.name}, {"psnr", s.psnr}, {"ssim", s.ssim}};
    if (s.psnr_object) {
      object_sum += *s.psnr_object;
      ++objects;
      jv["psnr_object"] = *s.psnr_object;
    }
    per_view.push_back(std::move(jv));
  }
  const auto n = static_cast<double>(views.size());
  Json j{{"iteration", iteration}, {"psnr", psnr_sum / n},      {"ssim", ssim_sum / n},
         {"views", views.size()},  {"gaussians", model.size()}, {"per_view", std::move(per_view)}};
  if (objects > 0) j["psnr_object"] = object_sum / static_cast<double>(objects);
  return j;
}

/// Keeps the lines of <stage>/heldout.jsonl up to `iteration` (a resumed run repeats what the
/// killed one evaluated after its last checkpoint); a fresh run (iteration 0) starts it empty.
/// Returns the last iteration kept (0: none).
Result<int> trim_heldout_log(const fs::path& path, int iteration) {
  if (!fs::exists(path)) return 0;
  std::string kept;
  int last = 0;
  if (iteration > 0) {
    const std::string text = MVGSR_TRY(read_file_text(path));
    std::size_t start = 0;
    while (start < text.size()) {
      std::size_t end = text.find('\n', start);
      if (end == std::string::npos) end = text.size();
      const std::string line = text.substr(start, end - start);
      start = end + 1;
      const Json j = Json::parse(line, nullptr, false);
      if (j.is_object() && json_value_or(j, "iteration", iteration + 1) <= iteration) {
        kept += line + "\n";
        last = std::max(last, j["iteration"].get<int>());
      }
    }
  }
  MVGSR_TRY_VOID(write_file_atomic(path, kept));
  return last;
}

}  // namespace

Result<TrainSummary> run_train(const TrainToolOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  const Stopwatch timer;
  const RunDir run(o.run_dir);
  const Scene scene = MVGSR_TRY(load_scene(run));
  auto views = MVGSR_TRY(load_train_views(run, scene, o.masks, o.mask_dilate_px));
  const fs::path out_dir = run.stage_dir(o.stage);
  const fs::path ckpt_dir = out_dir / "checkpoints";

  std::vector<ScenePoint> init_points = scene.points;
  if (init_points.empty()) {
    std::vector<Camera> cams;
    for (const auto idx : scene.indices(Split::kTrain)) cams.push_back(scene.view(idx).camera);
    init_points = train::random_init_points(o.init, cams);
    log::info(
        "{}: no sparse points; {} random points in a sphere of radius {} and {} along camera "
        "rays beyond it (to distance {})",
        ctx.tool, o.init.random_points, o.init.random_radius,
        init_points.size() - o.init.random_points, o.init.background_far);
  }
  GaussianSet initial = MVGSR_TRY(train::init_from_points(init_points, o.init));
  const double extent = scene.normalization.camera_radius;
  auto trainer =
      MVGSR_TRY(train::Trainer::create(std::move(views), std::move(initial), extent, o.train));
  // The stage folder only once the inputs are known to be good.
  MVGSR_TRY_VOID(ensure_dir(ckpt_dir));
  remove_stale_temps(out_dir);
  remove_stale_temps(ckpt_dir);
  if (!o.resume) {
    // A fresh run must not leave an earlier run's checkpoints for a later --resume to pick up
    // (pruning keeps the two newest by iteration, which could be the earlier run's).
    const auto old = list_checkpoints(ckpt_dir);
    for (const auto& c : old) remove_checkpoint(c);
    if (!old.empty())
      log::info("{}: removed {} checkpoint(s) of an earlier run in {} (not --resume)", ctx.tool,
                old.size(), ckpt_dir.string());
  }
  TrainSummary sum;
  double seconds_before = 0;  // wall time up to the resumed checkpoint, earlier invocations
  std::size_t peak_before = 0;
  if (o.resume) {
    const auto ckpts = list_checkpoints(ckpt_dir);
    if (!ckpts.empty()) {
      MVGSR_TRY_VOID(trainer.load_checkpoint(ckpts.back()));
      sum.resumed_from = trainer.iteration();
      log::info("{}: resumed from {} (iteration {})", ctx.tool, ckpts.back().string(),
                trainer.iteration());
      const fs::path rec = checkpoint_record_path(ckpts.back());
      const auto text = read_file_text(rec);
      const Json j = text ? Json::parse(*text, nullptr, false) : Json();
      if (j.is_object() && json_value_or(j, "iteration", -1) == trainer.iteration()) {
        seconds_before = json_value_or(j, "seconds", 0.0);
        peak_before = json_value_or(j, "peak_rss_bytes", std::size_t{0});
      } else {
        log::warn(
            "{}: {} is missing or does not match the checkpoint: the time before it is not "
            "counted in the summary",
            ctx.tool, rec.string());
      }
    }
  }
  log::info("{}: {} training views, {} Gaussians, {} iterations, extent {:.3f}", ctx.tool,
            scene.indices(Split::kTrain).size(), trainer.state().size(), o.train.iterations,
            extent);
  if (o.train.weight_prune_at > 0 && !o.train.weight_prune_applies())
    log::info(
        "{}: the weight prune at {} is skipped: it falls in the last {} iterations of this "
        "{}-iteration run",
        ctx.tool, o.train.weight_prune_at, o.train.final_stretch(), o.train.iterations);

  std::vector<HeldOutView> heldout;
  std::unique_ptr<splat::Rasterizer> heldout_raster;
  const fs::path heldout_log = out_dir / "heldout.jsonl";
  if (o.eval_every > 0) {
    heldout = MVGSR_TRY(load_heldout(run, scene));
    heldout_raster = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  }
  // The last iteration scored: a run killed just after its pre-reset score (taken after the
  // checkpoint of the iteration it is filed under) must not file it twice on resume.
  int last_scored = MVGSR_TRY(trim_heldout_log(heldout_log, trainer.iteration()));

  Progress progress(
      o.stage, static_cast<std::size_t>(o.train.iterations),
      {.jsonl_path = run.progress_jsonl(), .min_interval_s = 0.5, .style = ctx.progress_style});
  std::deque<double> recent_psnr;
  Stopwatch rate_timer;
  int rate_start = trainer.iteration();
  // Held-out scores: a log line, <stage>/heldout.jsonl, a progress.jsonl event. An iteration that
  // ends with the opacity reset leaves every Gaussian nearly transparent (a 6 dB render that says
  // nothing of the model): its score is taken before that step, under the iteration before.
  const auto score_and_log = [&](int it, bool before_reset) -> Result<void> {
    if (it <= last_scored) return ok();
    last_scored = it;
    Json h =
        MVGSR_TRY(score_heldout(*heldout_raster, trainer.model(), heldout, o.train.threads, it));
    char object_note[64] = "";
    if (h.contains("psnr_object"))
      std::snprintf(object_note, sizeof object_note, " (inside the object masks %.2f)",
                    h["psnr_object"].get<double>());
    log::info("{}: held-out at {}{}: PSNR {:.2f} dB{}, SSIM {:.4f} over {} test views", ctx.tool,
              it, before_reset ? " (before the opacity reset)" : "", h["psnr"].get<double>(),
              std::string(object_note), h["ssim"].get<double>(), heldout.size());
    append_json_line(heldout_log, h);
    Json event = h;
    event["stage"] = o.stage;
    event["event"] = "heldout";
    append_json_line(run.progress_jsonl(), event);
    sum.last_heldout = std::move(h);
    return ok();
  };
  Stopwatch since_checkpoint;
  // Where the time between two log lines went (means per iteration): the trainer's forward,
  // loss + backward and update, and the whole loop (the rest: held-out scores, snapshots,
  // checkpoints, logging).
  struct Window {
    int n = 0;
    double forward = 0, backward = 0, update = 0;
    double mv_render = 0, mv_ncc = 0, mv_geometric = 0;  // of backward: L_mv's parts
    Stopwatch timer;
  } window;
  while (trainer.iteration() < o.train.iterations) {
    const int next = trainer.iteration() + 1;
    // (With --eval-every 1 the iteration before was scored already.)
    if (o.eval_every > 1 && next % o.eval_every == 0 && resets_opacity_at(o.train, next))
      MVGSR_TRY_VOID(score_and_log(trainer.iteration(), true));
    const auto st = MVGSR_TRY(trainer.step());
    ++window.n;
    window.forward += st.forward_ms;
    window.backward += st.backward_ms;
    window.update += st.step_ms;
    window.mv_render += st.mv_render_ms;
    window.mv_ncc += st.mv_photometric_ms;
    window.mv_geometric += st.mv_geometric_ms;
    // A view masked everywhere has no PSNR (NaN): it stays out of the mean.
    if (std::isfinite(st.psnr)) recent_psnr.push_back(st.psnr);
    if (recent_psnr.size() > 100) recent_psnr.pop_front();
    const int it = st.iteration;
    if (it % o.log_every == 0 || it == o.train.iterations) {
      const double k = std::max(1, window.n);
      const double its = (it - rate_start) / std::max(1e-9, rate_timer.seconds());
      char note[160];
      std::snprintf(note, sizeof note, "loss %.4f psnr %.2f gaussians %zu %.1f it/s", st.loss,
                    st.psnr, st.gaussians, its);
      const bool written =
          progress.update(static_cast<std::size_t>(it), note,
                          Json{{"iteration", it},
                               {"loss", st.loss},
                               {"l1", st.l1},
                               {"ssim", st.ssim},
                               {"flatten", st.flatten},
                               {"normal", st.normal},
                               {"mv", st.mv},
                               {"mv_geometric", st.mv_geometric},
                               {"mv_samples", st.mv_samples},
                               {"mv_ms", st.mv_ms},
                               {"psnr", st.psnr},
                               {"gaussians", st.gaussians},
                               {"it_per_s", its},
                               {"forward_ms", st.forward_ms},
                               {"backward_ms", st.backward_ms},
                               {"update_ms", st.step_ms},
                               {"window_iterations", window.n},
                               {"window_forward_ms", window.forward / k},
                               {"window_backward_ms", window.backward / k},
                               {"window_update_ms", window.update / k},
                               {"window_mv_render_ms", window.mv_render / k},
                               {"window_mv_ncc_ms", window.mv_ncc / k},
                               {"window_mv_geometric_ms", window.mv_geometric / k},
                               {"window_iteration_ms", 1000 * window.timer.seconds() / k}});
      if (written) window = Window();
    }
    if (st.mv_pruned)
      log::info("{}: MV-Prune at {}: {} Gaussians in > {} views, {} reset, {} removed", ctx.tool,
                it, st.mv_pruned->above, o.train.mv_prune_views, st.mv_pruned->reset,
                st.mv_pruned->removed);
    if (st.observe_pruned)
      log::info("{}: observation trim at {}: {} Gaussians seen in < {} views removed", ctx.tool, it,
                *st.observe_pruned, o.train.observe_prune_views);
    if (st.weight_pruned)
      log::info("{}: weight prune at {}: {} Gaussians below a blend weight of {} removed", ctx.tool,
                it, *st.weight_pruned, o.train.weight_prune_min);
    if (o.eval_every > 0 && (it % o.eval_every == 0 || it == o.train.iterations) &&
        !resets_opacity_at(o.train, it))
      MVGSR_TRY_VOID(score_and_log(it, false));
    if (o.snapshot_every > 0 && it % o.snapshot_every == 0)
      MVGSR_TRY_VOID(write_gaussian_ply(out_dir / "latest.ply", trainer.model()));
    const bool due_by_count = o.checkpoint_every > 0 && it % o.checkpoint_every == 0;
    const bool due_by_time =
        o.checkpoint_minutes > 0 && since_checkpoint.seconds() >= 60 * o.checkpoint_minutes;
    if ((due_by_count || due_by_time) && it < o.train.iterations) {
      since_checkpoint = Stopwatch();
      // The record first: a checkpoint file never exists without its record.
      const fs::path ckpt = checkpoint_path(ckpt_dir, it);
      const Json rec{{"iteration", it},
                     {"seconds", seconds_before + timer.seconds()},
                     {"peak_rss_bytes", std::max(peak_before, peak_rss_since_reset_bytes())}};
      MVGSR_TRY_VOID(write_file_atomic(checkpoint_record_path(ckpt), rec.dump() + "\n"));
      MVGSR_TRY_VOID(trainer.save_checkpoint(ckpt));
      auto ckpts = list_checkpoints(ckpt_dir);
      for (std::size_t k = 0; k + 2 < ckpts.size(); ++k) remove_checkpoint(ckpts[k]);
    }
  }
  progress.finish();
  MVGSR_TRY_VOID(write_gaussian_ply(out_dir / "point_cloud.ply", trainer.model()));
  MVGSR_TRY_VOID(write_gaussian_ply(out_dir / "latest.ply", trainer.model()));
  if (o.train.exposure) {
    Json exp = Json::object();
    const auto train_idx = scene.indices(Split::kTrain);
    const auto e = trainer.exposure();
    for (std::size_t k = 0; k < train_idx.size(); ++k)
      exp[scene.view(train_idx[k]).name] = {{"a", e[2 * k]}, {"b", e[2 * k + 1]}};
    MVGSR_TRY_VOID(write_file_atomic(out_dir / "exposure.json", exp.dump(2) + "\n"));
  }
  sum.iterations = trainer.iteration();
  sum.gaussians = trainer.state().size();
  sum.seconds = timer.seconds();
  sum.total_seconds = seconds_before + sum.seconds;
  sum.peak_rss_bytes = std::max(peak_before, peak_rss_since_reset_bytes());
  for (double p : recent_psnr) sum.mean_psnr_last += p / static_cast<double>(recent_psnr.size());

  Manifest m;
  m.stage = o.stage;
  m.tool = ctx.tool;
  m.argv = ctx.argv;
  m.inputs = {"scene/scene.json"};
  m.outputs = {o.stage + "/point_cloud.ply"};
  if (o.eval_every > 0) m.outputs.push_back(o.stage + "/heldout.jsonl");
  if (o.train.exposure) m.outputs.push_back(o.stage + "/exposure.json");
  const auto& t = o.train;
  m.options = {{"iterations", t.iterations},
               {"seed", t.seed},
               {"lambda_dssim", t.lambda_dssim},
               {"ssim_fill_masked", t.ssim_fill_masked},
               {"densify_masked_centres", t.densify_masked_centres},
               {"flatten_weight", t.flatten_weight},
               {"normal_weight", t.normal_weight},
               {"normal_from", t.normal_from_iteration},
               {"mv_weight", t.mv_weight},
               {"mv_geometric_weight", t.mv_geometric_weight},
               {"mv_from", t.mv_from_iteration},
               {"mv_patch", t.mv.patch_size},
               {"mv_patch_step", t.mv.patch_step},
               {"mv_samples", t.mv.max_samples},
               {"mv_sample_share", t.mv.sample_share},
               {"mv_cached_depth", t.mv_cached_neighbour_depth},
               {"densify_from", t.densify_from},
               {"densify_until", t.densify_until},
               {"densify_every", t.densify_every},
               {"opacity_reset_every", t.opacity_reset_every},
               {"grad_threshold", t.densify.grad_threshold},
               {"abs_grad_threshold", t.densify.abs_grad_threshold},
               {"max_gaussians", t.densify.max_gaussians},
               {"exposure", t.exposure},
               {"sparse_adam", t.sparse_adam},
               {"spatial_sort", t.spatial_sort},
               {"masks", o.masks == TrainMasks::kNone           ? "none"
                         : o.masks == TrainMasks::kIgnore       ? "ignore"
                         : o.masks == TrainMasks::kDistractorGt ? "distractor_gt"
                         : o.masks == TrainMasks::kMvgsrSam     ? "mvgsr_sam"
                         : o.masks == TrainMasks::kMvgsrMv      ? "mvgsr_mv"
                                                                : "auto"},
               {"mask_dilate_px", o.mask_dilate_px},
               {"mv_prune", t.mv_prune == train::MvPrune::kOff     ? "off"
                            : t.mv_prune == train::MvPrune::kReset ? "reset"
                                                                   : "retain"},
               {"mv_prune_views", t.mv_prune_views},
               {"trim_views", t.observe_prune_views},
               {"trim_until", t.observe_prune_end()},
               {"weight_prune", {t.weight_prune_at, t.weight_prune_min}},
               {"counts_skip_masked", t.counts_skip_masked}};
  m.summary = {{"iterations", sum.iterations},
               {"gaussians", sum.gaussians},
               {"seconds", sum.total_seconds},
               {"seconds_this_invocation", sum.seconds},
               {"mean_train_psnr_last100", sum.mean_psnr_last},
               {"resumed_from", sum.resumed_from},
               {"peak_rss_bytes", sum.peak_rss_bytes}};
  if (!sum.last_heldout.is_null()) m.summary["heldout"] = sum.last_heldout;
  m.elapsed_s = sum.total_seconds;
  MVGSR_TRY_VOID(write_manifest(out_dir, m));
  // The final model supersedes the checkpoints and their records (also a record whose
  // checkpoint a kill cut off).
  std::error_code ec;
  std::vector<fs::path> stale;
  for (const auto& e : fs::directory_iterator(ckpt_dir, ec))
    if (e.path().filename().string().starts_with("ckpt_")) stale.push_back(e.path());
  for (const auto& p : stale) fs::remove(p, ec);
  return sum;
}

}  // namespace mvgsr::tools
