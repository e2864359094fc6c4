#pragma once
/// `mvgsr-render`: renders a trained model for train, test or all views, or along an orbit:
///   <run>/<out>/<set>/<name>_rgb.png, _alpha.png, _normal.png (camera-space normal as colour),
///   _depth.png (colour-mapped for viewing) and _depth.tiff (planar depth, 32-bit float, lossless).
///   Each set is written into a staging folder and swapped in whole (other sets of the stage stay),
///   then <run>/<out>/manifest.json about it; <out> is checked by validate_stage_folders().
/// `mvgsr-eval images`: PSNR and SSIM (scikit-image convention) of the test views against the
/// scene's images, per view and mean, as eval/images.csv and eval/images.json (training or all
/// views: eval/images_train.*, eval/images_all.*).
/// `mvgsr-eval geometry`: Chamfer / F1 of a mesh against the scene's GT mesh (libs/recon).

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/scene/scene.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

enum class ViewSet { kTrain, kTest, kAll, kOrbit };

struct RenderToolOptions {
  std::filesystem::path run_dir;
  std::filesystem::path model;  ///< .ply; empty = <run>/<model_stage>/point_cloud.ply
  std::string model_stage = "train";
  std::string out_stage = "render";
  ViewSet views = ViewSet::kTest;
  int orbit_frames = 60;  ///< orbit: frames around the scene's up axis
  int sh_degree = -1;     ///< SH degree of the renders, −1..3 (−1: the model's; capped at it)
  int threads = 0;
  Eigen::Vector3f background = Eigen::Vector3f::Zero();
  [[nodiscard]] Result<void> validate() const;
};

struct RenderSummary {
  std::size_t frames = 0;
  double ms_per_frame = 0;
};

[[nodiscard]] Result<RenderSummary> run_render(const RenderToolOptions& options,
                                               const ToolContext& ctx);

/// The orbit mvgsr-render and mvgsr-view use: around the training cameras' mean up axis (the mean
/// of their −y axes) through the point nearest to all their optical axes (what they look at; the
/// origin when the axes are parallel), at their mean height and mean horizontal distance.
struct OrbitFrame {
  Vec3 up = Vec3(0, 0, 1);
  Vec3 target = Vec3::Zero();
  double height = 0;
  double radius = 3;
  /// The look-at pose at `angle` radians around the axis (angle 0 = frame 0 of orbit_cameras).
  [[nodiscard]] Rigid3 pose(double angle) const;
};
[[nodiscard]] OrbitFrame orbit_frame(std::span<const Camera> train_cameras);

/// `frames` cameras evenly spaced along orbit_frame(), with the first training view's intrinsics.
[[nodiscard]] std::vector<Camera> orbit_cameras(std::span<const Camera> train_cameras, int frames);

struct EvalImagesOptions {
  std::filesystem::path run_dir;
  std::filesystem::path model;
  std::string model_stage = "train";
  int threads = 0;
  int sh_degree = -1;  ///< SH degree of the renders, −1..3 (−1: the model's; capped at it)
  Eigen::Vector3f background = Eigen::Vector3f::Zero();
  ViewSet views = ViewSet::kTest;  ///< kTrain / kAll score the training views too (not kOrbit)
  /// Run dir whose photos are the GT, matched by view name; empty = this run's. The clean import
  /// of a robustified scene scores its training views against their distractor-free originals.
  std::filesystem::path reference;
};

/// Scores of one test view. Scenes with GT depth/normal maps (`scene/gt/<name>.npz`, made by
/// mvgsr-import for mvgsr-synth scenes) also get the geometry errors over pixels where the GT has
/// a surface and the render has alpha ≥ 0.5: mean |planar depth − GT depth| (normalised units)
/// and mean angle between the rendered and the GT normal (degrees).
struct ViewScore {
  std::string name;
  double psnr = 0, ssim = 0;
  /// PSNR over the view's object mask (DTU's masks), where the view has one: the object alone,
  /// without the background the captures also show.
  std::optional<double> psnr_object;
  std::optional<double> depth_abs_error, normal_angle_deg;
};

struct EvalImagesSummary {
  std::vector<ViewScore> views;
  double mean_psnr = 0, mean_ssim = 0;
  std::optional<double> mean_psnr_object;  ///< over the test views with object masks
  std::optional<double> mean_depth_abs_error, mean_normal_angle_deg;
};

[[nodiscard]] Result<EvalImagesSummary> run_eval_images(const EvalImagesOptions& options,
                                                        const ToolContext& ctx);

/// The image figures of one view as `mvgsr-eval images` reports them: PSNR and SSIM of the render
/// against the photo, and PSNR inside `object` when given. `mvgsr-train --eval-every` scores its
/// held-out views with the same function, so its log and eval/images.json agree.
[[nodiscard]] ViewScore score_image(std::string name, const ImageF& render, const ImageF& photo,
                                    const ImageU8* object, int threads);

/// The photo of `view` in `scene` (its RGB), checked to have the size of the view's camera, the
/// size it renders at. Errors: those of read_image; kInconsistent naming the file and both sizes.
[[nodiscard]] Result<ImageF> read_view_photo(const SceneLayout& scene, const View& view);
/// The object mask of `view` (scene/masks/object/<name>.png), checked the same way.
[[nodiscard]] Result<ImageU8> read_view_object_mask(const SceneLayout& scene, const View& view);

struct EvalGeometryOptions {
  std::filesystem::path run_dir;
  std::filesystem::path mesh;  ///< prediction (.ply or .glb)
  std::filesystem::path gt;    ///< empty = <run>/scene/gt/mesh.ply
  double spacing = 0.002;      ///< surface sampling spacing (normalised units)
  double max_distance = 0.05;  ///< clamp
  double f1_threshold = 0.005;
  int threads = 0;
};

struct EvalGeometrySummary {
  double accuracy = 0, completeness = 0, chamfer = 0, precision = 0, recall = 0, f1 = 0;
};

[[nodiscard]] Result<EvalGeometrySummary> run_eval_geometry(const EvalGeometryOptions& options,
                                                            const ToolContext& ctx);

/// Multi-view depth consistency of a model's planar depth, for scenes without a GT mesh (DTU
/// scan24): for every training view and each of its first `neighbors` neighbours, the
/// forward–backward reprojection error e (pixels; PGSR's check, train/multiview.h) of the
/// reference pixels with alpha ≥ 0.5 — inside the view's object mask when `object_masks` and the
/// view has one. Pixels that cannot be reprojected into the neighbour (outside it, nothing rendered
/// there) are counted apart.
struct EvalConsistencyOptions {
  std::filesystem::path run_dir;
  std::filesystem::path model;
  std::string model_stage = "train";
  int neighbors = 2;
  bool object_masks = true;
  int threads = 0;
};

struct EvalConsistencySummary {
  std::size_t pairs = 0;
  std::size_t pixels = 0;    ///< reprojectable reference pixels over all pairs
  double mean_error_px = 0;  ///< mean of min(e, 10 px)
  double median_error_px = 0;
  double within_1px = 0;     ///< fraction with e < 1 px
  double within_05px = 0;    ///< fraction with e < 0.5 px
  double unprojectable = 0;  ///< fraction of candidate pixels without a reprojection
};

[[nodiscard]] Result<EvalConsistencySummary> run_eval_consistency(
    const EvalConsistencyOptions& options, const ToolContext& ctx);

}  // namespace mvgsr::tools
