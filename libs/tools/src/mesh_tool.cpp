#include "mvgsr/tools/mesh_tool.h"

#include <algorithm>
#include <optional>
#include <vector>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/memory.h"
#include "mvgsr/core/progress.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/recon/tsdf.h"
#include "mvgsr/splat/rasterizer.h"
#include "mvgsr/synth/synth.h"
#include "mvgsr/tools/import.h"

namespace mvgsr::tools {

Result<void> MeshToolOptions::validate() const {
  MVGSR_TRY_VOID(
      validate_stage_folders(run_dir, out_stage, model_stage, model, "the mesh", "mvgsr-mesh"));
  if (!(voxel > 0)) return fail(ErrorCode::kInvalidArgument, "--voxel must be > 0");
  if (!(sdf_trunc >= 0))
    return fail(ErrorCode::kInvalidArgument, "--sdf-trunc must be >= 0 (0: 4 voxels)");
  if (!(depth_trunc > 0)) return fail(ErrorCode::kInvalidArgument, "--depth-trunc must be > 0");
  if (!(min_alpha >= 0 && min_alpha <= 1))
    return fail(ErrorCode::kInvalidArgument, "--min-alpha must be in [0, 1]");
  if (components < 0) return fail(ErrorCode::kInvalidArgument, "--components must be >= 0");
  if (threads < 0) return fail(ErrorCode::kInvalidArgument, "--threads must be >= 0");
  return ok();
}

namespace {

/// The rasterizer blends colour unnormalised (Σ w c over a black background): divide by alpha for
/// the surface colour.
void normalise_colour(const ImageF& alpha, ImageF& rgb) {
  for (int y = 0; y < rgb.height(); ++y)
    for (int x = 0; x < rgb.width(); ++x) {
      const float a = alpha.at(x, y);
      if (a <= 1e-6f) continue;
      for (int c = 0; c < 3; ++c) rgb.at(x, y, c) = std::clamp(rgb.at(x, y, c) / a, 0.f, 1.f);
    }
}

}  // namespace

Result<MeshSummary> run_mesh(const MeshToolOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  const Stopwatch timer;
  const RunDir run(o.run_dir);
  const Scene scene = MVGSR_TRY(load_scene(run));
  const fs::path model_file = model_path(run, o.model, o.model_stage);
  const GaussianSet model = MVGSR_TRY_CTX(read_gaussian_ply(model_file), "reading the model");
  std::vector<ViewIdx> views;
  for (std::size_t i = 0; i < scene.views.size(); ++i)
    if (o.all_views || scene.views[i].split == Split::kTrain)
      views.push_back(ViewIdx(static_cast<ViewIdx::rep_type>(i)));
  if (views.empty())
    return fail(ErrorCode::kInvalidArgument,
                run.scene().scene_json().string() + ": no training views to fuse");
  const recon::TsdfOptions tsdf_options{.voxel_size = o.voxel,
                                        .sdf_trunc = o.sdf_trunc,
                                        .depth_trunc = o.depth_trunc,
                                        .min_alpha = o.min_alpha,
                                        .threads = o.threads};
  auto volume = MVGSR_TRY(recon::TsdfVolume::create(tsdf_options));
  std::size_t unmasked = 0;
  if (o.object_masks)
    for (const auto idx : views) unmasked += scene.view(idx).has_object_mask ? 0 : 1;
  log::info(
      "{}: {} {}, {} Gaussians from {}; voxel {} sdf_trunc {} depth_trunc {} "
      "min_alpha {} components {}{}",
      ctx.tool, views.size(), o.all_views ? "views (all)" : "training views", model.size(),
      model_file.string(), o.voxel, tsdf_options.truncation(), o.depth_trunc, o.min_alpha,
      o.components, o.object_masks ? ", object masks" : "");
  if (o.object_masks && unmasked > 0)
    log::warn("{}: {} of {} views have no object mask and are fused whole", ctx.tool, unmasked,
              views.size());

  auto raster = MVGSR_TRY(splat::make_rasterizer(splat::Backend::kCpu));
  Progress progress("mesh", views.size(),
                    {.jsonl_path = run.progress_jsonl(), .style = ctx.progress_style});
  MeshSummary s;
  splat::ForwardOutput f;
  for (std::size_t i = 0; i < views.size(); ++i) {
    const View& v = scene.view(views[i]);
    const Stopwatch render_timer;
    MVGSR_TRY_VOID_CTX(raster->forward(model, v.camera, {.threads = o.threads}, f),
                       "rendering view " + v.name);
    normalise_colour(f.alpha, f.rgb);
    s.render_s += render_timer.seconds();
    std::optional<ImageU8> mask;
    if (o.object_masks && v.has_object_mask)
      mask = MVGSR_TRY(read_mask(run.scene().mask(MaskKind::kObject, v.name)));
    const Stopwatch fuse_timer;
    const auto st =
        MVGSR_TRY_CTX(volume.integrate(v.camera, f.depth, f.rgb, &f.alpha, mask ? &*mask : nullptr),
                      "fusing view " + v.name);
    s.fuse_s += fuse_timer.seconds();
    progress.update(i + 1, v.name,
                    Json{{"view", v.name},
                         {"valid_pixels", st.valid_pixels},
                         {"blocks", volume.block_count()},
                         {"volume_bytes", volume.memory_bytes()}});
  }
  const Stopwatch extract_timer;
  TriangleMesh mesh = volume.extract_mesh({.threads = o.threads});
  s.components = recon::count_components(mesh);
  if (o.components > 0)
    mesh = recon::keep_largest_components(mesh, static_cast<std::size_t>(o.components));
  s.extract_s = extract_timer.seconds();
  s.views = views.size();
  s.vertices = mesh.vertices.size();
  s.faces = mesh.faces.size();
  s.blocks = volume.block_count();
  s.volume_bytes = volume.memory_bytes();
  if (mesh.faces.empty())
    return fail(ErrorCode::kInconsistent,
                model_file.string() + ": no surface extracted from " + std::to_string(s.views) +
                    " views (no rendered pixel with alpha >= --min-alpha and depth <= "
                    "--depth-trunc, or the volume has no zero crossing)");

  const fs::path out_dir = run.stage_dir(o.out_stage);
  auto staging = MVGSR_TRY(StagingDir::create(out_dir));
  MVGSR_TRY_VOID(write_mesh_ply(staging.path() / "mesh.ply", mesh));
  MVGSR_TRY_VOID(write_mesh_glb(staging.path() / "mesh.glb", mesh));
  {
    // A picture to look at: the mesh from the first test view (else the first view), shaded by
    // its normals (headlight), next to that view's photo.
    const auto test = scene.indices(Split::kTest);
    const View& pv = scene.view(test.empty() ? views.front() : test.front());
    const auto maps = MVGSR_TRY(render_mesh_depth(mesh, pv.camera, o.threads));
    const ImageF photo = MVGSR_TRY(read_image(run.scene().image(pv.name))).rgb;
    const int w = photo.width(), h = photo.height();
    ImageF preview(2 * w, h, 3);
    const Vec3 toward_camera = -pv.camera.view_dir_in_world();
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const Vec3 n(maps.normals.at(x, y, 0), maps.normals.at(x, y, 1), maps.normals.at(x, y, 2));
        const float shade =
            maps.depth.at(x, y) > 0
                ? static_cast<float>(0.15 + 0.85 * std::max(0.0, n.dot(toward_camera)))
                : 0.f;
        for (int c = 0; c < 3; ++c) {
          preview.at(x, y, c) = photo.at(x, y, c);
          preview.at(w + x, y, c) = shade;
        }
      }
    MVGSR_TRY_VOID(write_image(staging.path() / "preview.png", preview));
  }
  s.peak_rss_bytes = peak_rss_bytes();
  s.seconds = timer.seconds();
  Manifest m;
  m.stage = o.out_stage;
  m.tool = ctx.tool;
  m.argv = ctx.argv;
  m.inputs = {fs::absolute(model_file).string(), "scene/scene.json"};
  m.outputs = {o.out_stage + "/mesh.ply", o.out_stage + "/mesh.glb", o.out_stage + "/preview.png"};
  m.options = {{"voxel", o.voxel},
               {"sdf_trunc", tsdf_options.truncation()},
               {"depth_trunc", o.depth_trunc},
               {"min_alpha", o.min_alpha},
               {"components", o.components},
               {"views", o.all_views ? "all" : "train"},
               {"object_masks", o.object_masks},
               {"block_size", recon::kTsdfBlockSize}};
  m.summary = {{"views", s.views},
               {"vertices", s.vertices},
               {"faces", s.faces},
               {"components_before_filter", s.components},
               {"blocks", s.blocks},
               {"volume_bytes", s.volume_bytes},
               {"peak_rss_bytes", s.peak_rss_bytes},
               {"render_s", s.render_s},
               {"fuse_s", s.fuse_s},
               {"extract_s", s.extract_s}};
  m.elapsed_s = s.seconds;
  MVGSR_TRY_VOID(write_manifest(staging.path(), m));
  MVGSR_TRY_VOID(staging.commit());
  progress.finish(std::to_string(s.faces) + " faces");
  return s;
}

}  // namespace mvgsr::tools
