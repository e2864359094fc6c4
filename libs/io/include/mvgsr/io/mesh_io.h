#pragma once
/// Meshes and point clouds on disk: PLY (read and write) and binary glTF `.glb` (write, plus a
/// reader for our own files and simple exports).
///
/// Every write is atomic (built in memory, then temp file + rename), so a viewer polling the run
/// directory never sees half a file.

#include <filesystem>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr {

/// Writes binary_little_endian PLY: `vertex` with float x y z, float nx ny nz (when the mesh has
/// normals), uchar red green blue (when it has colours: round(clamp(c, 0, 1)·255)), and
/// `face` with `property list uchar int vertex_indices`.
/// Errors: kInvalidArgument when normals/colours are neither empty nor vertex-sized or a face
/// index is out of range; kIo.
[[nodiscard]] Result<void> write_mesh_ply(const std::filesystem::path& path,
                                          const TriangleMesh& mesh);

/// Reads a PLY mesh from mvgsr or other tools (MeshLab, Open3D, Blender, COLMAP):
/// ascii or binary of either endianness; x y z of any numeric type; optional nx ny nz; optional
/// colours `red green blue` (or `r g b`, `diffuse_red ...`) as uchar (/255), ushort (/65535) or
/// float/double (as they are); alpha and unknown properties are ignored. Faces from a `face`
/// element's `vertex_indices` or `vertex_index` list of any integer type; polygons with more than
/// three corners are split into a triangle fan. A file without faces gives a mesh without faces.
/// Errors: kParse naming the file for a missing vertex element or coordinate, a partial normal or
/// colour triple, a face with fewer than 3 corners or an index out of range, malformed or
/// truncated data; kNotFound / kIo.
[[nodiscard]] Result<TriangleMesh> read_mesh_ply(const std::filesystem::path& path);

/// Writes a point cloud as PLY: the vertex element of `write_mesh_ply`, no faces.
/// Errors: kInvalidArgument when normals/colours are neither empty nor point-sized; kIo.
[[nodiscard]] Result<void> write_point_cloud_ply(const std::filesystem::path& path,
                                                 const PointCloud& cloud);

/// Reads the vertex element of any PLY as a point cloud (faces, if any, are ignored); same
/// property rules and errors as `read_mesh_ply`.
[[nodiscard]] Result<PointCloud> read_point_cloud_ply(const std::filesystem::path& path);

/// Writes a binary glTF 2.0 file: one buffer, one mesh with one primitive, one node, one scene.
/// Attributes: POSITION (float vec3 with min/max), NORMAL (float vec3, when present), COLOR_0
/// (float vec3, linear 0..1 as stored, when present); indices uint32 (mode TRIANGLES), or mode
/// POINTS without indices for a mesh that has no faces. A plain material (base colour white,
/// metallic 0, roughness 1, double-sided) so vertex colours show unlit-looking in viewers.
///
/// Axis convention: mvgsr world coordinates follow the OpenCV camera convention (y down, z
/// forward), glTF is y-up. Positions and normals are written rotated 180° about x,
/// (x, y, z) → (x, −y, −z), a proper rotation (winding and handedness are kept), so a scene whose
/// up direction is −y shows upright in standard viewers. `read_mesh_glb` undoes it.
/// Errors: kInvalidArgument for a mesh without vertices, mis-sized normals/colours or face indices
/// out of range; kInternal if tinygltf fails to serialise; kIo.
[[nodiscard]] Result<void> write_mesh_glb(const std::filesystem::path& path,
                                          const TriangleMesh& mesh);

/// Reads the first primitive of the first mesh of a `.glb` (TRIANGLES or POINTS), undoing the
/// axis flip of `write_mesh_glb`; node transforms are not applied. Accepts float, normalised
/// ubyte/ushort colours (vec3 or vec4, alpha dropped) and ubyte/ushort/uint indices.
/// Errors: kParse naming the file for an invalid glTF, a missing POSITION, a sparse accessor or
/// an unsupported component type; kNotFound / kIo.
[[nodiscard]] Result<TriangleMesh> read_mesh_glb(const std::filesystem::path& path);

/// Dispatches on the extension: ".ply" → write_mesh_ply, ".glb" → write_mesh_glb
/// (case-insensitive). Errors: kUnsupported for other extensions, plus those of the writer.
[[nodiscard]] Result<void> write_mesh(const std::filesystem::path& path, const TriangleMesh& mesh);
/// Dispatches ".ply" / ".glb" to the readers above; kUnsupported for other extensions.
[[nodiscard]] Result<TriangleMesh> read_mesh(const std::filesystem::path& path);

}  // namespace mvgsr
