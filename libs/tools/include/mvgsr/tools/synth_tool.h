#pragma once
/// `mvgsr-synth`: writes a generated scene (libs/synth) as an ordinary dataset folder that every
/// importer path can read:
///
///   <out>/images/NNNN.png           rendered RGB
///   <out>/masks/NNNN.png            object masks (255 = object, not ground)
///   <out>/sparse/0/*.txt|bin        COLMAP model: PINHOLE cameras, poses, points3D with tracks
///   <out>/transforms.json           the same cameras, nerfstudio layout (+ mask_path)
///   <out>/gt/mesh.ply               GT mesh with normals and colours (world frame)
///   <out>/gt/NNNN.npz               GT maps: depth (H×W float32 camera z), normal (H×W×3 world)
///   <out>/synth.json                options, objects, light — how it was made

#include <filesystem>

#include "mvgsr/core/result.h"
#include "mvgsr/synth/synth.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

struct SynthToolOptions {
  /// Dataset folder, replaced atomically. An existing one must be empty or an earlier
  /// mvgsr-synth dataset (it has synth.json): anything else is refused, not deleted.
  std::filesystem::path output;
  SynthOptions synth;
  bool gt_maps = true;         ///< write gt/NNNN.npz (import re-renders them from the mesh anyway)
  bool colmap_binary = false;  ///< COLMAP .bin instead of .txt
  [[nodiscard]] Result<void> validate() const;
};

struct SynthSummary {
  std::size_t views = 0, points = 0, triangles = 0;
  double mean_object_coverage = 0;  ///< mean share of object-mask pixels per view
};

[[nodiscard]] Result<SynthSummary> run_synth(const SynthToolOptions& options,
                                             const ToolContext& ctx);

}  // namespace mvgsr::tools
