#include "mvgsr/train/init.h"

#include <algorithm>
#include <cmath>

#include "mvgsr/core/random.h"
#include "mvgsr/recon/geometry_eval.h"

namespace mvgsr::train {

Result<void> InitOptions::validate() const {
  if (sh_degree < 0 || sh_degree > 3)
    return fail(ErrorCode::kInvalidArgument, "sh degree must be 0..3");
  if (!(initial_opacity > 0 && initial_opacity < 1))
    return fail(ErrorCode::kInvalidArgument, "initial opacity must be in (0, 1)");
  if (!(random_radius > 0))
    return fail(ErrorCode::kInvalidArgument, "random init radius must be > 0");
  if (!(background_far > random_radius))
    return fail(ErrorCode::kInvalidArgument, "background far distance must exceed the radius");
  return ok();
}

std::vector<ScenePoint> random_init_points(const InitOptions& o, std::span<const Camera> cameras) {
  Rng rng(Rng::mix(o.seed ^ 0x1A17ull));
  std::vector<ScenePoint> pts(o.random_points);
  for (auto& p : pts) {
    Vec3 x;
    do x = Vec3(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    while (x.squaredNorm() > 1.0);
    p.position = o.random_radius * x;
    p.color = Eigen::Vector3f::Constant(static_cast<float>(rng.uniform(0.3, 0.7)));
  }
  if (cameras.empty()) return pts;
  const double r2 = o.random_radius * o.random_radius;
  for (std::size_t i = 0; i < o.background_points; ++i) {
    const Camera& cam = cameras[static_cast<std::size_t>(
        rng.uniform_int(0, static_cast<std::int64_t>(cameras.size()) - 1))];
    const Vec3 c = cam.center_in_world();
    const Vec3 d = cam.ray_in_world(rng.uniform(0, cam.intrinsics.width),
                                    rng.uniform(0, cam.intrinsics.height))
                       .normalized();
    // Start beyond the ball (where the ray leaves it) and never nearer to the camera than the
    // scene centre is: points between the cameras and the object would be floaters in every
    // other view.
    const double b = c.dot(d), disc = b * b - (c.squaredNorm() - r2);
    double t_near = disc > 0 ? std::max(0.0, -b + std::sqrt(disc)) : 0.0;
    t_near = std::max(t_near, c.norm());
    if (t_near >= o.background_far) continue;
    const double inv = rng.uniform(1.0 / o.background_far, 1.0 / t_near);
    ScenePoint p;
    p.position = c + d / inv;
    p.color = Eigen::Vector3f::Constant(static_cast<float>(rng.uniform(0.3, 0.7)));
    pts.push_back(p);
  }
  return pts;
}

Result<GaussianSet> init_from_points(std::span<const ScenePoint> points, const InitOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  if (points.size() < 2)
    return fail(ErrorCode::kInvalidArgument, "initialisation needs at least 2 points");
  std::vector<Eigen::Vector3f> xyz(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) xyz[i] = points[i].position.cast<float>();
  // k = 4: the first neighbour of a point is itself (distance 0).
  const recon::NearestNeighbors nn(xyz);
  const int k = static_cast<int>(std::min<std::size_t>(4, points.size()));
  const auto d = nn.knn_distances(xyz, k, o.threads);
  GaussianSet g;
  g.sh_degree = o.sh_degree;
  g.resize(points.size());
  const int K = g.coeffs();
  const float logit = std::log(o.initial_opacity / (1 - o.initial_opacity));
  for (std::size_t i = 0; i < points.size(); ++i) {
    double mean_sq = 0;
    for (int j = 1; j < k; ++j)
      mean_sq += d[i * static_cast<std::size_t>(k) + static_cast<std::size_t>(j)] *
                 d[i * static_cast<std::size_t>(k) + static_cast<std::size_t>(j)];
    mean_sq /= std::max(1, k - 1);
    const float log_scale =
        static_cast<float>(0.5 * std::log(std::max(mean_sq, 1e-14)));  // log(sqrt(mean d²))
    for (int a = 0; a < 3; ++a) {
      g.means[3 * i + static_cast<std::size_t>(a)] = xyz[i][a];
      g.log_scales[3 * i + static_cast<std::size_t>(a)] = log_scale;
      g.sh[i * static_cast<std::size_t>(K) * 3 + static_cast<std::size_t>(a)] =
          (points[i].color[a] - 0.5f) / kShC0;
    }
    g.quats[4 * i] = 1.f;
    g.opacity_logits[i] = logit;
  }
  return g;
}

}  // namespace mvgsr::train
