#pragma once
/// The state mvgsr-view works on, shared by the window and the headless mode: the target's model
/// (reloaded when its file changes), the run's training cameras, per-Gaussian tags (multi-view
/// contribution counts, near-camera flags, the crop-box selection), edits with undo, and the
/// render loop pieces that do not depend on a window (path choice, headless screenshots).

#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/view/modes.h"
#include "mvgsr/view/renderer.h"
#include "mvgsr/view/viewer_data.h"

namespace mvgsr::view {

class ViewerSession {
 public:
  /// Opens a model file or a run directory (see resolve_target). `max_gaussians` > 0 keeps an
  /// evenly strided subset of that size (for benchmarks). Errors name the file.
  [[nodiscard]] static Result<ViewerSession> open(const std::filesystem::path& target,
                                                  const std::filesystem::path& scene_run = {},
                                                  std::size_t max_gaussians = 0);

  /// Watch mode: for a run, follows the newest model file; reloads it when it changed since the
  /// last load. Returns true when a new model was loaded (tags are then reset). A file that fails
  /// to parse (never the case for mvgsr's atomic writes) is reported and the old model kept.
  [[nodiscard]] Result<bool> reload_if_changed();

  [[nodiscard]] std::shared_ptr<const GaussianSet> model() const { return model_; }
  [[nodiscard]] const std::filesystem::path& model_path() const { return watch_.path(); }
  [[nodiscard]] const ViewerTarget& target() const { return target_; }
  /// Training views of the run (empty for a bare model file).
  [[nodiscard]] const std::vector<View>& train_views() const { return train_views_; }
  [[nodiscard]] const std::vector<Camera>& train_cameras() const { return train_cameras_; }
  [[nodiscard]] const std::optional<TriangleMesh>& mesh() const { return mesh_; }

  [[nodiscard]] GaussianTags& tags() { return tags_; }
  [[nodiscard]] const GaussianTags& tags() const { return tags_; }
  /// Fills the contribution tag: training views with max T·α > `threshold` (needs a run).
  [[nodiscard]] Result<void> compute_contribution(float threshold = 0.5f, int threads = 0);
  [[nodiscard]] bool has_contribution() const { return has_contribution_; }
  /// Fills the near-camera tag: within `radius` of a training camera centre.
  void tag_near(float radius);
  /// Selects the Gaussians inside [lo, hi]; returns how many.
  std::size_t select_box(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi);
  /// Deletes the selected Gaussians (`inside` true) or the unselected ones; returns how many were
  /// removed. The previous model is kept for undo().
  std::size_t delete_selection(bool inside);
  bool undo();
  /// Writes the current model as a standard .ply (atomically).
  [[nodiscard]] Result<void> save(const std::filesystem::path& path) const;

  /// The 1st–99th percentile box of the Gaussian means.
  [[nodiscard]] std::pair<Eigen::Vector3f, Eigen::Vector3f> bounds() const;
  /// A camera looking at the scene: the mvgsr-render orbit at angle 0 for a run, else framing the
  /// bounds.
  [[nodiscard]] ViewCamera default_camera() const;
  /// Training view `index` resized to (width, height) when they are > 0. Errors:
  /// kInvalidArgument when out of range or there are no training views.
  [[nodiscard]] Result<Camera> train_camera(int index, int width = 0, int height = 0) const;
  /// The orbit camera of mvgsr-render at `degrees`, with the first training view's intrinsics
  /// resized to (width, height) (or a 0.8 rad field of view without a run).
  [[nodiscard]] Camera orbit_camera(double degrees, int width, int height) const;
  /// Typical camera distance (for frustum sizes and the floater radius).
  [[nodiscard]] double scene_scale() const;

 private:
  void set_model(GaussianSet model);
  ViewerTarget target_;
  FileWatch watch_{std::filesystem::path()};
  std::size_t max_gaussians_ = 0;
  std::shared_ptr<const GaussianSet> model_;
  std::shared_ptr<const GaussianSet> undo_;
  GaussianTags tags_;
  bool has_contribution_ = false;
  std::vector<View> train_views_;
  std::vector<Camera> train_cameras_;
  std::optional<TriangleMesh> mesh_;
};

/// Renders a few frames in each path and returns the faster (with both median times in ms).
struct PathChoice {
  RenderPath path = RenderPath::kCpu;
  double gl_ms = 0, cpu_ms = 0;
};
[[nodiscard]] Result<PathChoice> choose_path(SceneRenderer& renderer, const Camera& camera,
                                             FrameSettings settings, int frames = 3);

struct HeadlessOptions {
  std::filesystem::path target;
  std::filesystem::path scene_run;
  std::filesystem::path screenshot;  ///< PNG to write (empty: none)
  int width = 0, height = 0;         ///< 0: the training view's size (else 800×600)
  int view = -1;                     ///< training-view index; −1: orbit
  double orbit_degrees = 0;
  RenderMode mode = RenderMode::kRgb;
  std::string path = "auto";  ///< auto | gl | cpu
  int bench_frames = 0;       ///< > 0: time this many frames per path and print
  Eigen::Vector3f background = Eigen::Vector3f::Zero();
  bool show_cameras = false;
  bool show_mesh = false;
  bool show_splats = true;
  bool mesh_grey = false;  ///< shade the mesh in grey instead of its vertex colours
  std::size_t max_gaussians = 0;
  float floater_radius = 0;    ///< 0: 0.15 × scene scale
  float contribution_cap = 2;  ///< contribution mode: views shown as "many" (blue)
  std::optional<std::pair<Eigen::Vector3f, Eigen::Vector3f>> crop;
  bool crop_keep_inside = true;  ///< with crop + save: keep inside (else delete inside)
  std::filesystem::path save;    ///< edited model to write
  int threads = 0;
};

struct HeadlessSummary {
  RenderPath path = RenderPath::kCpu;
  int width = 0, height = 0;
  std::size_t gaussians = 0;
  std::optional<double> gl_ms, cpu_ms;  ///< median frame times (bench) or the single frame's
  std::string renderer;                 ///< GL_RENDERER
  std::size_t removed = 0;              ///< by the crop
};

/// mvgsr-view --headless: surfaceless EGL, the same SceneRenderer as the window.
[[nodiscard]] Result<HeadlessSummary> run_headless(const HeadlessOptions& options);

}  // namespace mvgsr::view
