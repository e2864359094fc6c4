#pragma once
/// Truncated signed distance fusion of depth maps into a sparse voxel grid, and surface extraction
/// by marching cubes: the mesh stage of PGSR/2DGS (REFERENCE.md), done the way Open3D's
/// `ScalableTSDFVolume` does it so the two can be compared voxel for voxel.
///
/// Storage: voxels live in blocks of 8³ (`kTsdfBlockSize`); a hash map takes a block coordinate to
/// a dense block index, and each block holds its voxels as structure-of-arrays (tsdf, weight, and
/// colour when enabled). Only blocks near an observed surface are allocated, so memory grows with
/// the surface area, not the scene volume: a unit-radius object at voxel 0.002 needs a few hundred
/// MB where a dense grid would need tens of GB.
///
/// Voxel (i, j, k) (global integer coordinates) has its centre at ((i, j, k) + 0.5) · voxel_size in
/// world coordinates; block b holds voxels 8b … 8b + 7 on each axis.
///
/// Integration of one frame (Open3D's projective TSDF):
///  1. Pixels are valid where 0 < depth ≤ depth_trunc (camera z), alpha ≥ min_alpha (when an
///     alpha map is given) and mask ≥ 128 (when a mask is given; binary masks: 255).
///  2. For every valid pixel, the blocks that the ray through its centre crosses between ray
///     distance −sdf_trunc and +sdf_trunc around the observed point are allocated (a voxel DDA on
///     the block grid) and marked as touched by the frame.
///  3. In parallel over the touched blocks, each voxel centre is projected into the image (nearest
///     pixel: the one whose square contains the projection). With d the pixel's depth and z the
///     voxel's camera z, sdf = (d − z) · |r| where r = ((u − cx)/fx, (v − cy)/fy, 1) at the pixel
///     centre (distance along the ray). Voxels with sdf > −sdf_trunc are updated with
///     tsdf = min(1, sdf / sdf_trunc) and weight 1 as running averages of tsdf and colour; voxels
///     further behind the surface are left alone.
/// Every voxel is written by one thread and frames are applied in call order, so the result never
/// depends on the thread count.
///
/// Extraction: marching cubes over every cube of 8 voxels that all have weight > 0 (across block
/// boundaries), negative = inside. One vertex per grid edge with a sign change, shared by all the
/// cubes around that edge, so the mesh is indexed and its connected components are well defined.
/// The triangulation table is generated from a face rule that depends only on the four corner
/// signs of a face (ambiguous faces separate their negative corners), so neighbouring cubes agree
/// and the surface has no cracks. Faces wind counter-clockwise seen from the positive (free-space)
/// side, i.e. normals point out of the object.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <unordered_map>
#include <utility>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::recon {

/// Voxels per block edge; a block holds kTsdfBlockSize³ voxels.
inline constexpr int kTsdfBlockSize = 8;
inline constexpr int kTsdfBlockVoxels = kTsdfBlockSize * kTsdfBlockSize * kTsdfBlockSize;

struct TsdfOptions {
  /// Voxel edge length in scene units; > 0. PGSR meshes DTU at 0.002, 2DGS at 0.004 (normalised).
  double voxel_size = 0.004;
  /// Truncation distance in scene units; 0 = 4 × voxel_size (PGSR/2DGS), else > 0.
  double sdf_trunc = 0.0;
  /// Depths (camera z) above this are ignored; > 0. PGSR: 5.0, 2DGS: 3.0 (normalised units).
  double depth_trunc = 5.0;
  /// Pixels whose alpha is below this are ignored when an alpha map is given; in [0, 1].
  double min_alpha = 0.5;
  /// Fuse colours (3 floats more per voxel). Off: `integrate` ignores rgb, meshes have no colours.
  bool colors = true;
  /// Worker threads, 0 = all hardware threads. Never changes the result.
  int threads = 0;

  /// sdf_trunc with the default applied.
  [[nodiscard]] double truncation() const { return sdf_trunc > 0 ? sdf_trunc : 4.0 * voxel_size; }
  /// Errors: kInvalidArgument naming the field out of range.
  [[nodiscard]] Result<void> validate() const;
};

