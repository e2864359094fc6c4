#pragma once
/// What mvgsr-view shows and how it follows a running job, without any GL: the target (a model
/// file or a run directory), the newest model in a run, file-change polling, the incremental
/// reader of progress.jsonl, the pipeline's current stage, the interactive camera, and the line
/// geometry of camera frustums and the crop box. The viewer never touches the trainer's memory:
/// files are the interface (the trainer replaces latest.ply atomically by rename).

#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/scene/scene.h"
#include "mvgsr/view/renderer.h"

namespace mvgsr::view {

/// A resolved target: the model to show and, for a run directory, its scene and mesh.
struct ViewerTarget {
  std::filesystem::path model;                ///< .ply (or .splat)
  std::optional<std::filesystem::path> run;   ///< run directory, when given one
  std::optional<Scene> scene;                 ///< the run's scene (cameras, images, masks)
  std::optional<std::filesystem::path> mesh;  ///< the newest <stage>/mesh.ply of the run
  bool follow_newest = false;  ///< the target was a run: watch mode follows its newest model
};

/// The newest model of a run: among <run>/<stage>/{point_cloud,latest}.ply, the most recently
/// modified. Errors: kNotFound naming the run when it has none.
[[nodiscard]] Result<std::filesystem::path> newest_model(const std::filesystem::path& run);

/// `target` is a model file or a run directory (`scene_run` optionally names the run whose
/// cameras go with a model file). Errors: kNotFound / kParse naming the file.
[[nodiscard]] Result<ViewerTarget> resolve_target(const std::filesystem::path& target,
                                                  const std::filesystem::path& scene_run = {});

/// Polls a file's modification time and size; changed() is true once per change (and on the
/// first call when the file exists).
class FileWatch {
 public:
  explicit FileWatch(std::filesystem::path path) : path_(std::move(path)) {}
  [[nodiscard]] bool changed();
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  void retarget(std::filesystem::path path);
  /// Forgets the last seen state, so the next changed() reports the file again (a failed load).
  void forget();

 private:
  std::filesystem::path path_;
  std::optional<std::filesystem::file_time_type> time_;
  std::uintmax_t size_ = 0;
};

/// Curves from progress.jsonl, read incrementally (only new complete lines each poll).
struct ProgressCurves {
  std::vector<float> iteration, loss, psnr, gaussians;
  std::string stage;  ///< "stage" of the last line
  long long done = 0, total = 0;
  double it_per_s = 0;
};

class ProgressReader {
 public:
  explicit ProgressReader(std::filesystem::path path) : path_(std::move(path)) {}
  /// Reads what was appended since the last call; returns true when something new arrived. A file
  /// that shrank (a new run) is read again from the start. Malformed lines are skipped.
  bool poll();
  [[nodiscard]] const ProgressCurves& curves() const { return curves_; }

 private:
  std::filesystem::path path_;
  std::uintmax_t offset_ = 0;
  std::string partial_;
  std::string curves_stage_;  ///< stage of the current curves
  ProgressCurves curves_;
};

/// The pipeline's stage in progress from <run>/pipeline.json ("train"), or the last finished one
/// with " (done)", or empty when the run has no pipeline.json.
[[nodiscard]] std::string pipeline_stage(const std::filesystem::path& run);

/// An orbit/fly camera around a target point with a world up axis.
struct ViewCamera {
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d(0, 0, 1);
  double yaw = 0, pitch = 0.3;  ///< radians: eye direction from the target
  double distance = 3;
  double fov_y = 0.8;  ///< radians
  /// Pose looking from eye = target + distance·dir(yaw, pitch) at the target.
  [[nodiscard]] Rigid3 pose() const;
  [[nodiscard]] Camera camera(int width, int height) const;
  [[nodiscard]] Eigen::Vector3d eye() const;
  void orbit(double dx_rad, double dy_rad);
  /// Fly-mode look: turns the view about the eye (the target moves, the eye stays).
  void look(double dx_rad, double dy_rad);
  /// Moves target and eye by screen-space fractions of the distance.
  void pan(double dx, double dy);
  void zoom(double factor);
  /// Fly: moves the eye (and target) along the view axes by scene units.
  void fly(double forward, double right, double upward);
  /// Takes the pose of `camera` (target at `distance` in front of it) and its vertical field of
  /// view.
  void set_from(const Camera& camera, double distance);
};

/// Pairs of line vertices: each camera as a frustum pyramid of depth `scale` (its image aspect),
/// `highlight` in yellow.
[[nodiscard]] std::vector<LineVertex> frustum_lines(std::span<const Camera> cameras, float scale,
                                                    int highlight = -1);
/// The 12 edges of the box [lo, hi].
void append_box_lines(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi,
                      const Eigen::Vector3f& colour, std::vector<LineVertex>& out);

/// Index of the camera whose centre projects nearest to pixel (x, y) of `view`, within
/// `max_pixels`; nullopt when none does.
[[nodiscard]] std::optional<int> pick_camera(const Camera& view, std::span<const Camera> cameras,
                                             double x, double y, double max_pixels = 20);

}  // namespace mvgsr::view
