#include "mvgsr/tools/import.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <optional>
#include <set>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/log.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/io/colmap.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/io/undistort.h"
#include "mvgsr/synth/synth.h"

namespace mvgsr::tools {

Result<void> ImportOptions::validate() const {
  if (input.empty()) return fail(ErrorCode::kInvalidArgument, "no input given");
  if (run_dir.empty()) return fail(ErrorCode::kInvalidArgument, "no run directory given");
  if (downscale < 1 || downscale > 64)
    return fail(ErrorCode::kInvalidArgument, "downscale must be in 1..64");
  MVGSR_TRY_VOID(split.validate());
  MVGSR_TRY_VOID(neighbors.validate());
  // A masks folder given explicitly must be there: a typo would import silently without masks.
  for (const auto& [dir, flag] :
       {std::pair{&ignore_masks, "--ignore-masks"}, std::pair{&object_masks, "--object-masks"}}) {
    std::error_code ec;
    if (dir->empty() || fs::is_directory(*dir, ec)) continue;
    if (!fs::exists(*dir, ec))
      return fail(ErrorCode::kNotFound, dir->string() + ": " + flag + " folder does not exist");
    return fail(ErrorCode::kInvalidArgument, dir->string() + ": " + flag + " is not a folder");
  }
  return ok();
}

Result<SourceScene> read_source(const ImportOptions& o) {
  std::error_code ec;
  if (!fs::exists(o.input, ec))
    return fail(ErrorCode::kNotFound, o.input.string() + ": input does not exist");
  InputFormat format = o.format;
  const auto find_sparse = [&]() -> fs::path {
    if (!o.colmap_sparse.empty()) return o.colmap_sparse;
    for (const auto& c : {o.input / "sparse" / "0", o.input / "sparse", o.input})
      if (fs::exists(c / "cameras.bin", ec) || fs::exists(c / "cameras.txt", ec)) return c;
    return {};
  };
  if (format == InputFormat::kAuto) {
    if (fs::is_regular_file(o.input, ec) && o.input.extension() == ".json")
      format = InputFormat::kTransforms;
    else if (fs::exists(o.input / "cameras_sphere.npz", ec))
      format = InputFormat::kNeus;
    else if (!find_sparse().empty())
      format = InputFormat::kColmap;  // preferred: has points3D
    else if (fs::exists(o.input / "transforms.json", ec) ||
             fs::exists(o.input / "transforms_train.json", ec))
      format = InputFormat::kTransforms;
    else
      return fail(ErrorCode::kNotFound,
                  o.input.string() +
                      ": cannot tell the input format (no cameras_sphere.npz, transforms.json, "
                      "or COLMAP cameras.bin/.txt in sparse/0, sparse or the folder)");
  }
  switch (format) {
    case InputFormat::kNeus:
      return read_neus_source(o.input, o.neus);
    case InputFormat::kTransforms:
      return read_transforms_source(o.input);
    case InputFormat::kColmap: {
      const auto sparse = find_sparse();
      if (sparse.empty())
        return fail(ErrorCode::kNotFound,
                    o.input.string() + ": no COLMAP model (cameras.bin or cameras.txt)");
      const auto images = o.colmap_images.empty() ? o.input / "images" : o.colmap_images;
      auto src = MVGSR_TRY(read_colmap_source(sparse, images));
      // COLMAP has no masks; a `masks/` folder beside `images/` (mvgsr-synth) holds object masks.
      if (o.object_masks.empty() && fs::is_directory(o.input / "masks", ec))
        for (auto& v : src.views)
          if (auto m = find_image_file(o.input / "masks", v.image_path.stem().string()))
            v.object_mask_path = *m;
      return src;
    }
    case InputFormat::kAuto:
      break;
  }
  return fail(ErrorCode::kInternal, "unhandled input format");
}

Result<void> write_scene_files(const SceneLayout& layout, const Scene& scene,
                               const NeighborOptions& nbr) {
  MVGSR_TRY_VOID(write_json(layout.scene_json(), scene_to_json(scene)));
  MVGSR_TRY_VOID(write_json(layout.neighbors_json(),
                            neighbors_to_json(scene, select_neighbors(scene, nbr), nbr)));
  if (!scene.points.empty()) {
    PointCloud pc;
    for (const auto& p : scene.points) {
      pc.points.push_back(p.position.cast<float>());
      pc.colors.push_back(p.color);
    }
    MVGSR_TRY_VOID(write_point_cloud_ply(layout.sparse_points_ply(), pc));
  }
  return ok();
}

Result<Scene> load_scene(const RunDir& run) {
  const auto layout = run.scene();
  const auto j = MVGSR_TRY(read_json(layout.scene_json()));
  Scene scene = MVGSR_TRY(scene_from_json(j, layout.scene_json().string()));
  std::error_code ec;
  if (fs::exists(layout.sparse_points_ply(), ec)) {
    const auto pc = MVGSR_TRY(read_point_cloud_ply(layout.sparse_points_ply()));
    scene.points.reserve(pc.points.size());
    for (std::size_t i = 0; i < pc.points.size(); ++i)
      scene.points.push_back({pc.points[i].cast<double>(), pc.colors.empty()
                                                               ? Eigen::Vector3f(0.5f, 0.5f, 0.5f)
                                                               : pc.colors[i]});
  }
  return scene;
}

namespace {

struct ProcessedView {
  View view;
  ImageF image;
  std::optional<ImageU8> object_mask;
  std::optional<ImageU8> ignore_mask;
};

Result<ImageU8> read_mask_sized(const fs::path& path, int w, int h) {
  auto m = MVGSR_TRY(read_mask(path));
  if (m.width() != w || m.height() != h)
    return fail(ErrorCode::kInconsistent, path.string() + ": mask is " + std::to_string(m.width()) +
                                              "x" + std::to_string(m.height()) +
                                              " but its image is " + std::to_string(w) + "x" +
                                              std::to_string(h));
  return m;
}

Result<ProcessedView> process_view(const SourceView& sv, const ImportOptions& o) {
  ProcessedView out;
  auto loaded = MVGSR_TRY(read_image(sv.image_path));
  ImageF img = std::move(loaded.rgb);
  const int w = img.width(), h = img.height();
  Intrinsics K = sv.camera.intrinsics;
  if (w != K.width || h != K.height) {
    // Images smaller than the calibration (DTU: 1600x1200 calibration, 800x600 images) get scaled
    // intrinsics; the aspect ratio must agree.
    const double sx = static_cast<double>(w) / K.width, sy = static_cast<double>(h) / K.height;
    if (std::abs(sx - sy) > 0.01 * std::max(sx, sy))
      return fail(ErrorCode::kInconsistent, sv.image_path.string() + ": image is " +
                                                std::to_string(w) + "x" + std::to_string(h) +
                                                " but its camera is " + std::to_string(K.width) +
                                                "x" + std::to_string(K.height));
    K = K.resized(w, h);
  }
  std::optional<ImageU8> object_mask;
  if (!o.object_masks.empty()) {
    const auto p = find_image_file(o.object_masks, sv.image_path.stem().string());
    if (!p)
      return fail(ErrorCode::kNotFound, o.object_masks.string() + ": no mask for image " +
                                            sv.image_path.filename().string());
    object_mask = MVGSR_TRY(read_mask_sized(*p, w, h));
  } else if (sv.object_mask_path) {
    object_mask = MVGSR_TRY(read_mask_sized(*sv.object_mask_path, w, h));
  } else if (o.alpha_as_object_mask && loaded.alpha) {
    object_mask = std::move(loaded.alpha);
  }
  std::optional<ImageU8> ignore_mask;
  if (!o.ignore_masks.empty()) {
    if (const auto p = find_image_file(o.ignore_masks, sv.image_path.stem().string()))
      ignore_mask = MVGSR_TRY(read_mask_sized(*p, w, h));
  }
  if (!sv.distortion.is_zero()) {
    img = undistort_image(img, K, sv.distortion);
    if (object_mask) object_mask = undistort_mask(*object_mask, K, sv.distortion);
    if (ignore_mask) ignore_mask = undistort_mask(*ignore_mask, K, sv.distortion);
  }
  if (o.downscale > 1) {
    const int nw = std::max(1, static_cast<int>(std::lround(static_cast<double>(w) / o.downscale)));
    const int nh = std::max(1, static_cast<int>(std::lround(static_cast<double>(h) / o.downscale)));
    img = resize_area(img, nw, nh);
    K = K.resized(nw, nh);
    if (object_mask) object_mask = resize_nearest(*object_mask, nw, nh);
    if (ignore_mask) ignore_mask = resize_nearest(*ignore_mask, nw, nh);
  }
  out.view.name = sv.name;
  out.view.camera = {K, sv.camera.cam_from_world};
  out.view.has_object_mask = object_mask.has_value();
  out.view.has_ignore_mask = ignore_mask.has_value();
  out.image = std::move(img);
  out.object_mask = std::move(object_mask);
  out.ignore_mask = std::move(ignore_mask);
  return out;
}

/// A dataset with `gt/mesh.ply` (mvgsr-synth) gets its GT mesh moved into the normalised frame and
/// GT depth/normal maps rendered exactly for the imported cameras (any downscale).
Result<void> import_ground_truth(const ImportOptions& o, const Scene& scene,
                                 const SceneLayout& layout) {
  std::error_code ec;
  const fs::path root = fs::is_directory(o.input, ec) ? o.input : o.input.parent_path();
  const fs::path mesh_path = root / "gt" / "mesh.ply";
  if (!fs::exists(mesh_path, ec)) return ok();
  TriangleMesh mesh = MVGSR_TRY(read_mesh_ply(mesh_path));
  const Sim3& s = scene.normalization.normalized_from_world;
  for (auto& v : mesh.vertices) v = (s * v.cast<double>()).cast<float>();
  for (auto& n : mesh.normals) n = (s.R * n.cast<double>()).normalized().cast<float>();
  MVGSR_TRY_VOID(write_mesh_ply(layout.gt_mesh_ply(), mesh));
  for (const auto& v : scene.views) {
    const auto maps = MVGSR_TRY(render_mesh_depth(mesh, v.camera, o.threads));
    const std::vector<NpzEntry> entries = {{"depth", encode_npy_image(maps.depth)},
                                           {"normal", encode_npy_image(maps.normals)}};
    MVGSR_TRY_VOID(write_npz(layout.gt_maps(v.name), entries, true));
  }
  log::info("ground truth: mesh with {} triangles and depth/normal maps for {} views",
            mesh.faces.size(), scene.views.size());
  return ok();
}

Result<void> check_poses(const SourceScene& src) {
  std::set<std::string> names;
  for (const auto& v : src.views) {
    const auto& T = v.camera.cam_from_world;
    if (!T.R.allFinite() || !T.t.allFinite())
      return fail(ErrorCode::kParse, src.path.string() + ": view " + v.name + " has a NaN pose");
    if (std::abs(T.R.determinant() - 1.0) > 1e-3)
      return fail(ErrorCode::kParse,
                  src.path.string() + ": view " + v.name + " has a non-rotation pose");
    if (!names.insert(v.name).second)
      return fail(ErrorCode::kInconsistent, src.path.string() + ": two views are named " + v.name);
  }
  if (src.views.empty()) return fail(ErrorCode::kNotFound, src.path.string() + ": no views");
  return ok();
}

}  // namespace

namespace {
Result<ImportSummary> run_import_impl(const ImportOptions& o, const ToolContext& ctx) {
  const Stopwatch timer;
  const RunDir run(o.run_dir);
  SourceScene src = MVGSR_TRY(read_source(o));
  MVGSR_TRY_VOID(check_poses(src));
  log::info("{}: {} views from {} ({})", ctx.tool, src.views.size(), src.path.string(), src.kind);

  MVGSR_TRY_VOID(ensure_dir(o.run_dir));
  auto staging = MVGSR_TRY(StagingDir::create(run.scene().dir()));
  const SceneLayout layout(staging.path());

  // Decode, undistort, resize and write every view in parallel.
  const std::size_t n = src.views.size();
  std::vector<View> views(n);
  Progress progress("import", n, {.jsonl_path = run.progress_jsonl(), .style = ctx.progress_style});
  MVGSR_TRY_VOID_CTX(
      parallel_try_for(
          static_cast<std::int64_t>(n), o.threads,
          [&](std::int64_t i) -> Result<void> {
            const auto& sv = src.views[static_cast<std::size_t>(i)];
            auto r = MVGSR_TRY(process_view(sv, o));
            MVGSR_TRY_VOID(write_image(layout.image(sv.name), r.image));
            if (r.object_mask)
              MVGSR_TRY_VOID(write_mask(layout.mask(MaskKind::kObject, sv.name), *r.object_mask));
            if (r.ignore_mask)
              MVGSR_TRY_VOID(
                  write_mask(layout.mask(MaskKind::kIgnoreUser, sv.name), *r.ignore_mask));
            views[static_cast<std::size_t>(i)] = std::move(r.view);
            return ok();
          },
          [&](std::size_t d, std::int64_t i) {
            progress.update(d, src.views[static_cast<std::size_t>(i)].name);
          }),
      "importing " + src.path.string());
  progress.finish();

  Scene scene;
  scene.views = std::move(views);
  scene.points = std::move(src.points);
  scene.source_kind = src.kind;
  scene.source_path = fs::absolute(src.path).string();
  std::vector<Camera> cams;
  for (const auto& v : scene.views) cams.push_back(v.camera);
  const Normalization norm =
      src.normalization ? *src.normalization : normalization_from_cameras(cams);
  apply_normalization(scene, norm);
  if (src.normalization) {
    std::vector<Camera> normalised;
    for (const auto& v : scene.views) normalised.push_back(v.camera);
    scene.normalization.camera_radius = camera_extent(normalised);
  }
  assign_split(scene, o.split);
  MVGSR_TRY_VOID(write_scene_files(layout, scene, o.neighbors));
  MVGSR_TRY_VOID(import_ground_truth(o, scene, layout));

  ImportSummary s;
  s.kind = src.kind;
  s.views = scene.views.size();
  s.train = scene.indices(Split::kTrain).size();
  s.test = scene.indices(Split::kTest).size();
  s.points = scene.points.size();
  s.width = scene.views.front().camera.intrinsics.width;
  s.height = scene.views.front().camera.intrinsics.height;
  s.camera_radius = scene.normalization.camera_radius;
  const auto nbrs = select_neighbors(scene, o.neighbors);
  s.mean_neighbors =
      std::accumulate(nbrs.begin(), nbrs.end(), 0.0,
                      [](double a, const auto& v) { return a + static_cast<double>(v.size()); }) /
      static_cast<double>(nbrs.size());

  Manifest m;
  m.stage = "scene";
  m.tool = ctx.tool;
  m.argv = ctx.argv;
  m.inputs = {fs::absolute(o.input).string()};
  m.outputs = {"scene/scene.json", "scene/neighbors.json", "scene/images/"};
  m.options = {{"format", src.kind},
               {"downscale", o.downscale},
               {"split.test_every", o.split.test_every},
               {"neighbors.max", o.neighbors.max_neighbors},
               {"neighbors.max_angle_deg", o.neighbors.max_angle_deg},
               {"neighbors.min_distance", o.neighbors.min_distance},
               {"neighbors.max_distance", o.neighbors.max_distance}};
  m.summary = {{"views", s.views},   {"train", s.train},
               {"test", s.test},     {"width", s.width},
               {"height", s.height}, {"camera_radius", s.camera_radius},
               {"points", s.points}, {"mean_neighbors", s.mean_neighbors}};
  m.elapsed_s = timer.seconds();
  MVGSR_TRY_VOID(write_manifest(layout.dir(), m));
  MVGSR_TRY_VOID(staging.commit());
  return s;
}
}  // namespace

Result<ImportSummary> run_import(const ImportOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  return remove_new_dir_on_failure(o.run_dir, [&] { return run_import_impl(o, ctx); });
}

}  // namespace mvgsr::tools
