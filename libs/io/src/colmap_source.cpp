#include <algorithm>
#include <map>

#include "mvgsr/io/colmap.h"
#include "mvgsr/io/source.h"

namespace mvgsr {

Result<SourceScene> read_colmap_source(const std::filesystem::path& sparse_dir,
                                       const std::filesystem::path& images_dir) {
  const ColmapModel model = MVGSR_TRY(read_colmap_model(sparse_dir));
  std::error_code ec;
  if (!std::filesystem::is_directory(images_dir, ec))
    return fail(ErrorCode::kNotFound, images_dir.string() + ": images folder does not exist");
  std::map<CameraId, const ColmapCamera*> cams;
  for (const auto& c : model.cameras) cams[c.id] = &c;
  SourceScene scene;
  scene.kind = "colmap";
  scene.path = sparse_dir;
  std::vector<const ColmapImage*> images;
  for (const auto& im : model.images) images.push_back(&im);
  std::sort(images.begin(), images.end(),
            [](const ColmapImage* a, const ColmapImage* b) { return a->name < b->name; });
  for (const ColmapImage* im : images) {
    const auto it = cams.find(im->camera_id);
    if (it == cams.end())
      return fail(ErrorCode::kInconsistent, (sparse_dir / "images").string() + ": image " +
                                                im->name + " uses unknown camera " +
                                                std::to_string(im->camera_id.value()));
    const ColmapCamera& cam = *it->second;
    SourceView v;
    // Run-dir names are flat: sub-folders in COLMAP names become '_'.
    std::string name = std::filesystem::path(im->name).replace_extension().string();
    std::replace(name.begin(), name.end(), '/', '_');
    v.name = name;
    v.image_path = images_dir / im->name;
    v.camera = {pinhole_intrinsics(cam), im->cam_from_world()};
    const auto& p = cam.params;
    switch (cam.model) {
      case ColmapCameraModel::kSimpleRadial:
        v.distortion.k1 = p[3];
        break;
      case ColmapCameraModel::kRadial:
        v.distortion.k1 = p[3];
        v.distortion.k2 = p[4];
        break;
      case ColmapCameraModel::kOpenCV:
        v.distortion = {p[4], p[5], p[6], p[7]};
        break;
      default:
        break;
    }
    scene.views.push_back(std::move(v));
  }
  for (const auto& pt : model.points)
    scene.points.push_back({pt.xyz, Eigen::Vector3f(pt.rgb[0], pt.rgb[1], pt.rgb[2]) / 255.0f});
  return scene;
}

}  // namespace mvgsr
