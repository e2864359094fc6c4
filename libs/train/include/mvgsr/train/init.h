#pragma once
/// Initial Gaussians: one per sparse point (COLMAP points3D, synthetic points) or, for scenes with
/// none (NeuS/DTU), random points in the normalised bounding sphere. Scales are isotropic, from
/// the mean squared distance to the 3 nearest other points (3DGS's `distCUDA2`), so the initial
/// Gaussians just cover the surface; rotations identity; opacity 0.1; SH DC from the point colour.

#include <cstdint>
#include <span>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"
#include "mvgsr/scene/scene.h"

namespace mvgsr::train {

struct InitOptions {
  int sh_degree = 3;  ///< storage degree of the model (the active degree grows in training)
  float initial_opacity = 0.1f;  ///< 0 < o < 1
  /// Scene without sparse points: this many random points, uniformly in a sphere of this radius
  /// (normalised units) with random grey-ish colours.
  std::size_t random_points = 100000;
  double random_radius = 1.0;
  /// Scene without sparse points: this many extra points for what lies outside that sphere
  /// (walls, tables, equipment — DTU's background), drawn along random pixel rays of the training
  /// cameras from beyond the sphere (and no nearer to the camera than the scene centre) to
  /// `background_far` (normalised units from the camera), uniform in inverse depth so that near
  /// background is sampled densely and far background coarsely.
  std::size_t background_points = 50000;
  double background_far = 10.0;
  std::uint64_t seed = 0;
  int threads = 0;
  [[nodiscard]] Result<void> validate() const;
};

/// Gaussians at `points` (positions, 0..1 colours).
[[nodiscard]] Result<GaussianSet> init_from_points(std::span<const ScenePoint> points,
                                                   const InitOptions& options);
/// Points for scenes without any: uniform in the ball of `random_radius`, plus
/// `background_points` along the rays of `cameras` beyond that ball (none when `cameras` is empty).
[[nodiscard]] std::vector<ScenePoint> random_init_points(const InitOptions& options,
                                                         std::span<const Camera> cameras = {});

}  // namespace mvgsr::train
