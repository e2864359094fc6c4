#include "mvgsr/tools/synth_tool.h"

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/io/colmap.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/io/source.h"

namespace mvgsr::tools {

Result<void> SynthToolOptions::validate() const {
  if (output.empty()) return fail(ErrorCode::kInvalidArgument, "no output folder given");
  return synth.validate();
}

namespace {

/// The file every mvgsr-synth dataset has: what makes an existing -o folder replaceable.
constexpr const char* kSynthMarker = "synth.json";

ColmapModel to_colmap(const SynthScene& s) {
  ColmapModel m;
  const auto& k = s.cameras.front().intrinsics;
  m.cameras.push_back(
      {CameraId(1), ColmapCameraModel::kPinhole, k.width, k.height, {k.fx, k.fy, k.cx, k.cy}});
  for (std::size_t i = 0; i < s.cameras.size(); ++i) {
    ColmapImage im;
    im.id = ImageId(static_cast<std::uint32_t>(i + 1));
    im.cam_from_world_rotation = Eigen::Quaterniond(s.cameras[i].cam_from_world.R).normalized();
    im.cam_from_world_translation = s.cameras[i].cam_from_world.t;
    im.camera_id = CameraId(1);
    im.name = s.names[i] + ".png";
    m.images.push_back(std::move(im));
  }
  for (std::size_t p = 0; p < s.points.size(); ++p) {
    const auto& sp = s.points[p];
    ColmapPoint3D pt;
    pt.id = Point3DId(p + 1);
    pt.xyz = sp.xyz;
    for (int c = 0; c < 3; ++c)
      pt.rgb[static_cast<std::size_t>(c)] =
          static_cast<std::uint8_t>(std::lround(std::clamp(sp.color[c], 0.f, 1.f) * 255));
    for (const auto& [view, px] : sp.observations) {
      auto& im = m.images[static_cast<std::size_t>(view)];
      pt.track.push_back({im.id, static_cast<std::uint32_t>(im.points2d.size())});
      im.points2d.push_back(px);
      im.point3d_ids.push_back(pt.id);
    }
    m.points.push_back(std::move(pt));
  }
  return m;
}

Result<SynthSummary> synth_impl(const SynthToolOptions& o, const ToolContext& ctx) {
  const Stopwatch timer;
  log::info("{}: generating {} views at {}x{} (seed {})", ctx.tool, o.synth.num_views,
            o.synth.width, o.synth.height, o.synth.seed);
  const SynthScene s = MVGSR_TRY(generate_synth(o.synth));
  log::info("{}: rendered in {:.1f} s, writing {}", ctx.tool, timer.seconds(), o.output.string());
  auto staging = MVGSR_TRY(StagingDir::create(o.output));
  const fs::path dir = staging.path();
  const std::size_t n = s.cameras.size();
  Progress progress("synth", n, {.style = ctx.progress_style});
  MVGSR_TRY_VOID(parallel_try_for(
      static_cast<std::int64_t>(n), o.synth.threads,
      [&](std::int64_t i) -> Result<void> {
        const auto vi = static_cast<std::size_t>(i);
        MVGSR_TRY_VOID(write_image(dir / "images" / (s.names[vi] + ".png"), s.images[vi]));
        MVGSR_TRY_VOID(write_mask(dir / "masks" / (s.names[vi] + ".png"), s.object_masks[vi]));
        if (!o.gt_maps) return ok();
        const std::vector<NpzEntry> entries = {{"depth", encode_npy_image(s.depth[vi])},
                                               {"normal", encode_npy_image(s.normals[vi])}};
        return write_npz(dir / "gt" / (s.names[vi] + ".npz"), entries, true);
      },
      [&](std::size_t d, std::int64_t i) {
        progress.update(d, s.names[static_cast<std::size_t>(i)]);
      }));
  progress.finish();

  const ColmapModel model = to_colmap(s);
  MVGSR_TRY_VOID(o.colmap_binary ? write_colmap_model_bin(dir / "sparse" / "0", model)
                                 : write_colmap_model_txt(dir / "sparse" / "0", model));
  std::vector<View> views;
  for (std::size_t i = 0; i < n; ++i) views.push_back({.name = s.names[i], .camera = s.cameras[i]});
  MVGSR_TRY_VOID(write_transforms_json(dir / "transforms.json", views, "images"));
  // nerfstudio reads per-frame masks as mask_path; add them to the file just written.
  Json tf = MVGSR_TRY(read_json(dir / "transforms.json"));
  for (std::size_t i = 0; i < n; ++i) tf["frames"][i]["mask_path"] = "masks/" + s.names[i] + ".png";
  MVGSR_TRY_VOID(write_json(dir / "transforms.json", tf));
  MVGSR_TRY_VOID(write_mesh_ply(dir / "gt" / "mesh.ply", s.mesh));

  SynthSummary sum;
  sum.views = n;
  sum.points = s.points.size();
  sum.triangles = s.mesh.faces.size();
  for (const auto& m : s.object_masks) {
    std::size_t c = 0;
    for (auto v : m.data()) c += v != 0;
    sum.mean_object_coverage +=
        static_cast<double>(c) / static_cast<double>(m.pixel_count()) / static_cast<double>(n);
  }
  Json objects = Json::array();
  for (const auto& ob : s.objects)
    objects.push_back({{"name", ob.name},
                       {"faces", ob.face_count},
                       {"base", {ob.base_in_world.x(), ob.base_in_world.y(), ob.base_in_world.z()}},
                       {"radius", ob.radius},
                       {"height", ob.height}});
  const auto& so = o.synth;
  MVGSR_TRY_VOID(write_json(
      dir / kSynthMarker,
      Json{{"tool", ctx.tool},
           {"argv", ctx.argv},
           {"options",
            {{"seed", so.seed},
             {"num_views", so.num_views},
             {"width", so.width},
             {"height", so.height},
             {"focal_scale", so.focal_scale},
             {"camera_distance", so.camera_distance},
             {"min_elevation_deg", so.min_elevation_deg},
             {"max_elevation_deg", so.max_elevation_deg},
             {"supersample", so.supersample},
             {"sparse_points", so.sparse_points}}},
           {"objects", objects},
           {"ground_z", s.ground_z},
           {"ground_half_size", s.ground_half_size},
           {"light_dir",
            {s.light_dir_in_world.x(), s.light_dir_in_world.y(), s.light_dir_in_world.z()}},
           {"summary",
            {{"views", sum.views},
             {"points", sum.points},
             {"triangles", sum.triangles},
             {"mean_object_coverage", sum.mean_object_coverage}}},
           {"elapsed_s", timer.seconds()}}));
  MVGSR_TRY_VOID(staging.commit());
  return sum;
}

/// An existing -o is replaced whole: only an empty folder or an earlier mvgsr-synth dataset may be.
Result<void> check_replaceable_output(const fs::path& out) {
  std::error_code ec;
  const auto status = fs::status(out, ec);
  if (status.type() == fs::file_type::not_found) return ok();
  if (ec) return fail(ErrorCode::kIo, out.string() + ": cannot inspect: " + ec.message());
  if (status.type() != fs::file_type::directory)
    return fail(ErrorCode::kInvalidArgument,
                out.string() + ": exists and is not a folder; mvgsr-synth writes a dataset folder");
  if (fs::is_empty(out, ec) && !ec) return ok();
  if (fs::is_regular_file(out / kSynthMarker, ec)) return ok();
  return fail(ErrorCode::kInvalidArgument,
              out.string() + ": the folder is not empty and not an mvgsr-synth dataset (no " +
                  kSynthMarker + "); refusing to replace it (give another -o or remove it)");
}

}  // namespace

Result<SynthSummary> run_synth(const SynthToolOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  MVGSR_TRY_VOID(check_replaceable_output(o.output));
  return synth_impl(o, ctx);
}

}  // namespace mvgsr::tools
