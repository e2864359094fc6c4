#include "mvgsr/view/viewer_data.h"

#include <cmath>
#include <fstream>
#include <system_error>

#include "mvgsr/core/json.h"
#include "mvgsr/tools/import.h"

namespace mvgsr::view {

namespace fs = std::filesystem;

namespace {
/// The newest file named one of `names` in the immediate stage folders of `run`.
std::optional<fs::path> newest_in_stages(const fs::path& run,
                                         std::initializer_list<const char*> names) {
  std::optional<fs::path> best;
  fs::file_time_type best_time{};
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(run, ec)) {
    if (!entry.is_directory(ec)) continue;
    for (const char* name : names) {
      const fs::path p = entry.path() / name;
      const auto t = fs::last_write_time(p, ec);
      if (ec) {
        ec.clear();
        continue;
      }
      if (!best || t > best_time) {
        best = p;
        best_time = t;
      }
    }
  }
  return best;
}
}  // namespace

Result<fs::path> newest_model(const fs::path& run) {
  auto p = newest_in_stages(run, {"point_cloud.ply", "latest.ply"});
  if (!p)
    return fail(ErrorCode::kNotFound,
                run.string() + ": no <stage>/point_cloud.ply or <stage>/latest.ply in this run");
  return *p;
}

Result<ViewerTarget> resolve_target(const fs::path& target, const fs::path& scene_run) {
  std::error_code ec;
  if (!fs::exists(target, ec))
    return fail(ErrorCode::kNotFound, target.string() + ": no such file or directory");
  ViewerTarget t;
  fs::path run = scene_run;
  if (fs::is_directory(target, ec)) {
    run = target;
    t.follow_newest = true;
    t.model = MVGSR_TRY(newest_model(target));
  } else {
    t.model = target;
  }
  if (!run.empty()) {
    t.run = run;
    if (fs::exists(run / "scene" / "scene.json", ec))
      t.scene = MVGSR_TRY(tools::load_scene(RunDir(run)));
    t.mesh = newest_in_stages(run, {"mesh.ply"});
  }
  return t;
}

bool FileWatch::changed() {
  std::error_code ec;
  const auto t = fs::last_write_time(path_, ec);
  if (ec) return false;
  const auto size = fs::file_size(path_, ec);
  if (ec) return false;
  if (time_ && *time_ == t && size_ == size) return false;
  time_ = t;
  size_ = size;
  return true;
}

void FileWatch::forget() {
  time_.reset();
}

void FileWatch::retarget(fs::path path) {
  if (path == path_) return;
  path_ = std::move(path);
  time_.reset();
}

bool ProgressReader::poll() {
  std::error_code ec;
  const auto size = fs::file_size(path_, ec);
  if (ec) return false;
  if (size < offset_) {  // truncated or replaced: start over
    offset_ = 0;
    partial_.clear();
    curves_ = {};
  }
  if (size == offset_) return false;
  std::ifstream in(path_, std::ios::binary);
  if (!in) return false;
  in.seekg(static_cast<std::streamoff>(offset_));
  std::string chunk(static_cast<std::size_t>(size - offset_), '\0');
  in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
  chunk.resize(static_cast<std::size_t>(in.gcount()));
  offset_ += chunk.size();
  partial_ += chunk;
  bool any = false;
  std::size_t start = 0;
  for (std::size_t nl; (nl = partial_.find('\n', start)) != std::string::npos; start = nl + 1) {
    const std::string_view line(partial_.data() + start, nl - start);
    auto j = parse_json(line, path_.string());
    if (!j || !j->is_object()) continue;
    const Json& o = *j;
    const std::string stage = o.contains("stage") && o["stage"].is_string()
                                  ? o["stage"].get<std::string>()
                                  : curves_.stage;
    if (o.contains("iteration") && o.contains("loss")) {
      // A new stage, or the same stage run again, restarts its iteration count: new curves.
      const float iteration = json_value_or(o, "iteration", 0.f);
      if (stage != curves_stage_ ||
          (!curves_.iteration.empty() && iteration < curves_.iteration.back()))
        curves_.iteration.clear(), curves_.loss.clear(), curves_.psnr.clear(),
            curves_.gaussians.clear();
      curves_stage_ = stage;
    }
    curves_.stage = stage;
    curves_.done = json_value_or(o, "done", curves_.done);
    curves_.total = json_value_or(o, "total", curves_.total);
    curves_.it_per_s = json_value_or(o, "it_per_s", curves_.it_per_s);
    if (o.contains("iteration") && o.contains("loss")) {
      curves_.iteration.push_back(json_value_or(o, "iteration", 0.f));
      curves_.loss.push_back(json_value_or(o, "loss", 0.f));
      curves_.psnr.push_back(json_value_or(o, "psnr", 0.f));
      curves_.gaussians.push_back(json_value_or(o, "gaussians", 0.f));
    }
    any = true;
  }
  partial_.erase(0, start);
  return any;
}

