#include "mvgsr/view/session.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "mvgsr/core/log.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/image_io.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/splat/cpu_rasterizer.h"
#include "mvgsr/tools/render_eval.h"
#include "mvgsr/view/egl_context.h"
#include "mvgsr/view/gl.h"

namespace mvgsr::view {

namespace fs = std::filesystem;

namespace {
Result<GaussianSet> read_model(const fs::path& path) {
  if (path.extension() == ".splat") return read_splat(path);
  return read_gaussian_ply(path);
}

GaussianSet strided_subset(const GaussianSet& g, std::size_t keep) {
  std::vector<std::size_t> idx(keep);
  for (std::size_t j = 0; j < keep; ++j) idx[j] = j * g.size() / keep;
  return gather_gaussians(g, idx);
}

/// Area-weighted vertex normals for meshes stored without them.
void ensure_normals(TriangleMesh& m) {
  if (m.normals.size() == m.vertices.size()) return;
  m.normals.assign(m.vertices.size(), Eigen::Vector3f::Zero());
  for (const auto& f : m.faces) {
    const Eigen::Vector3f n =
        (m.vertices[f[1]] - m.vertices[f[0]]).cross(m.vertices[f[2]] - m.vertices[f[0]]);
    for (int k = 0; k < 3; ++k) m.normals[f[k]] += n;
  }
  for (auto& n : m.normals)
    n = n.norm() > 0 ? Eigen::Vector3f(n.normalized()) : Eigen::Vector3f(0, 0, 1);
}

GaussianSet keep_where(const GaussianSet& g, const std::vector<std::uint8_t>& keep) {
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < g.size(); ++i)
    if (keep[i]) idx.push_back(i);
  return gather_gaussians(g, idx);
}

Intrinsics resized_or_same(const Intrinsics& k, int w, int h) {
  return (w > 0 && h > 0) ? k.resized(w, h) : k;
}
}  // namespace

Result<ViewerSession> ViewerSession::open(const fs::path& target, const fs::path& scene_run,
                                          std::size_t max_gaussians) {
  ViewerSession s;
  s.target_ = MVGSR_TRY(resolve_target(target, scene_run));
  s.max_gaussians_ = max_gaussians;
  if (s.target_.scene) {
    for (const ViewIdx vi : s.target_.scene->indices(Split::kTrain)) {
      s.train_views_.push_back(s.target_.scene->view(vi));
      s.train_cameras_.push_back(s.target_.scene->view(vi).camera);
    }
  }
  if (s.target_.mesh) {
    auto mesh = read_mesh(*s.target_.mesh);
    if (mesh) {
      ensure_normals(*mesh);
      s.mesh_ = std::move(*mesh);
    } else {
      log::warn("{}", mesh.error().what());
    }
  }
  s.watch_.retarget(s.target_.model);
  GaussianSet model = MVGSR_TRY(read_model(s.target_.model));
  (void)s.watch_.changed();
  s.set_model(std::move(model));
  return s;
}

void ViewerSession::set_model(GaussianSet model) {
  if (max_gaussians_ > 0 && model.size() > max_gaussians_)
    model = strided_subset(model, max_gaussians_);
  model_ = std::make_shared<const GaussianSet>(std::move(model));
  tags_.reset(model_->size());
  has_contribution_ = false;
}

Result<bool> ViewerSession::reload_if_changed() {
  if (target_.follow_newest) {
    auto newest = newest_model(*target_.run);
    if (newest) watch_.retarget(*newest);
  }
  if (!watch_.changed()) return false;
  auto model = read_model(watch_.path());
  if (!model) {
    log::warn("keeping the previous model: {}", model.error().what());
    watch_.forget();  // try again at the next poll
    return false;
  }
  undo_.reset();
  set_model(std::move(*model));
  return true;
}

Result<void> ViewerSession::compute_contribution(float threshold, int threads) {
  if (train_cameras_.empty())
    return fail(ErrorCode::kInvalidArgument,
                "multi-view contribution needs a run directory with training cameras");
  splat::CpuRasterizer raster;
  splat::ForwardOutput scratch;
  splat::RenderOptions ro;
  ro.threads = threads;
  const auto counts = MVGSR_TRY(
      splat::count_contributing_views(raster, *model_, train_cameras_, ro, threshold, scratch));
  for (std::size_t i = 0; i < counts.size(); ++i)
    tags_.values[4 * i] = static_cast<float>(counts[i]);
  has_contribution_ = true;
  return ok();
}

void ViewerSession::tag_near(float radius) {
  std::vector<Vec3> centres;
  for (const auto& c : train_cameras_) centres.push_back(c.center_in_world());
  tag_near_cameras(*model_, centres, radius, tags_);
}

std::size_t ViewerSession::select_box(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  return tag_in_box(*model_, lo, hi, tags_);
}

