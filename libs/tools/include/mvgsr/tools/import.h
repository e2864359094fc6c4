#pragma once
/// `mvgsr-import`: COLMAP, NeuS/IDR or transforms.json input → the run dir's normalised scene
/// (`scene/`: scene.json, neighbors.json, images/, masks/, points3D.ply, manifest.json).

#include <filesystem>
#include <string>

#include "mvgsr/core/result.h"
#include "mvgsr/io/source.h"
#include "mvgsr/scene/scene.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

enum class InputFormat { kAuto, kColmap, kNeus, kTransforms };

struct ImportOptions {
  std::filesystem::path input;  ///< dataset folder (or a transforms.json file)
  std::filesystem::path
      run_dir;  ///< output run directory (created; an existing scene/ is replaced)
  InputFormat format = InputFormat::kAuto;
  /// COLMAP only: the images folder (default: `<input>/images`) and the sparse model folder
  /// (default: first of `<input>/sparse/0`, `<input>/sparse`, `<input>`).
  std::filesystem::path colmap_images;
  std::filesystem::path colmap_sparse;
  /// Integer downscale factor ≥ 1 (2 = half width and height, area averaging).
  int downscale = 1;
  /// Optional folder of user ignore masks (255 = ignore), matched to images by file stem.
  std::filesystem::path ignore_masks;
  /// Optional folder of object masks overriding the dataset's own (DTU `mask/`).
  std::filesystem::path object_masks;
  /// Use an RGBA image's alpha channel as its object mask when it has none.
  bool alpha_as_object_mask = true;
  SplitOptions split;
  NeighborOptions neighbors;
  NeusReadOptions neus;
  int threads = 0;  ///< 0 = OMP_NUM_THREADS or all cores

  [[nodiscard]] Result<void> validate() const;
};

struct ImportSummary {
  std::size_t views = 0, train = 0, test = 0, points = 0;
  int width = 0, height = 0;  ///< of the first view after downscaling
  double camera_radius = 0;
  double mean_neighbors = 0;
  std::string kind;
};

/// Runs the import; on error nothing of the new scene is left in `run_dir` (an older scene/ stays).
[[nodiscard]] Result<ImportSummary> run_import(const ImportOptions& options,
                                               const ToolContext& ctx);

/// Reads any supported input into a SourceScene (format detection for kAuto).
[[nodiscard]] Result<SourceScene> read_source(const ImportOptions& options);

/// Writes a scene folder (scene.json, neighbors.json, points3D.ply) into `layout`; images and
/// masks are written by the caller. Shared by import, synth and robustify.
[[nodiscard]] Result<void> write_scene_files(const SceneLayout& layout, const Scene& scene,
                                             const NeighborOptions& nbr);

/// Reads `<run>/scene/scene.json` and the sparse points.
[[nodiscard]] Result<Scene> load_scene(const RunDir& run);

}  // namespace mvgsr::tools
