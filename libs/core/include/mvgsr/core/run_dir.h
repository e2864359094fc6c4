#pragma once
/// The run directory: the documented interface between mvgsr tools (docs/run_dir.md).
/// `RunDir` is a value that builds every path of the layout; tools never assemble paths by hand,
/// so the layout can only change here (and its version in `kRunDirLayoutVersion`).

#include <chrono>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "mvgsr/core/json.h"
#include "mvgsr/core/result.h"

namespace mvgsr {

/// Bumped when the layout changes incompatibly; written into every manifest.
inline constexpr int kRunDirLayoutVersion = 1;

/// Version string of this build ("0.1.0").
std::string_view mvgsr_version();

/// Kinds of per-view masks stored in the scene. Convention for all masks: 8-bit PNG, same size as
/// the view's image; object masks are 255 on the object, ignore masks are 255 where pixels must be
/// ignored (distractors).
enum class MaskKind {
  kObject,        ///< scene/masks/object: foreground object (DTU masks), used for evaluation/crops
  kIgnoreUser,    ///< scene/masks/ignore: user-given pixels to ignore in training
  kDistractorGt,  ///< scene/masks/distractor_gt: injected distractors (mvgsr-robustify)
};

/// Paths inside a scene folder (`<run>/scene`, or its staging folder while it is being written).
class SceneLayout {
 public:
  explicit SceneLayout(std::filesystem::path dir) : dir_(std::move(dir)) {}
  [[nodiscard]] const std::filesystem::path& dir() const { return dir_; }
  [[nodiscard]] std::filesystem::path scene_json() const { return dir_ / "scene.json"; }
  [[nodiscard]] std::filesystem::path neighbors_json() const { return dir_ / "neighbors.json"; }
  [[nodiscard]] std::filesystem::path images_dir() const { return dir_ / "images"; }
  [[nodiscard]] std::filesystem::path image(std::string_view view_name) const {
    return images_dir() / (std::string(view_name) + ".png");
  }
  [[nodiscard]] std::filesystem::path masks_dir(MaskKind kind) const;
  [[nodiscard]] std::filesystem::path mask(MaskKind kind, std::string_view view_name) const {
    return masks_dir(kind) / (std::string(view_name) + ".png");
  }
  /// Sparse points (COLMAP points3D or synthetic) in normalised coordinates, point-cloud PLY.
  [[nodiscard]] std::filesystem::path sparse_points_ply() const { return dir_ / "points3D.ply"; }
  /// Ground truth when the scene has it (mvgsr-synth): mesh and per-view depth/normal maps.
  [[nodiscard]] std::filesystem::path gt_dir() const { return dir_ / "gt"; }
  [[nodiscard]] std::filesystem::path gt_mesh_ply() const { return gt_dir() / "mesh.ply"; }
  [[nodiscard]] std::filesystem::path gt_maps(std::string_view view_name) const {
    return gt_dir() / (std::string(view_name) + ".npz");
  }

 private:
  std::filesystem::path dir_;
};

/// The run directory root; every stage writes only its own subfolder.
class RunDir {
 public:
  explicit RunDir(std::filesystem::path root) : root_(std::move(root)) {}

  [[nodiscard]] const std::filesystem::path& root() const { return root_; }
  [[nodiscard]] std::filesystem::path progress_jsonl() const { return root_ / "progress.jsonl"; }

  /// A stage's own folder (`scene`, `coarse`, `masks`, `train`, `mesh`, `eval`, `report`).
  [[nodiscard]] std::filesystem::path stage_dir(std::string_view stage) const {
    return root_ / stage;
  }
  [[nodiscard]] std::filesystem::path manifest(std::string_view stage) const {
    return stage_dir(stage) / "manifest.json";
  }
  [[nodiscard]] SceneLayout scene() const { return SceneLayout(stage_dir("scene")); }

 private:
  std::filesystem::path root_;
};

/// Path of a stage's manifest inside a (possibly staging) stage folder.
[[nodiscard]] inline std::filesystem::path manifest_in(const std::filesystem::path& stage_dir) {
  return stage_dir / "manifest.json";
}

/// What a stage did, written last (atomically) into `<stage>/manifest.json`. A stage without a
/// manifest did not finish; `mvgsr run` skips a stage whose manifest matches its inputs and
/// options.
struct Manifest {
  std::string stage;
  std::string tool;
  std::vector<std::string> argv;
  std::vector<std::string> inputs;
  std::vector<std::string> outputs;
  Json options = Json::object();
  Json summary = Json::object();
  double elapsed_s = 0.0;

  [[nodiscard]] Json to_json() const;
  static Result<Manifest> from_json(const Json& j, std::string_view source);
};

/// Writes `manifest.json` into `stage_dir` (the stage folder or its staging folder).
[[nodiscard]] Result<void> write_manifest(const std::filesystem::path& stage_dir,
                                          const Manifest& manifest);
[[nodiscard]] Result<Manifest> read_manifest(const RunDir& run, std::string_view stage);

/// Wall-clock timer for manifests and logs.
class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  [[nodiscard]] double seconds() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace mvgsr
