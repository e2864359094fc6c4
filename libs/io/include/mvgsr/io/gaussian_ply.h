#pragma once
/// Gaussian splat files: the standard 3DGS `.ply` (what SuperSplat, gsplat, antimatter15 and the
/// reference implementation read and write) and antimatter15's `.splat`.
///
/// Standard 3DGS PLY: binary_little_endian 1.0, one `vertex` element, all `float` properties in the
/// order `x y z nx ny nz f_dc_0 f_dc_1 f_dc_2 f_rest_0 .. f_rest_{3(K-1)-1} opacity scale_0 scale_1
/// scale_2 rot_0 rot_1 rot_2 rot_3`, K = (degree+1)². f_rest is channel-major: all rest
/// coefficients of R, then of G, then of B (f_rest_{c(K-1) + k-1} = sh[(i*K + k)*3 + c]). Normals
/// are written as 0. Opacity is a logit, scales are logs, the rotation an unnormalised quaternion w
/// x y z: exactly the parameters GaussianSet holds, so a write/read round trip is bit-exact.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr {

/// How strictly `read_gaussian_ply` treats files from other tools.
struct GaussianPlyReadOptions {
  /// false (default): the known properties may come in any order (SuperSplat and some exporters
  /// reorder them); only names and types matter. true: the known properties must appear in the
  /// standard order, including nx ny nz; the first one out of place is an error such as
  /// "property 7 is f_rest_3, expected f_dc_1" (0-based header index). Unknown extra properties
  /// are ignored in both modes.
  bool strict_order = false;
};

/// Standard 3DGS vertex property names for an SH degree (0..3), in file order (62 for degree 3).
[[nodiscard]] std::vector<std::string> gaussian_ply_property_names(int sh_degree);

/// Encodes the standard 3DGS PLY in memory: header exactly as plyfile writes it
/// ("ply\nformat binary_little_endian 1.0\nelement vertex N\nproperty float x\n...end_header\n"),
/// then N rows of (14 + 3K) little-endian floats.
/// Errors: kInvalidArgument when sh_degree is not 0..3 or the arrays' sizes disagree.
[[nodiscard]] Result<std::vector<std::uint8_t>> encode_gaussian_ply(const GaussianSet& gaussians);

/// Writes `encode_gaussian_ply` atomically (temp file + rename). Errors: as encode, plus kIo.
[[nodiscard]] Result<void> write_gaussian_ply(const std::filesystem::path& path,
                                              const GaussianSet& gaussians);

/// Reads a 3DGS PLY from any tool: ascii or either endianness, float or double properties.
/// The SH degree is inferred from the number of f_rest fields (0, 9, 24, 45 → degree 0..3).
/// nx ny nz are optional (ignored), unknown properties (2DGS, gsplat extras) and other elements are
/// ignored with an info-level log note. Errors, each naming the file:
/// - kParse: no `vertex` element; a required property missing ("missing property 'opacity'") or
///   present twice; a known property that is a list or not float/double; an f_rest count not in
///   {0, 9, 24, 45} or indices not contiguous 0..M-1; strict-order violations; truncated data
///   ("expected N bytes of vertex data ..., file has M"); a NaN or infinite value (naming the first
///   bad vertex index and property).
/// - kUnsupported: a SuperSplat compressed PLY (packed_* properties).
/// - kNotFound / kIo from reading the file.
[[nodiscard]] Result<GaussianSet> read_gaussian_ply(const std::filesystem::path& path,
                                                    const GaussianPlyReadOptions& options = {});
/// Same on bytes in memory; `source` names them in errors.
[[nodiscard]] Result<GaussianSet> decode_gaussian_ply(std::vector<std::uint8_t> bytes,
                                                      std::string source,
                                                      const GaussianPlyReadOptions& options = {});

/// Bytes per splat in antimatter15's `.splat` format.
inline constexpr std::size_t kSplatRecordBytes = 32;

/// The order in which `write_splat` stores Gaussians: antimatter15's convert.py convention,
/// descending importance exp(scale_0 + scale_1 + scale_2) · sigmoid(opacity) (volume times
/// opacity), so that viewers streaming the file show the big, opaque splats first. Ties keep the
/// input order (stable sort).
[[nodiscard]] std::vector<std::size_t> splat_order(const GaussianSet& gaussians);

/// Writes antimatter15's `.splat`, 32 bytes per Gaussian in `splat_order`, no header: float32
/// position xyz, float32 linear scale exp(log_scale) xyz, uint8 RGBA, uint8 quaternion w x y z.
/// Quantisation matches convert.py (truncation after clipping): colour channel
/// = clip((0.5 + kShC0·f_dc)·255, 0, 255), A = clip(sigmoid(opacity)·255, 0, 255), quaternion
/// component = clip(q/|q|·128 + 128, 0, 255); a zero quaternion is written as identity. Only the
/// SH DC term is stored (view-dependent colour is lost). Atomic write.
/// Errors: kInvalidArgument for inconsistent arrays; kIo.
[[nodiscard]] Result<void> write_splat(const std::filesystem::path& path,
                                       const GaussianSet& gaussians);

/// Reads a `.splat` into a degree-0 GaussianSet in file order. Quantised values decode to the
/// middle of their step ((q + 0.5)/255), so colour and alpha come back within 0.5/255 and the
/// quaternion components within 1/128 of the normalised original (alpha is kept below 1 so its
/// logit is finite). Errors: kParse when the size is not a multiple of 32 bytes; kNotFound / kIo.
[[nodiscard]] Result<GaussianSet> read_splat(const std::filesystem::path& path);

}  // namespace mvgsr
