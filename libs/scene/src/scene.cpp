#include "mvgsr/scene/scene.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "mvgsr/core/fs.h"

namespace mvgsr {

std::vector<ViewIdx> Scene::indices(Split split) const {
  std::vector<ViewIdx> out;
  for (std::size_t i = 0; i < views.size(); ++i)
    if (views[i].split == split) out.emplace_back(static_cast<std::uint32_t>(i));
  return out;
}

Result<void> SplitOptions::validate() const {
  if (test_every < 0) return fail(ErrorCode::kInvalidArgument, "split.test-every must be >= 0");
  if (test_every == 1)
    return fail(ErrorCode::kInvalidArgument, "split.test-every = 1 leaves no training views");
  if (test_every > 0 && (test_offset < 0 || test_offset >= test_every))
    return fail(ErrorCode::kInvalidArgument, "split.test-offset must be in [0, split.test-every)");
  return ok();
}

void assign_split(Scene& scene, const SplitOptions& options) {
  for (std::size_t i = 0; i < scene.views.size(); ++i)
    scene.views[i].split =
        (options.test_every > 0 && i % static_cast<std::size_t>(options.test_every) ==
                                       static_cast<std::size_t>(options.test_offset))
            ? Split::kTest
            : Split::kTrain;
}

namespace {
Vec3 camera_centroid(std::span<const Camera> cameras) {
  Vec3 centroid = Vec3::Zero();
  for (const auto& c : cameras) centroid += c.center_in_world();
  if (!cameras.empty()) centroid /= static_cast<double>(cameras.size());
  return centroid;
}
}  // namespace

double camera_extent(std::span<const Camera> cameras) {
  const Vec3 centroid = camera_centroid(cameras);
  double max_dist = 0;
  for (const auto& c : cameras)
    max_dist = std::max(max_dist, (c.center_in_world() - centroid).norm());
  return max_dist > 0 ? 1.1 * max_dist : 1.0;  // one camera: no spread to measure
}

Normalization normalization_from_cameras(std::span<const Camera> cameras) {
  const Vec3 centroid = camera_centroid(cameras);
  const double radius = camera_extent(cameras);
  Normalization n;
  n.normalized_from_world = {1.0 / radius, Mat3::Identity(), -centroid / radius};
  n.camera_radius = 1.0;  // the normalisation puts the cameras at this extent by construction
  n.method = "cameras";
  return n;
}

void apply_normalization(Scene& scene, const Normalization& normalization) {
  const Sim3& s = normalization.normalized_from_world;
  for (auto& v : scene.views) v.camera = v.camera.transformed(s);
  for (auto& p : scene.points) p.position = s * p.position;
  scene.normalization = normalization;
}

Result<void> NeighborOptions::validate() const {
  if (max_neighbors < 0) return fail(ErrorCode::kInvalidArgument, "neighbors.max must be >= 0");
  if (!(max_angle_deg > 0 && max_angle_deg <= 180))
    return fail(ErrorCode::kInvalidArgument, "neighbors.max-angle must be in (0, 180] degrees");
  if (!(min_distance >= 0 && max_distance > min_distance))
    return fail(ErrorCode::kInvalidArgument, "neighbors distances need 0 <= min < max");
  return ok();
}

std::vector<std::vector<ViewIdx>> select_neighbors(const Scene& scene,
                                                   const NeighborOptions& options) {
  const double cos_max = std::cos(options.max_angle_deg * std::numbers::pi / 180.0);
  std::vector<std::vector<ViewIdx>> out(scene.views.size());
  for (std::size_t i = 0; i < scene.views.size(); ++i) {
    const auto& ci = scene.views[i].camera;
    struct Cand {
      double dist, angle;
      std::uint32_t idx;
    };
    std::vector<Cand> cands;
    for (std::size_t j = 0; j < scene.views.size(); ++j) {
      if (j == i || scene.views[j].split != Split::kTrain) continue;
      const auto& cj = scene.views[j].camera;
      const double dist = (ci.center_in_world() - cj.center_in_world()).norm();
      const double cosang =
          std::clamp(ci.view_dir_in_world().dot(cj.view_dir_in_world()), -1.0, 1.0);
      if (dist <= options.min_distance || dist >= options.max_distance || cosang < cos_max)
        continue;
      cands.push_back({dist, std::acos(cosang), static_cast<std::uint32_t>(j)});
    }
    std::sort(cands.begin(), cands.end(), [](const Cand& a, const Cand& b) {
      return a.dist != b.dist ? a.dist < b.dist
                              : (a.angle != b.angle ? a.angle < b.angle : a.idx < b.idx);
    });
    for (std::size_t k = 0; k < cands.size() && k < static_cast<std::size_t>(options.max_neighbors);
         ++k)
      out[i].emplace_back(cands[k].idx);
  }
  return out;
}

namespace {
Json mat3_json(const Mat3& m) {
  return Json::array(
      {m(0, 0), m(0, 1), m(0, 2), m(1, 0), m(1, 1), m(1, 2), m(2, 0), m(2, 1), m(2, 2)});
}
Json vec3_json(const Vec3& v) {
  return Json::array({v.x(), v.y(), v.z()});
}

Result<Mat3> mat3_from(const Json& j, std::string_view what) {
  if (!j.is_array() || j.size() != 9)
    return fail(ErrorCode::kParse, std::string(what) + " must be 9 numbers");
  Mat3 m;
  for (int k = 0; k < 9; ++k) {
    if (!j[k].is_number()) return fail(ErrorCode::kParse, std::string(what) + " must be numbers");
    m(k / 3, k % 3) = j[k].get<double>();
  }
  return m;
}
Result<Vec3> vec3_from(const Json& j, std::string_view what) {
  if (!j.is_array() || j.size() != 3)
    return fail(ErrorCode::kParse, std::string(what) + " must be 3 numbers");
  Vec3 v;
  for (int k = 0; k < 3; ++k) {
    if (!j[k].is_number()) return fail(ErrorCode::kParse, std::string(what) + " must be numbers");
    v[k] = j[k].get<double>();
  }
  return v;
}
}  // namespace

Json scene_to_json(const Scene& scene) {
  Json views = Json::array();
  for (const auto& v : scene.views) {
    const auto& k = v.camera.intrinsics;
    views.push_back({{"name", v.name},
                     {"width", k.width},
                     {"height", k.height},
                     {"fx", k.fx},
                     {"fy", k.fy},
                     {"cx", k.cx},
                     {"cy", k.cy},
                     {"cam_from_world",
                      {{"R", mat3_json(v.camera.cam_from_world.R)},
                       {"t", vec3_json(v.camera.cam_from_world.t)}}},
                     {"split", v.split == Split::kTrain ? "train" : "test"},
                     {"masks",
                      {{"object", v.has_object_mask},
                       {"ignore", v.has_ignore_mask},
                       {"distractor_gt", v.has_distractor_gt}}}});
  }
  const auto& n = scene.normalization;
  return Json{{"layout_version", kRunDirLayoutVersion},
              {"source", {{"kind", scene.source_kind}, {"path", scene.source_path}}},
              {"normalization",
               {{"method", n.method},
                {"scale", n.normalized_from_world.scale},
                {"R", mat3_json(n.normalized_from_world.R)},
                {"t", vec3_json(n.normalized_from_world.t)},
                {"camera_radius", n.camera_radius}}},
              {"num_points", scene.points.size()},
              {"views", views}};
}

namespace {
Result<Scene> scene_from_json_fields(const Json& j, std::string_view source) {
  const std::string src(source);
  Scene scene;
  if (!j.is_object()) return fail(ErrorCode::kParse, src + ": top level must be an object");
  const int layout = j.value("layout_version", -1);
  if (layout != kRunDirLayoutVersion)
    return fail(ErrorCode::kUnsupported, src + ": layout_version " + std::to_string(layout) +
                                             ", this build reads " +
                                             std::to_string(kRunDirLayoutVersion));
  if (j.contains("source")) {
    scene.source_kind = j["source"].value("kind", "");
    scene.source_path = j["source"].value("path", "");
  }
  const auto norm = MVGSR_TRY(json_get<Json>(j, "normalization", source));
  scene.normalization.method = norm.value("method", "cameras");
  scene.normalization.camera_radius = norm.value("camera_radius", 1.0);
  scene.normalization.normalized_from_world.scale = norm.value("scale", 1.0);
  scene.normalization.normalized_from_world.R =
      MVGSR_TRY_CTX(mat3_from(norm.value("R", Json()), "normalization.R"), src);
  scene.normalization.normalized_from_world.t =
      MVGSR_TRY_CTX(vec3_from(norm.value("t", Json()), "normalization.t"), src);
  const auto views = MVGSR_TRY(json_get<Json>(j, "views", source));
  if (!views.is_array()) return fail(ErrorCode::kParse, src + ": views must be an array");
  for (std::size_t i = 0; i < views.size(); ++i) {
    const auto& vj = views[i];
    const std::string ctx = src + ": views[" + std::to_string(i) + "]";
    View v;
    v.name = MVGSR_TRY(json_get<std::string>(vj, "name", ctx));
    auto& k = v.camera.intrinsics;
    k.width = MVGSR_TRY(json_get<int>(vj, "width", ctx));
    k.height = MVGSR_TRY(json_get<int>(vj, "height", ctx));
    k.fx = MVGSR_TRY(json_get<double>(vj, "fx", ctx));
    k.fy = MVGSR_TRY(json_get<double>(vj, "fy", ctx));
    k.cx = MVGSR_TRY(json_get<double>(vj, "cx", ctx));
    k.cy = MVGSR_TRY(json_get<double>(vj, "cy", ctx));
    MVGSR_TRY_VOID_CTX(k.validate(), ctx);
    const auto pose = MVGSR_TRY(json_get<Json>(vj, "cam_from_world", ctx));
    v.camera.cam_from_world.R =
        MVGSR_TRY_CTX(mat3_from(pose.value("R", Json()), "cam_from_world.R"), ctx);
    v.camera.cam_from_world.t =
        MVGSR_TRY_CTX(vec3_from(pose.value("t", Json()), "cam_from_world.t"), ctx);
    const std::string split = vj.value("split", "train");
    if (split != "train" && split != "test")
      return fail(ErrorCode::kParse, ctx + ": split must be train or test");
    v.split = split == "train" ? Split::kTrain : Split::kTest;
    if (vj.contains("masks")) {
      v.has_object_mask = vj["masks"].value("object", false);
      v.has_ignore_mask = vj["masks"].value("ignore", false);
      v.has_distractor_gt = vj["masks"].value("distractor_gt", false);
    }
    scene.views.push_back(std::move(v));
  }
  return scene;
}
}  // namespace

Result<Scene> scene_from_json(const Json& j, std::string_view source) {
  return json_guard(source, [&] { return scene_from_json_fields(j, source); });
}

Json neighbors_to_json(const Scene& scene, const std::vector<std::vector<ViewIdx>>& nbrs,
                       const NeighborOptions& o) {
  Json list = Json::object();
  for (std::size_t i = 0; i < scene.views.size(); ++i) {
    Json names = Json::array();
    for (const auto n : nbrs[i]) names.push_back(scene.views[n.value()].name);
    list[scene.views[i].name] = names;
  }
  return Json{{"options",
               {{"max_neighbors", o.max_neighbors},
                {"max_angle_deg", o.max_angle_deg},
                {"min_distance", o.min_distance},
                {"max_distance", o.max_distance}}},
              {"neighbors", list}};
}

Result<std::vector<std::vector<ViewIdx>>> load_neighbors(const RunDir& run, const Scene& scene) {
  const auto path = run.scene().neighbors_json();
  const auto j = MVGSR_TRY(read_json(path));
  const auto list = MVGSR_TRY(json_get<Json>(j, "neighbors", path.string()));
  std::vector<std::vector<ViewIdx>> out(scene.views.size());
  for (std::size_t i = 0; i < scene.views.size(); ++i) {
    const auto it = list.find(scene.views[i].name);
    if (it == list.end())
      return fail(ErrorCode::kInconsistent,
                  path.string() + ": no entry for view " + scene.views[i].name);
    for (const auto& name : *it) {
      const auto nm = name.get<std::string>();
      const auto pos = std::find_if(scene.views.begin(), scene.views.end(),
                                    [&](const View& v) { return v.name == nm; });
      if (pos == scene.views.end())
        return fail(ErrorCode::kInconsistent, path.string() + ": unknown view " + nm);
      out[i].emplace_back(static_cast<std::uint32_t>(pos - scene.views.begin()));
    }
  }
  return out;
}

}  // namespace mvgsr
