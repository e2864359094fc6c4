#pragma once
/// `mvgsr-mesh`: the surface of a trained model, as PGSR extracts it (REFERENCE.md): render the
/// planar depth of the training views (or all views) with the CPU rasterizer, drop pixels with
/// alpha < min_alpha (and, on request, outside the object masks), fuse them into a sparse TSDF
/// volume (libs/recon/tsdf.h), run marching cubes, keep the largest connected components, and
/// write `<run>/<out_stage>/`:
///   mesh.ply        binary PLY with vertex normals and colours
///   mesh.glb        the same mesh as binary glTF (y-up, see mesh_io.h)
///   manifest.json   written last
/// through a staging folder, so a failure leaves the previous mesh folder or none. Appends to
/// `<run>/progress.jsonl` (stage "mesh").

#include <cstddef>
#include <filesystem>
#include <string>

#include "mvgsr/core/result.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

struct MeshToolOptions {
  std::filesystem::path run_dir;
  /// Model .ply; empty = `<run>/<model_stage>/point_cloud.ply`.
  std::filesystem::path model;
  std::string model_stage = "train";
  /// Output folder inside the run dir.
  std::string out_stage = "mesh";
  /// Fuse every view of the scene instead of the training views only.
  bool all_views = false;
  /// Keep only pixels inside the scene's object masks (views without one are fused whole).
  bool object_masks = false;
  /// Voxel edge, normalised units; > 0. PGSR uses 0.002 on DTU, 2DGS 0.004.
  double voxel = 0.004;
  /// Truncation distance, normalised units; 0 = 4 × voxel.
  double sdf_trunc = 0.0;
  /// Depths beyond this are ignored, normalised units; > 0.
  double depth_trunc = 5.0;
  /// Pixels with rendered alpha below this are dropped; in [0, 1].
  double min_alpha = 0.5;
  /// Connected components to keep (largest first, by face count); 0 = all.
  int components = 1;
  /// Threads for rendering and fusion, 0 = OMP_NUM_THREADS or all cores.
  int threads = 0;

  /// Errors: kInvalidArgument naming the option out of range.
  [[nodiscard]] Result<void> validate() const;
};

struct MeshSummary {
  std::size_t views = 0;           ///< views fused
  std::size_t vertices = 0;        ///< of the written mesh
  std::size_t faces = 0;           ///< of the written mesh
  std::size_t components = 0;      ///< connected components before filtering
  std::size_t blocks = 0;          ///< allocated TSDF blocks
  std::size_t volume_bytes = 0;    ///< memory of the TSDF volume (its peak: it only grows)
  std::size_t peak_rss_bytes = 0;  ///< peak resident memory of the process
  double render_s = 0, fuse_s = 0, extract_s = 0, seconds = 0;
};

/// Errors: kInvalidArgument (options), kNotFound / kParse naming the file (scene, model, masks),
/// kInconsistent when no surface was extracted, kIo.
[[nodiscard]] Result<MeshSummary> run_mesh(const MeshToolOptions& options, const ToolContext& ctx);

}  // namespace mvgsr::tools
