// Brute-force double-precision reference renderer. Deliberately plain: Eigen doubles, one pixel at
// a time, natural-log exponent, std::exp; shares no code with the CPU backend's kernels.
#include "mvgsr/splat/reference.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

namespace mvgsr::splat {

namespace {

constexpr double kC0 = 0.28209479177387814;
constexpr double kC1 = 0.4886025119029199;
constexpr double kC2[5] = {1.0925484305920792, -1.0925484305920792, 0.31539156525252005,
                           -1.0925484305920792, 0.5462742152960396};
constexpr double kC3[7] = {-0.5900435899266435, 2.890611442640554,   -0.4570457994644658,
                           0.3731763325901154,  -0.4570457994644658, 1.445305721320277,
                           -0.5900435899266435};

void sh_basis(const Vec3& d, int degree, double* Y) {
  const double x = d.x(), y = d.y(), z = d.z();
  Y[0] = kC0;
  if (degree >= 1) {
    Y[1] = -kC1 * y;
    Y[2] = kC1 * z;
    Y[3] = -kC1 * x;
  }
  if (degree >= 2) {
    Y[4] = kC2[0] * x * y;
    Y[5] = kC2[1] * y * z;
    Y[6] = kC2[2] * (2 * z * z - x * x - y * y);
    Y[7] = kC2[3] * x * z;
    Y[8] = kC2[4] * (x * x - y * y);
  }
  if (degree >= 3) {
    Y[9] = kC3[0] * y * (3 * x * x - y * y);
    Y[10] = kC3[1] * x * y * z;
    Y[11] = kC3[2] * y * (4 * z * z - x * x - y * y);
    Y[12] = kC3[3] * z * (2 * z * z - 3 * x * x - 3 * y * y);
    Y[13] = kC3[4] * x * (4 * z * z - x * x - y * y);
    Y[14] = kC3[5] * z * (x * x - y * y);
    Y[15] = kC3[6] * x * (x * x - 3 * y * y);
  }
}

struct RefGaussian {
  bool in_front = false;
  double depth = 0;
  double u = 0, v = 0;
  double a = 0, b = 0, c = 0;  // conic
  double opacity = 0;
  Vec3 color = Vec3::Zero();
  Vec3 normal = Vec3::Zero();
  double dist = 0;
  double radius = 0;
  bool visible = false;
};

}  // namespace

ReferenceGaussians ReferenceGaussians::from(const GaussianSet& g) {
  ReferenceGaussians r;
  r.sh_degree = g.sh_degree;
  r.means.assign(g.means.begin(), g.means.end());
  r.log_scales.assign(g.log_scales.begin(), g.log_scales.end());
  r.quats.assign(g.quats.begin(), g.quats.end());
  r.opacity_logits.assign(g.opacity_logits.begin(), g.opacity_logits.end());
  r.sh.assign(g.sh.begin(), g.sh.end());
  return r;
}

Result<ReferenceImage> render_reference(const ReferenceGaussians& g, const Camera& camera,
                                        const RenderOptions& options, ReferenceTrace* record,
                                        const ReferenceTrace* replay) {
  MVGSR_TRY_VOID(camera.intrinsics.validate());
  MVGSR_TRY_VOID(options.validate(camera.intrinsics.width, camera.intrinsics.height));
  const std::size_t n = g.size();
  const int K = sh_coeff_count(g.sh_degree);
  if (g.means.size() != 3 * n || g.log_scales.size() != 3 * n || g.quats.size() != 4 * n ||
      g.sh.size() != n * static_cast<std::size_t>(K) * 3 ||
      (!g.mean2d_offsets.empty() && g.mean2d_offsets.size() != 2 * n))
    return fail(ErrorCode::kInconsistent, "reference Gaussian arrays disagree in size");
  const int degree = options.sh_degree < 0 ? g.sh_degree : options.sh_degree;
  if (degree > g.sh_degree) return fail(ErrorCode::kInvalidArgument, "SH degree above the model's");
  const auto& k = camera.intrinsics;
  const int W = k.width, H = k.height;
  const std::size_t npix = static_cast<std::size_t>(W) * H;
  if (replay && (replay->gaussians.size() != n || replay->pixel_start.size() != npix + 1))
    return fail(ErrorCode::kInconsistent, "replay trace is of another scene");

  const Mat3 Wr = camera.cam_from_world.R;
  const Vec3 tcw = camera.cam_from_world.t;
  const Vec3 centre = camera.center_in_world();
  const double lim_x_neg = (k.cx + 0.15 * W) / k.fx, lim_x_pos = (W - k.cx + 0.15 * W) / k.fx;
  const double lim_y_neg = (k.cy + 0.15 * H) / k.fy, lim_y_pos = (H - k.cy + 0.15 * H) / k.fy;

  std::vector<RefGaussian> gs(n);
  std::vector<ReferenceTrace::GaussianDecisions> dec(n);
  for (std::size_t i = 0; i < n; ++i) {
    RefGaussian& q = gs[i];
    ReferenceTrace::GaussianDecisions& d = dec[i];
    const Vec3 mu(g.means[3 * i], g.means[3 * i + 1], g.means[3 * i + 2]);
    const Vec3 t = Wr * mu + tcw;
    const Eigen::Quaterniond quat(g.quats[4 * i], g.quats[4 * i + 1], g.quats[4 * i + 2],
                                  g.quats[4 * i + 3]);
    const Mat3 R = quat.normalized().toRotationMatrix();
    const Vec3 s(std::exp(g.log_scales[3 * i]), std::exp(g.log_scales[3 * i + 1]),
                 std::exp(g.log_scales[3 * i + 2]));
    const Mat3 cov = R * s.cwiseAbs2().asDiagonal() * R.transpose();
    // Mean clamp for J.
    const double xr = t.x() / t.z(), yr = t.y() / t.z();
    if (replay) {
      d.clamp_x = replay->gaussians[i].clamp_x;
      d.clamp_y = replay->gaussians[i].clamp_y;
    } else {
      d.clamp_x = xr < -lim_x_neg ? -1 : (xr > lim_x_pos ? 1 : 0);
      d.clamp_y = yr < -lim_y_neg ? -1 : (yr > lim_y_pos ? 1 : 0);
    }
    const double txc =
        d.clamp_x < 0 ? -lim_x_neg * t.z() : (d.clamp_x > 0 ? lim_x_pos * t.z() : t.x());
    const double tyc =
        d.clamp_y < 0 ? -lim_y_neg * t.z() : (d.clamp_y > 0 ? lim_y_pos * t.z() : t.y());
    Eigen::Matrix<double, 2, 3> J;
    J << k.fx / t.z(), 0, -k.fx * txc / (t.z() * t.z()), 0, k.fy / t.z(),
        -k.fy * tyc / (t.z() * t.z());
    Eigen::Matrix2d S2 = J * Wr * cov * Wr.transpose() * J.transpose();
    S2(0, 0) += kDilation;
    S2(1, 1) += kDilation;
    const double det = S2.determinant();
    d.in_front = replay ? replay->gaussians[i].in_front : (t.z() > options.near_plane && det > 0);
    if (!d.in_front) continue;
    q.in_front = true;
    q.depth = t.z();
    q.a = S2(1, 1) / det;
    q.b = -S2(0, 1) / det;
    q.c = S2(0, 0) / det;
    q.u = k.fx * xr + k.cx;
    q.v = k.fy * yr + k.cy;
    if (!g.mean2d_offsets.empty()) {
      q.u += g.mean2d_offsets[2 * i];
      q.v += g.mean2d_offsets[2 * i + 1];
    }
    q.opacity = 1.0 / (1.0 + std::exp(-g.opacity_logits[i]));
    // Normal: smallest-scale axis, facing the camera.
    if (replay) {
      d.axis = replay->gaussians[i].axis;
    } else {
      Eigen::Index axis = 0;
      Vec3(g.log_scales[3 * i], g.log_scales[3 * i + 1], g.log_scales[3 * i + 2]).minCoeff(&axis);
      d.axis = static_cast<int>(axis);
    }
    const Vec3 n_c = Wr * R.col(d.axis);
    d.flip = replay ? replay->gaussians[i].flip : (n_c.dot(t) > 0 ? -1.0 : 1.0);
    q.normal = d.flip * n_c;
    q.dist = -q.normal.dot(t);
    // Colour.
    double Y[16] = {};
    sh_basis((mu - centre).normalized(), degree, Y);
    for (int c = 0; c < 3; ++c) {
      double v = 0.5;
      for (int kk = 0; kk < sh_coeff_count(degree); ++kk)
        v += Y[kk] * g.sh[(i * static_cast<std::size_t>(K) + kk) * 3 + c];
      d.color_clamped[c] = replay ? replay->gaussians[i].color_clamped[c] : v < 0;
      q.color[c] = d.color_clamped[c] ? 0.0 : v;
    }
    // 3DGS radius and visibility of the 3σ box.
    const double mid = 0.5 * (S2(0, 0) + S2(1, 1));
    const double lambda1 = mid + std::sqrt(std::max(0.1, mid * mid - det));
    const double ex = 3 * std::sqrt(S2(0, 0)), ey = 3 * std::sqrt(S2(1, 1));
    const double x_lo = std::max(0.0, std::ceil(q.u - ex - 0.5));
    const double x_hi = std::min(W - 1.0, std::floor(q.u + ex - 0.5));
    const double y_lo = std::max(0.0, std::ceil(q.v - ey - 0.5));
    const double y_hi = std::min(H - 1.0, std::floor(q.v + ey - 0.5));
    q.visible = x_lo <= x_hi && y_lo <= y_hi;
    q.radius = q.visible ? std::ceil(3 * std::sqrt(lambda1)) : 0.0;
  }

  std::vector<std::uint32_t> order;
  for (std::size_t i = 0; i < n; ++i)
    if (gs[i].in_front) order.push_back(static_cast<std::uint32_t>(i));
  std::stable_sort(order.begin(), order.end(),
                   [&](std::uint32_t x, std::uint32_t y) { return gs[x].depth < gs[y].depth; });

  ReferenceImage out;
  out.width = W;
  out.height = H;
  out.rgb.assign(3 * npix, 0);
  out.alpha.assign(npix, 0);
  out.normal.assign(3 * npix, 0);
  out.distance.assign(npix, 0);
  out.depth.assign(npix, 0);
  out.expected_depth.assign(npix, 0);
  out.max_weight.assign(n, 0);
  out.radius.resize(n);
  out.visible.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    out.radius[i] = gs[i].radius;
    out.visible[i] = gs[i].visible ? 1 : 0;
  }
  if (record) {
    record->pixel_start.assign(npix + 1, 0);
    record->contributions.clear();
    record->depth_valid.assign(npix, 0);
    record->gaussians = dec;
  }

  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const std::size_t p = static_cast<std::size_t>(y) * W + x;
      const double px = x + 0.5, py = y + 0.5;
      const bool counted =
          options.statistic_ignore == nullptr || options.statistic_ignore->at(x, y) == 0;
      double T = 1;
      Vec3 C = Vec3::Zero(), N = Vec3::Zero();
      double D = 0, Z = 0;
      if (record) record->pixel_start[p] = static_cast<std::uint32_t>(record->contributions.size());
      const auto blend = [&](std::uint32_t i, double alpha) {
        const RefGaussian& q = gs[i];
        const double w = alpha * T;
        C += w * q.color;
        N += w * q.normal;
        D += w * q.dist;
        Z += w * q.depth;
        if (counted)
          out.max_weight[i] = std::max(out.max_weight[i], options.max_transmittance ? T : w);
        T *= 1 - alpha;
      };
      const auto gauss = [&](const RefGaussian& q) {
        const double dx = q.u - px, dy = q.v - py;
        return -0.5 * (q.a * dx * dx + q.c * dy * dy) - q.b * dx * dy;
      };
      if (replay) {
        for (std::uint32_t e = replay->pixel_start[p]; e < replay->pixel_start[p + 1]; ++e) {
          const auto& c = replay->contributions[e];
          const RefGaussian& q = gs[c.gaussian];
          blend(c.gaussian,
                c.clamped ? static_cast<double>(kMaxAlpha) : q.opacity * std::exp(gauss(q)));
        }
      } else {
        for (const std::uint32_t i : order) {
          const RefGaussian& q = gs[i];
          const double power = gauss(q);
          if (power < -4.5) continue;  // outside the 3σ ellipse
          const double og = q.opacity * std::exp(power);
          const double alpha = std::min(static_cast<double>(kMaxAlpha), og);
          if (alpha < static_cast<double>(kMinAlpha)) continue;
          if (T * (1 - alpha) < static_cast<double>(kMinTransmittance)) break;
          if (record) record->contributions.push_back({i, og >= static_cast<double>(kMaxAlpha)});
          blend(i, alpha);
        }
      }
      for (int c = 0; c < 3; ++c) {
        out.rgb[3 * p + c] = C[c] + T * options.background[c];
        out.normal[3 * p + c] = N[c];
      }
      out.alpha[p] = 1 - T;
      out.distance[p] = D;
      out.expected_depth[p] = Z;
      const Vec3 ray((px - k.cx) / k.fx, (py - k.cy) / k.fy, 1.0);
      const double den = -N.dot(ray);
      const bool depth_ok = replay ? replay->depth_valid[p] != 0 : den > kMinDepthDenominator;
      out.depth[p] = depth_ok ? D / den : 0.0;
      if (record) record->depth_valid[p] = depth_ok ? 1 : 0;
    }
  }
  if (record) record->pixel_start[npix] = static_cast<std::uint32_t>(record->contributions.size());
  return out;
}

}  // namespace mvgsr::splat