std::string pipeline_stage(const fs::path& run) {
  auto j = read_json(run / "pipeline.json");
  if (!j || !j->is_object()) return {};
  std::string last_done;
  double last_time = -1;
  for (const auto& [name, st] : j->items()) {
    if (!st.is_object()) continue;
    if (!json_value_or(st, "finished", false)) return name;
    const double t = json_value_or(st, "finished_unix", 0.0);
    if (t >= last_time) last_done = name, last_time = t;
  }
  return last_done.empty() ? std::string() : last_done + " (done)";
}

Eigen::Vector3d ViewCamera::eye() const {
  const Eigen::Vector3d a = up.unitOrthogonal(), b = up.cross(a);
  const Eigen::Vector3d dir =
      std::cos(pitch) * (std::cos(yaw) * a + std::sin(yaw) * b) + std::sin(pitch) * up;
  return target + distance * dir;
}

Rigid3 ViewCamera::pose() const {
  return look_at(eye(), target, up);
}

Camera ViewCamera::camera(int width, int height) const {
  Camera c;
  const double f = 0.5 * height / std::tan(0.5 * fov_y);
  c.intrinsics = {width, height, f, f, 0.5 * width, 0.5 * height};
  c.cam_from_world = pose();
  return c;
}

void ViewCamera::orbit(double dx, double dy) {
  yaw += dx;
  pitch = std::clamp(pitch + dy, -1.55, 1.55);
}

void ViewCamera::look(double dx, double dy) {
  const Eigen::Vector3d e = eye();
  orbit(dx, -dy);
  target += e - eye();
}

void ViewCamera::pan(double dx, double dy) {
  const Rigid3 p = pose();
  const Eigen::Vector3d right = p.R.row(0).transpose(), down = p.R.row(1).transpose();
  target += distance * (-dx * right - dy * down);
}

void ViewCamera::zoom(double factor) {
  distance = std::clamp(distance * factor, 1e-3, 1e4);
}

void ViewCamera::fly(double forward, double right, double upward) {
  const Rigid3 p = pose();
  target += forward * p.R.row(2).transpose() + right * p.R.row(0).transpose() -
            upward * p.R.row(1).transpose();
}

void ViewCamera::set_from(const Camera& cam, double dist) {
  const Eigen::Vector3d c = cam.center_in_world(), fwd = cam.view_dir_in_world();
  distance = dist;
  target = c + dist * fwd;
  const Eigen::Vector3d dir = -fwd;  // from target to eye
  const Eigen::Vector3d a = up.unitOrthogonal(), b = up.cross(a);
  pitch = std::asin(std::clamp(dir.dot(up), -1.0, 1.0));
  yaw = std::atan2(dir.dot(b), dir.dot(a));
  fov_y = 2 * std::atan(0.5 * cam.intrinsics.height / cam.intrinsics.fy);
}

std::vector<LineVertex> frustum_lines(std::span<const Camera> cameras, float scale, int highlight) {
  std::vector<LineVertex> out;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const Camera& c = cameras[i];
    const Eigen::Vector3f colour = static_cast<int>(i) == highlight
                                       ? Eigen::Vector3f(1.f, 0.9f, 0.1f)
                                       : Eigen::Vector3f(0.3f, 0.7f, 1.f);
    const auto& k = c.intrinsics;
    const Eigen::Vector3f o = c.center_in_world().cast<float>();
    std::array<Eigen::Vector3f, 4> corners;
    const std::array<std::array<double, 2>, 4> px = {
        {{0, 0}, {double(k.width), 0}, {double(k.width), double(k.height)}, {0, double(k.height)}}};
    for (int j = 0; j < 4; ++j) {
      const Vec3 r = c.ray_in_world(px[j][0], px[j][1]);  // z_cam = 1
      corners[j] = o + scale * r.cast<float>();
    }
    for (int j = 0; j < 4; ++j) {
      out.push_back({o, colour});
      out.push_back({corners[j], colour});
      out.push_back({corners[j], colour});
      out.push_back({corners[(j + 1) % 4], colour});
    }
  }
  return out;
}

void append_box_lines(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
                      const Eigen::Vector3f& colour, std::vector<LineVertex>& out) {
  const auto corner = [&](int m) {
    return Eigen::Vector3f(m & 1 ? hi.x() : lo.x(), m & 2 ? hi.y() : lo.y(),
                           m & 4 ? hi.z() : lo.z());
  };
  for (int a = 0; a < 8; ++a)
    for (int bit = 1; bit < 8; bit <<= 1)
      if (!(a & bit)) {
        out.push_back({corner(a), colour});
        out.push_back({corner(a | bit), colour});
      }
}

std::optional<int> pick_camera(const Camera& view, std::span<const Camera> cameras, double x,
                               double y, double max_pixels) {
  std::optional<int> best;
  double best_d = max_pixels;
  for (std::size_t i = 0; i < cameras.size(); ++i) {
    const Vec3 p = view.project(cameras[i].center_in_world());
    if (!(p.z() > 0)) continue;
    const double d = std::hypot(p.x() - x, p.y() - y);
    if (d <= best_d) {
      best_d = d;
      best = static_cast<int>(i);
    }
  }
  return best;
}

}  // namespace mvgsr::view
