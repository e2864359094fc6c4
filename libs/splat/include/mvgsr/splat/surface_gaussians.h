#pragma once
/// Flat Gaussians sampled on a triangle mesh: a realistic, trained-looking distribution (surface
/// splats tangent to the surface, overlapping like a converged PGSR model) for benchmarks, tests
/// and as a mesh-based initialisation.

#include <cstddef>
#include <cstdint>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::splat {

struct SurfaceGaussianOptions {
  /// Number of Gaussians, ≥ 1, placed area-uniformly on the mesh.
  std::size_t count = 100000;
  /// Seed of every random choice; the output is a pure function of (mesh, options).
  std::uint64_t seed = 1;
  /// SH degree of the model, 0..3.
  int sh_degree = 3;
  /// Opacity range, uniform; 0 < min ≤ max ≤ 0.999.
  float min_opacity = 0.3f;
  float max_opacity = 0.999f;
  /// Tangent σ = spacing_scale · sqrt(mesh area / count) · U(0.7, 1.3); > 0. 0.7 makes neighbours
  /// overlap about as much as in a trained model.
  float spacing_scale = 0.7f;
  /// Normal σ / tangent σ, in (0, 1].
  float flatness = 0.01f;
  /// Standard deviation of the SH coefficients of degree ≥ 1, ≥ 0 (the DC term reproduces the
  /// mesh colour, 0.5 grey without vertex colours).
  float sh_rest_sigma = 0.1f;

  /// Errors: kInvalidArgument naming the first field out of range.
  [[nodiscard]] Result<void> validate() const;
};

/// Samples Gaussians on `mesh`: normals from the vertex normals when present (else the face
/// normal), colours from the vertex colours, a random rotation about the normal.
/// Errors: kInvalidArgument (options; a mesh without faces or of zero area; a face index out of
/// range).
[[nodiscard]] Result<GaussianSet> sample_surface_gaussians(const TriangleMesh& mesh,
                                                           const SurfaceGaussianOptions& options);

}  // namespace mvgsr::splat