std::size_t ViewerSession::delete_selection(bool inside) {
  std::vector<std::uint8_t> keep(model_->size());
  std::size_t removed = 0;
  for (std::size_t i = 0; i < keep.size(); ++i) {
    const bool selected = tags_.values[4 * i + 2] > 0.5f;
    keep[i] = inside ? !selected : selected;
    removed += !keep[i];
  }
  if (removed == 0) return 0;
  GaussianTags old = tags_;
  undo_ = model_;
  model_ = std::make_shared<const GaussianSet>(keep_where(*model_, keep));
  tags_.reset(model_->size());
  std::size_t j = 0;
  for (std::size_t i = 0; i < keep.size(); ++i)
    if (keep[i]) {
      std::copy_n(&old.values[4 * i], 4, &tags_.values[4 * j]);
      tags_.values[4 * j + 2] = 0.f;
      ++j;
    }
  return removed;
}

bool ViewerSession::undo() {
  if (!undo_) return false;
  model_ = std::exchange(undo_, nullptr);
  tags_.reset(model_->size());
  has_contribution_ = false;
  return true;
}

Result<void> ViewerSession::save(const fs::path& path) const {
  return write_gaussian_ply(path, *model_);
}

std::pair<Eigen::Vector3f, Eigen::Vector3f> ViewerSession::bounds() const {
  const std::size_t n = model_->size();
  if (n == 0) return {Eigen::Vector3f::Constant(-1), Eigen::Vector3f::Constant(1)};
  Eigen::Vector3f lo, hi;
  std::vector<float> v(n);
  for (int k = 0; k < 3; ++k) {
    for (std::size_t i = 0; i < n; ++i) v[i] = model_->means[3 * i + k];
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(n / 100), v.end());
    lo[k] = v[n / 100];
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(n * 99 / 100), v.end());
    hi[k] = v[n * 99 / 100];
  }
  return {lo, hi};
}

double ViewerSession::scene_scale() const {
  if (!train_cameras_.empty()) {
    double sum = 0;
    for (const auto& c : train_cameras_) sum += c.center_in_world().norm();
    return sum / static_cast<double>(train_cameras_.size());
  }
  const auto [lo, hi] = bounds();
  return std::max(1e-3, 1.5 * static_cast<double>((hi - lo).norm()));
}

ViewCamera ViewerSession::default_camera() const {
  ViewCamera vc;
  if (!train_cameras_.empty()) {
    const tools::OrbitFrame f = tools::orbit_frame(train_cameras_);
    vc.up = f.up;
    Camera c;
    c.intrinsics = train_cameras_.front().intrinsics;
    c.cam_from_world = f.pose(0);
    vc.set_from(c, std::hypot(f.radius, f.height));
    return vc;
  }
  const auto [lo, hi] = bounds();
  vc.target = (0.5f * (lo + hi)).cast<double>();
  vc.distance = std::max(1e-3, 1.2 * static_cast<double>((hi - lo).norm()));
  vc.up = Vec3(0, -1, 0);  // OpenCV-style data (COLMAP, mvgsr-synth): image up is −y
  return vc;
}

Result<Camera> ViewerSession::train_camera(int index, int width, int height) const {
  if (train_cameras_.empty())
    return fail(ErrorCode::kInvalidArgument,
                "--view needs a run directory with training views (pass the run, or --run)");
  if (index < 0 || index >= static_cast<int>(train_cameras_.size()))
    return fail(ErrorCode::kInvalidArgument,
                "--view " + std::to_string(index) + " out of range: the run has " +
                    std::to_string(train_cameras_.size()) + " training views");
  Camera c = train_cameras_[static_cast<std::size_t>(index)];
  c.intrinsics = resized_or_same(c.intrinsics, width, height);
  return c;
}

Camera ViewerSession::orbit_camera(double degrees, int width, int height) const {
  const double a = degrees * std::numbers::pi / 180.0;
  if (!train_cameras_.empty()) {
    const tools::OrbitFrame f = tools::orbit_frame(train_cameras_);
    return {resized_or_same(train_cameras_.front().intrinsics, width, height), f.pose(a)};
  }
  ViewCamera vc = default_camera();
  vc.yaw += a;
  return vc.camera(width > 0 ? width : 800, height > 0 ? height : 600);
}

Result<PathChoice> choose_path(SceneRenderer& renderer, const Camera& camera,
                               FrameSettings settings, int frames) {
  PathChoice c;
  if (!renderer.gl_path_available()) {
    c.gl_ms = std::numeric_limits<double>::infinity();
    settings.path = RenderPath::kCpu;
    const FrameStats st = MVGSR_TRY(renderer.render(camera, settings));
    c.cpu_ms = st.total_ms;
    return c;
  }
  for (RenderPath p : {RenderPath::kGl, RenderPath::kCpu}) {
    settings.path = p;
    std::vector<double> t;
    for (int f = 0; f < std::max(frames, 1) + 1; ++f) {  // first frame warms up
      const FrameStats st = MVGSR_TRY(renderer.render(camera, settings));
      if (f > 0) t.push_back(st.total_ms);
    }
    std::nth_element(t.begin(), t.begin() + static_cast<std::ptrdiff_t>(t.size() / 2), t.end());
    (p == RenderPath::kGl ? c.gl_ms : c.cpu_ms) = t[t.size() / 2];
  }
  c.path = c.gl_ms < c.cpu_ms ? RenderPath::kGl : RenderPath::kCpu;
  return c;
}

