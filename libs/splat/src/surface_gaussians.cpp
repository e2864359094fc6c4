#include "mvgsr/splat/surface_gaussians.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "mvgsr/core/random.h"

namespace mvgsr::splat {

Result<void> SurfaceGaussianOptions::validate() const {
  const auto bad = [](const std::string& what) { return fail(ErrorCode::kInvalidArgument, what); };
  if (count < 1) return bad("count must be >= 1");
  if (sh_degree < 0 || sh_degree > 3) return bad("sh_degree must be 0..3");
  if (!(min_opacity > 0.0f && min_opacity <= max_opacity && max_opacity <= 0.999f))
    return bad("opacities need 0 < min_opacity <= max_opacity <= 0.999");
  if (!(spacing_scale > 0.0f) || !std::isfinite(spacing_scale))
    return bad("spacing_scale must be > 0");
  if (!(flatness > 0.0f && flatness <= 1.0f)) return bad("flatness must be in (0, 1]");
  if (!(sh_rest_sigma >= 0.0f) || !std::isfinite(sh_rest_sigma))
    return bad("sh_rest_sigma must be >= 0");
  return ok();
}

Result<GaussianSet> sample_surface_gaussians(const TriangleMesh& mesh,
                                             const SurfaceGaussianOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  if (mesh.faces.empty()) return fail(ErrorCode::kInvalidArgument, "mesh has no faces");
  const std::size_t nv = mesh.vertices.size();
  const bool has_normals = mesh.normals.size() == nv;
  const bool has_colors = mesh.colors.size() == nv;
  std::vector<double> cumulative(mesh.faces.size());
  double area = 0;
  for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
    const Eigen::Vector3i& face = mesh.faces[f];
    for (int c = 0; c < 3; ++c)
      if (face[c] < 0 || static_cast<std::size_t>(face[c]) >= nv)
        return fail(ErrorCode::kInvalidArgument,
                    "face " + std::to_string(f) + " indexes a missing vertex");
    const Eigen::Vector3d a = mesh.vertices[face[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices[face[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices[face[2]].cast<double>();
    area += 0.5 * (b - a).cross(c - a).norm();
    cumulative[f] = area;
  }
  if (!(area > 0)) return fail(ErrorCode::kInvalidArgument, "mesh has zero area");

  GaussianSet g;
  g.sh_degree = options.sh_degree;
  g.resize(options.count);
  const int K = g.coeffs();
  const double spacing = std::sqrt(area / static_cast<double>(options.count));
  for (std::size_t i = 0; i < options.count; ++i) {
    Rng rng = Rng::for_item(options.seed, i);
    const double pick = rng.uniform() * area;
    const std::size_t f = std::min<std::size_t>(
        mesh.faces.size() - 1,
        static_cast<std::size_t>(std::upper_bound(cumulative.begin(), cumulative.end(), pick) -
                                 cumulative.begin()));
    const Eigen::Vector3i& face = mesh.faces[f];
    // Area-uniform barycentrics.
    const double r1 = std::sqrt(rng.uniform()), r2 = rng.uniform();
    const double w0 = 1 - r1, w1 = r1 * (1 - r2), w2 = r1 * r2;
    const Eigen::Vector3d a = mesh.vertices[face[0]].cast<double>();
    const Eigen::Vector3d b = mesh.vertices[face[1]].cast<double>();
    const Eigen::Vector3d c = mesh.vertices[face[2]].cast<double>();
    const Eigen::Vector3d p = w0 * a + w1 * b + w2 * c;
    Eigen::Vector3d n = (b - a).cross(c - a);
    if (has_normals) {
      const Eigen::Vector3d nn = w0 * mesh.normals[face[0]].cast<double>() +
                                 w1 * mesh.normals[face[1]].cast<double>() +
                                 w2 * mesh.normals[face[2]].cast<double>();
      if (nn.norm() > 1e-12) n = nn;
    }
    if (n.norm() < 1e-300) n = Eigen::Vector3d::UnitZ();
    n.normalize();
    // Tangent frame with a random rotation about the normal; columns (t1, t2, n).
    const Eigen::Vector3d base = n.unitOrthogonal();
    const double angle = rng.uniform(0, 2 * std::numbers::pi);
    const Eigen::Vector3d t1 = std::cos(angle) * base + std::sin(angle) * n.cross(base);
    const Eigen::Vector3d t2 = n.cross(t1);
    Eigen::Matrix3d R;
    R.col(0) = t1;
    R.col(1) = t2;
    R.col(2) = n;
    const Eigen::Quaterniond q(R);
    const double s1 = options.spacing_scale * spacing * rng.uniform(0.7, 1.3);
    const double s2 = options.spacing_scale * spacing * rng.uniform(0.7, 1.3);
    const double sn = options.flatness * std::min(s1, s2);
    for (int k = 0; k < 3; ++k) g.means[3 * i + k] = static_cast<float>(p[k]);
    g.log_scales[3 * i] = static_cast<float>(std::log(s1));
    g.log_scales[3 * i + 1] = static_cast<float>(std::log(s2));
    g.log_scales[3 * i + 2] = static_cast<float>(std::log(sn));
    g.quats[4 * i] = static_cast<float>(q.w());
    g.quats[4 * i + 1] = static_cast<float>(q.x());
    g.quats[4 * i + 2] = static_cast<float>(q.y());
    g.quats[4 * i + 3] = static_cast<float>(q.z());
    const double o = rng.uniform(options.min_opacity, options.max_opacity);
    g.opacity_logits[i] = static_cast<float>(std::log(o / (1 - o)));
    Eigen::Vector3d color(0.5, 0.5, 0.5);
    if (has_colors)
      color = w0 * mesh.colors[face[0]].cast<double>() + w1 * mesh.colors[face[1]].cast<double>() +
              w2 * mesh.colors[face[2]].cast<double>();
    float* sh = &g.sh[i * static_cast<std::size_t>(K) * 3];
    for (int ch = 0; ch < 3; ++ch) sh[ch] = static_cast<float>((color[ch] - 0.5) / kShC0);
    for (int k = 1; k < K; ++k)
      for (int ch = 0; ch < 3; ++ch)
        sh[k * 3 + ch] = static_cast<float>(options.sh_rest_sigma * rng.normal());
  }
  return g;
}

}  // namespace mvgsr::splat
