#include "mvgsr/recon/geometry_eval.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nanoflann.hpp>
#include <numeric>

#include "mvgsr/core/check.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/core/random.h"

namespace mvgsr::recon {

namespace {
/// nanoflann's dataset adaptor over a span of points (no copy).
struct CloudAdaptor {
  std::span<const Eigen::Vector3f> pts;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return pts.size(); }
  [[nodiscard]] float kdtree_get_pt(std::size_t i, std::size_t dim) const {
    return pts[i][static_cast<Eigen::Index>(dim)];
  }
  template <class Box>
  bool kdtree_get_bbox(Box&) const {
    return false;
  }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>,
                                                 CloudAdaptor, 3, std::uint32_t>;
}  // namespace

struct NearestNeighbors::Impl {
  std::vector<Eigen::Vector3f> points;  // owned copy: the tree indexes into it
  CloudAdaptor adaptor;
  Tree tree;
  explicit Impl(std::span<const Eigen::Vector3f> p)
      : points(p.begin(), p.end()),
        adaptor{points},
        tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10)) {
    tree.buildIndex();
  }
};

NearestNeighbors::NearestNeighbors(std::span<const Eigen::Vector3f> points)
    : impl_(std::make_unique<Impl>(points)) {}
NearestNeighbors::~NearestNeighbors() = default;
NearestNeighbors::NearestNeighbors(NearestNeighbors&&) noexcept = default;
NearestNeighbors& NearestNeighbors::operator=(NearestNeighbors&&) noexcept = default;
std::size_t NearestNeighbors::size() const {
  return impl_->points.size();
}

std::vector<double> NearestNeighbors::knn_distances(std::span<const Eigen::Vector3f> queries, int k,
                                                    int threads) const {
  MVGSR_CHECK(k >= 1 && k <= 64, "knn_distances: k must be in 1..64");
  const auto kk = std::min<std::size_t>(static_cast<std::size_t>(k), impl_->points.size());
  std::vector<double> out(queries.size() * static_cast<std::size_t>(k),
                          std::numeric_limits<double>::infinity());
  if (impl_->points.empty()) return out;
  parallel_for(
      static_cast<std::int64_t>(queries.size()), threads,
      [&](std::int64_t qi) {
        std::uint32_t idx[64];
        float d2[64];
        const std::size_t n = kk;
        nanoflann::KNNResultSet<float, std::uint32_t> rs(n);
        rs.init(idx, d2);
        impl_->tree.findNeighbors(rs, queries[static_cast<std::size_t>(qi)].data(),
                                  nanoflann::SearchParams());
        for (std::size_t j = 0; j < n; ++j) {
          // Exact distance in double from the original coordinates (the tree works in float).
          const Eigen::Vector3d a = queries[static_cast<std::size_t>(qi)].cast<double>();
          const Eigen::Vector3d b = impl_->points[idx[j]].cast<double>();
          out[static_cast<std::size_t>(qi) * static_cast<std::size_t>(k) + j] = (a - b).norm();
        }
      },
      256);
  return out;
}

std::vector<double> NearestNeighbors::distances(std::span<const Eigen::Vector3f> queries,
                                                int threads) const {
  return knn_distances(queries, 1, threads);
}

namespace {
double triangle_area(const TriangleMesh& mesh, std::size_t f) {
  const auto& F = mesh.faces[f];
  const Eigen::Vector3d a = mesh.vertices[static_cast<std::size_t>(F[0])].cast<double>();
  const Eigen::Vector3d b = mesh.vertices[static_cast<std::size_t>(F[1])].cast<double>();
  const Eigen::Vector3d c = mesh.vertices[static_cast<std::size_t>(F[2])].cast<double>();
  return 0.5 * (b - a).cross(c - a).norm();
}
double surface_area(const TriangleMesh& mesh) {
  double total = 0;
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) total += triangle_area(mesh, f);
  return total;
}
}  // namespace

std::vector<Eigen::Vector3f> sample_surface(const TriangleMesh& mesh, double spacing,
                                            std::uint64_t seed) {
  std::vector<double> cumulative(mesh.faces.size());
  double total = 0;
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    total += triangle_area(mesh, f);
    cumulative[f] = total;
  }
  std::vector<Eigen::Vector3f> out;
  if (!(total > 0) || !std::isfinite(total) || !(spacing > 0)) return out;
  const auto count = static_cast<std::size_t>(std::ceil(total / (spacing * spacing)));
  out.reserve(count);
  Rng rng(Rng::mix(seed));
  for (std::size_t s = 0; s < count; ++s) {
    const double r = rng.uniform() * total;
    const auto f = static_cast<std::size_t>(
        std::upper_bound(cumulative.begin(), cumulative.end(), r) - cumulative.begin());
    const auto& F = mesh.faces[std::min(f, mesh.faces.size() - 1)];
    double u = rng.uniform(), v = rng.uniform();
    if (u + v > 1) u = 1 - u, v = 1 - v;
    const Eigen::Vector3d a = mesh.vertices[static_cast<std::size_t>(F[0])].cast<double>();
    const Eigen::Vector3d b = mesh.vertices[static_cast<std::size_t>(F[1])].cast<double>();
    const Eigen::Vector3d c = mesh.vertices[static_cast<std::size_t>(F[2])].cast<double>();
    out.push_back((a + u * (b - a) + v * (c - a)).cast<float>());
  }
  return out;
}