/// What one `integrate` call did.
struct TsdfFrameStats {
  std::size_t valid_pixels = 0;    ///< pixels that passed the depth/alpha/mask tests
  std::size_t touched_blocks = 0;  ///< blocks the frame updated
  std::size_t new_blocks = 0;      ///< of those, allocated by this frame
  std::size_t skipped_pixels = 0;  ///< valid pixels whose band left the addressable grid
};

struct MeshExtractOptions {
  /// Per-vertex normals: the normalised sum of the area-weighted normals of the faces around it.
  bool normals = true;
  /// Worker threads, 0 = all hardware threads. Never changes the result.
  int threads = 0;
};

/// A sparse TSDF volume. Move-only (it can hold gigabytes).
class TsdfVolume {
 public:
  /// Errors: those of options.validate().
  static Result<TsdfVolume> create(const TsdfOptions& options);
  ~TsdfVolume();
  TsdfVolume(TsdfVolume&&) noexcept;
  TsdfVolume& operator=(TsdfVolume&&) noexcept;
  TsdfVolume(const TsdfVolume&) = delete;
  TsdfVolume& operator=(const TsdfVolume&) = delete;

  /// Fuses one view. `depth`: 1 channel, camera z, 0 = no measurement, of the camera's image size.
  /// `rgb`: 3 channels 0..1 of the same size (ignored, and may be empty, without `colors`).
  /// `alpha` (1 channel) and `mask` (1 channel, ≥ 128 = use the pixel) are optional.
  /// Errors: kInvalidArgument for invalid intrinsics or an image whose size or channel count does
  /// not match; nothing is changed then.
  [[nodiscard]] Result<TsdfFrameStats> integrate(const Camera& camera, const ImageF& depth,
                                                 const ImageF& rgb, const ImageF* alpha = nullptr,
                                                 const ImageU8* mask = nullptr);

  /// Marching cubes over the whole volume (see the file comment). Vertex colours when the volume
  /// fuses colours. Vertices are ordered by block (allocation order), then voxel, then axis; the
  /// output is a pure function of the fused frames.
  [[nodiscard]] TriangleMesh extract_mesh(const MeshExtractOptions& options = {}) const;

  /// Fused (tsdf in [−1, 1], weight) of the voxel with global coordinates `voxel`; (0, 0) where
  /// nothing was fused.
  [[nodiscard]] std::pair<float, float> voxel(const Eigen::Vector3i& voxel) const;

  [[nodiscard]] const TsdfOptions& options() const { return options_; }
  [[nodiscard]] std::size_t block_count() const { return keys_.size(); }
  /// Bytes of one block's voxel storage (tsdf, weight, colour).
  [[nodiscard]] std::size_t bytes_per_block() const;
  /// Bytes held by the volume: blocks, their keys and the hash map (nodes and buckets, estimated
  /// from libstdc++'s layout). The volume only grows, so this is also its peak.
  [[nodiscard]] std::size_t memory_bytes() const;

 private:
  struct Storage;
  explicit TsdfVolume(const TsdfOptions& options);
  [[nodiscard]] std::int32_t find_block(std::uint64_t key) const;

  TsdfOptions options_;
  std::unordered_map<std::uint64_t, std::int32_t> index_;  ///< block key → block index
  std::vector<std::uint64_t> keys_;                        ///< block index → key
  std::unique_ptr<Storage> storage_;
};

/// Keeps the `n` connected components with the most faces (faces are connected when they share a
/// vertex; ties go to the component whose first face comes first) and removes the vertices no
/// kept face uses; vertex and face order are otherwise kept. n = 0 keeps every face (and still
/// removes unreferenced vertices).
[[nodiscard]] TriangleMesh keep_largest_components(const TriangleMesh& mesh, std::size_t n);

/// Number of connected components of the faces (shared vertices connect).
[[nodiscard]] std::size_t count_components(const TriangleMesh& mesh);

/// Drops vertices that no face references (renumbering faces; normals and colours follow).
[[nodiscard]] TriangleMesh remove_unreferenced_vertices(const TriangleMesh& mesh);

}  // namespace mvgsr::recon