Result<HeadlessSummary> run_headless(const HeadlessOptions& o) {
  // Everything is checked before anything is written: a bad input leaves no file behind.
  if ((o.width > 0) != (o.height > 0))
    return fail(ErrorCode::kInvalidArgument, "--size needs both width and height");
  std::optional<RenderPath> forced;
  if (o.path != "auto") forced = MVGSR_TRY(parse_render_path(o.path));
  if (o.crop) {
    const auto& [lo, hi] = *o.crop;
    if (!lo.allFinite() || !hi.allFinite() || (lo.array() > hi.array()).any())
      return fail(ErrorCode::kInvalidArgument,
                  "--crop needs finite minx,miny,minz,maxx,maxy,maxz with min <= max on each axis");
  }
  if (!o.save.empty() && o.save.extension() != ".ply")
    return fail(
        ErrorCode::kInvalidArgument,
        o.save.string() + ": --save writes a standard 3DGS .ply (use mvgsr-convert for .splat)");
  if (!o.save.empty() && o.max_gaussians > 0)
    return fail(ErrorCode::kInvalidArgument,
                "--save with --max-gaussians would save the subset; drop one of them");
  const bool render = !o.screenshot.empty() || o.bench_frames > 0;
  ViewerSession session = MVGSR_TRY(ViewerSession::open(o.target, o.scene_run, o.max_gaussians));
  HeadlessSummary sum;
  if (o.crop) {
    session.select_box(o.crop->first, o.crop->second);
    sum.removed = session.delete_selection(!o.crop_keep_inside);
    if (session.model()->size() == 0)
      return fail(ErrorCode::kInvalidArgument, "--crop keeps no Gaussians (check the box)");
  }
  sum.gaussians = session.model()->size();
  if (render) {
    const Camera camera = o.view >= 0 ? MVGSR_TRY(session.train_camera(o.view, o.width, o.height))
                                      : session.orbit_camera(o.orbit_degrees, o.width, o.height);
    if (o.mode == RenderMode::kContribution)
      MVGSR_TRY_VOID(session.compute_contribution(0.5f, o.threads));
    if (o.mode == RenderMode::kFloaters)
      session.tag_near(o.floater_radius > 0 ? o.floater_radius
                                            : static_cast<float>(0.15 * session.scene_scale()));

    EglContext context = MVGSR_TRY(EglContext::create());
    SceneRenderer renderer = MVGSR_TRY(SceneRenderer::create());
    sum.renderer = gl_renderer_string();
    renderer.set_model(session.model());
    renderer.set_tags(session.tags());
    if (session.mesh()) renderer.set_mesh(*session.mesh());
    std::vector<LineVertex> lines;
    if (o.show_cameras)
      lines = frustum_lines(session.train_cameras(),
                            static_cast<float>(0.08 * session.scene_scale()), o.view);
    if (o.crop) append_box_lines(o.crop->first, o.crop->second, {1.f, 0.55f, 0.1f}, lines);
    renderer.set_lines(lines);

    const int W = camera.intrinsics.width, H = camera.intrinsics.height;
    RenderTarget target = MVGSR_TRY(RenderTarget::create(W, H));
    target.bind();
    FrameSettings fs;
    fs.background = o.background;
    fs.mode.mode = o.mode;
    std::tie(fs.mode.depth_near, fs.mode.depth_far) = depth_range(*session.model(), camera);
    std::tie(fs.mode.size_lo, fs.mode.size_hi) = size_range(*session.model());
    fs.mode.contribution_cap = o.contribution_cap;
    fs.show_mesh = o.show_mesh;
    fs.show_splats = o.show_splats;
    fs.mesh_vertex_colours = !o.mesh_grey;
    fs.cpu_threads = o.threads;
    // Screenshots default to the CPU path: the rasterizer's exact image, on every machine.
    sum.path = RenderPath::kCpu;
    if (o.bench_frames > 0) {
      const PathChoice pc = MVGSR_TRY(choose_path(renderer, camera, fs, o.bench_frames));
      sum.gl_ms = pc.gl_ms;
      sum.cpu_ms = pc.cpu_ms;
      sum.path = pc.path;
    }
    if (forced) sum.path = *forced;
    fs.path = sum.path;
    target.bind();
    const FrameStats st = MVGSR_TRY(renderer.render(camera, fs));
    if (!sum.gl_ms && sum.path == RenderPath::kGl) sum.gl_ms = st.total_ms;
    if (!sum.cpu_ms && sum.path == RenderPath::kCpu) sum.cpu_ms = st.total_ms;
    sum.width = W;
    sum.height = H;
    if (!o.screenshot.empty()) MVGSR_TRY_VOID(write_image(o.screenshot, target.read(3)));
  }
  if (!o.save.empty()) MVGSR_TRY_VOID(session.save(o.save));
  return sum;
}

}  // namespace mvgsr::view
