#pragma once
/// The scene model every stage reads: posed pinhole views in normalised coordinates, their images
/// and masks in the run dir, the train/test split, and the normalisation back to the source frame.

#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mvgsr/core/json.h"
#include "mvgsr/core/result.h"
#include "mvgsr/core/run_dir.h"
#include "mvgsr/core/strong_id.h"
#include "mvgsr/geometry/camera.h"

namespace mvgsr {

enum class Split { kTrain, kTest };

struct View {
  std::string name;  ///< file stem in the run dir ("000012"); unique
  Camera camera;     ///< in normalised scene coordinates
  Split split = Split::kTrain;
  bool has_object_mask = false;
  bool has_ignore_mask = false;
  bool has_distractor_gt = false;
};

/// A sparse point (COLMAP points3D) in normalised coordinates, used to initialise Gaussians.
struct ScenePoint {
  Vec3 position;
  Eigen::Vector3f color;  ///< linear 0..1 sRGB values as stored in the images
};

/// How the source frame maps to the normalised frame: p_norm = normalized_from_world * p_world.
struct Normalization {
  Sim3 normalized_from_world;
  /// 3DGS's cameras_extent in normalised units: 1.1 × the largest distance of a camera centre from
  /// the centroid of the centres (getNerfppNorm); position learning rates and densification size
  /// tests scale with it.
  double camera_radius = 1.0;
  /// How it was chosen: "cameras" (centroid + max distance) or "neus_scale_mat" (object sphere).
  std::string method = "cameras";
};

struct Scene {
  std::vector<View> views;
  Normalization normalization;
  std::vector<ScenePoint> points;  ///< may be empty (NeuS data has no sparse points)
  std::string source_kind;         ///< "colmap", "neus", "transforms", "synth"
  std::string source_path;

  [[nodiscard]] std::vector<ViewIdx> indices(Split split) const;
  [[nodiscard]] const View& view(ViewIdx idx) const { return views.at(idx.value()); }
};

/// Train/test split options: view i (0-based, in name order) is a test view when
/// i % test_every == test_offset. Default: every 8th view — the 8th, 16th, … (indices 7, 15, …),
/// which holds out 6 of DTU's 49 views (43/6); test_offset = 0 gives the LLFF code's 0, 8, 16, ….
/// test_every = 0 makes all views training views.
struct SplitOptions {
  int test_every = 8;
  int test_offset = 7;  ///< in [0, test_every)
  [[nodiscard]] Result<void> validate() const;
};
void assign_split(Scene& scene, const SplitOptions& options);

/// Normalisation from the camera centres: centre = centroid, radius = 1.1 × max distance, and the
/// normalised frame scales by 1/radius so all cameras lie inside the unit sphere.
[[nodiscard]] Normalization normalization_from_cameras(std::span<const Camera> cameras);
/// 1.1 × max distance of the camera centres from their centroid (3DGS's cameras_extent).
[[nodiscard]] double camera_extent(std::span<const Camera> cameras);
/// Moves cameras and points into the frame given by `normalized_from_world` (from the source
/// frame).
void apply_normalization(Scene& scene, const Normalization& normalization);

/// Neighbour selection per view (REFERENCE.md, PGSR/MVGSR).
struct NeighborOptions {
  int max_neighbors = 8;        ///< at most this many per view
  double max_angle_deg = 60.0;  ///< angle between viewing directions (MVGSR: 60, PGSR: 30)
  double min_distance = 0.01;   ///< camera-centre distance, normalised units
  double max_distance = 1.5;    ///< camera-centre distance, normalised units
  [[nodiscard]] Result<void> validate() const;
};
/// Neighbours of every view among the training views, sorted by centre distance then angle.
[[nodiscard]] std::vector<std::vector<ViewIdx>> select_neighbors(const Scene& scene,
                                                                 const NeighborOptions& options);

// --- serialisation (scene/scene.json, scene/neighbors.json) ---
[[nodiscard]] Json scene_to_json(const Scene& scene);
[[nodiscard]] Result<Scene> scene_from_json(const Json& j, std::string_view source);
[[nodiscard]] Json neighbors_to_json(const Scene& scene,
                                     const std::vector<std::vector<ViewIdx>>& nbrs,
                                     const NeighborOptions& options);
[[nodiscard]] Result<std::vector<std::vector<ViewIdx>>> load_neighbors(const RunDir& run,
                                                                       const Scene& scene);

}  // namespace mvgsr
