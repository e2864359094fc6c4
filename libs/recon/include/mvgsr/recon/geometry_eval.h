#pragma once
/// Geometric evaluation of a reconstruction against ground truth, as the field measures it:
/// DTU's Chamfer distance (accuracy = mean distance prediction → GT, completeness = GT →
/// prediction, overall = their mean; both surfaces sampled at a fixed density, optional crop, a
/// max-distance clamp) and Tanks and Temples' precision / recall / F1 at a threshold τ.
/// Nearest neighbours come from nanoflann's k-d tree (Debian libnanoflann-dev): exact, fast, and
/// maintained, where a hand-written search would be neither.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::recon {

/// Exact nearest neighbours in a fixed 3D point set.
class NearestNeighbors {
 public:
  explicit NearestNeighbors(std::span<const Eigen::Vector3f> points);
  ~NearestNeighbors();
  NearestNeighbors(NearestNeighbors&&) noexcept;
  NearestNeighbors& operator=(NearestNeighbors&&) noexcept;
  NearestNeighbors(const NearestNeighbors&) = delete;
  NearestNeighbors& operator=(const NearestNeighbors&) = delete;

  /// Euclidean distance from each query to its nearest point (parallel, deterministic).
  [[nodiscard]] std::vector<double> distances(std::span<const Eigen::Vector3f> queries,
                                              int threads = 0) const;
  /// Distances to the k nearest points of each query, row-major (queries × k), ascending.
  [[nodiscard]] std::vector<double> knn_distances(std::span<const Eigen::Vector3f> queries, int k,
                                                  int threads = 0) const;
  [[nodiscard]] std::size_t size() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Points on a mesh surface: area-proportional and uniform inside each triangle, one point per
/// `spacing`² of area on average (deterministic for a seed). DTU's evaluation samples on a
/// barycentric grid and thins it to `spacing`; uniform random sampling at the same density gives
/// the same mean distances up to sampling noise of order spacing/10 without the thinning pass.
[[nodiscard]] std::vector<Eigen::Vector3f> sample_surface(const TriangleMesh& mesh, double spacing,
                                                          std::uint64_t seed = 0);

enum class FarPoints {
  kClamp,    ///< distances above max_distance count as max_distance (REFERENCE.md)
  kExclude,  ///< such points are left out of the mean (DTUeval-python's accuracy/completeness)
};

struct GeometryEvalOptions {
  /// Only points inside this box count (both clouds); none = all.
  std::optional<Eigen::AlignedBox3f> crop;
  /// Distances larger than this are clamped or excluded (DTU: 20 mm in world units); +inf = none.
  double max_distance = std::numeric_limits<double>::infinity();
  FarPoints far_points = FarPoints::kClamp;
  /// Threshold τ for precision/recall/F1, scene units; > 0.
  double f1_threshold = 0.01;
  int threads = 0;
  [[nodiscard]] Result<void> validate() const;
};

struct GeometryEvalResult {
  double accuracy = 0;      ///< mean d(prediction → GT)
  double completeness = 0;  ///< mean d(GT → prediction)
  double chamfer = 0;       ///< (accuracy + completeness) / 2
  double precision = 0;     ///< share of prediction points within τ of GT
  double recall = 0;        ///< share of GT points within τ of the prediction
  double f1 = 0;            ///< 2PR / (P + R), 0 when both are 0
  std::size_t prediction_points = 0, gt_points = 0;
};

/// Compares two point clouds. Errors: kInvalidArgument for bad options or an empty cloud (after
/// cropping).
[[nodiscard]] Result<GeometryEvalResult> evaluate_point_clouds(
    std::span<const Eigen::Vector3f> prediction, std::span<const Eigen::Vector3f> ground_truth,
    const GeometryEvalOptions& options);

/// Samples both meshes at `spacing` and compares them.
[[nodiscard]] Result<GeometryEvalResult> evaluate_meshes(const TriangleMesh& prediction,
                                                         const TriangleMesh& ground_truth,
                                                         double spacing,
                                                         const GeometryEvalOptions& options);

}  // namespace mvgsr::recon