Result<void> GeometryEvalOptions::validate() const {
  if (!(f1_threshold > 0)) return fail(ErrorCode::kInvalidArgument, "f1 threshold must be > 0");
  if (!(max_distance > 0)) return fail(ErrorCode::kInvalidArgument, "max distance must be > 0");
  return ok();
}

namespace {
std::vector<Eigen::Vector3f> cropped(std::span<const Eigen::Vector3f> pts,
                                     const std::optional<Eigen::AlignedBox3f>& box) {
  std::vector<Eigen::Vector3f> out;
  out.reserve(pts.size());
  for (const auto& p : pts)
    if (!box || box->contains(p)) out.push_back(p);
  return out;
}

/// Mean of the distances under the far-point rule, and the share below τ.
std::pair<double, double> summarise(const std::vector<double>& d, const GeometryEvalOptions& o) {
  double sum = 0;
  std::size_t n = 0, within = 0;
  for (double x : d) {
    within += x < o.f1_threshold;
    if (x > o.max_distance) {
      if (o.far_points == FarPoints::kExclude) continue;
      x = o.max_distance;
    }
    sum += x;
    ++n;
  }
  return {n ? sum / static_cast<double>(n) : std::numeric_limits<double>::quiet_NaN(),
          d.empty() ? 0.0 : static_cast<double>(within) / static_cast<double>(d.size())};
}
}  // namespace

Result<GeometryEvalResult> evaluate_point_clouds(std::span<const Eigen::Vector3f> prediction,
                                                 std::span<const Eigen::Vector3f> ground_truth,
                                                 const GeometryEvalOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  const auto pred = cropped(prediction, o.crop);
  const auto gt = cropped(ground_truth, o.crop);
  if (pred.empty())
    return fail(ErrorCode::kInvalidArgument, "the prediction has no points (after cropping)");
  if (gt.empty())
    return fail(ErrorCode::kInvalidArgument, "the ground truth has no points (after cropping)");
  const NearestNeighbors gt_nn(gt), pred_nn(pred);
  const auto d2s = gt_nn.distances(pred, o.threads);
  const auto s2d = pred_nn.distances(gt, o.threads);
  GeometryEvalResult r;
  std::tie(r.accuracy, r.precision) = summarise(d2s, o);
  std::tie(r.completeness, r.recall) = summarise(s2d, o);
  r.chamfer = 0.5 * (r.accuracy + r.completeness);
  r.f1 = r.precision + r.recall > 0 ? 2 * r.precision * r.recall / (r.precision + r.recall) : 0.0;
  r.prediction_points = pred.size();
  r.gt_points = gt.size();
  return r;
}

Result<GeometryEvalResult> evaluate_meshes(const TriangleMesh& prediction,
                                           const TriangleMesh& ground_truth, double spacing,
                                           const GeometryEvalOptions& options) {
  if (!(spacing > 0)) return fail(ErrorCode::kInvalidArgument, "sampling spacing must be > 0");
  // One sample per spacing² of area: refuse what would not fit in memory (a spacing typed in the
  // wrong unit) before allocating it.
  constexpr double kMaxSamples = 2e8;
  for (const auto* m : {&prediction, &ground_truth}) {
    if (m->faces.empty())
      return fail(ErrorCode::kInvalidArgument,
                  std::string(m == &prediction ? "the predicted" : "the ground-truth") +
                      " mesh has no faces");
    const double samples = surface_area(*m) / (spacing * spacing);
    // A non-finite vertex a face uses makes the area NaN or ∞: refused by name here (NaN passed
    // the comparison below and reached a reserve of 2^63 samples).
    if (!std::isfinite(samples))
      return fail(ErrorCode::kInvalidArgument,
                  std::string(m == &prediction ? "the predicted" : "the ground-truth") +
                      " mesh has a face with a non-finite vertex (NaN or infinite area)");
    if (samples > kMaxSamples)
      return fail(ErrorCode::kInvalidArgument,
                  "sampling spacing " + std::to_string(spacing) + " gives " +
                      std::to_string(samples) + " samples on the " +
                      (m == &prediction ? "predicted" : "ground-truth") +
                      " mesh (at most 2e8): use a larger spacing");
  }
  const auto a = sample_surface(prediction, spacing, 1);
  const auto b = sample_surface(ground_truth, spacing, 2);
  return evaluate_point_clouds(a, b, options);
}

}  // namespace mvgsr::recon
