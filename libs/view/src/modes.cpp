#include "mvgsr/view/modes.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace mvgsr::view {

namespace {
constexpr float kShC0 = 0.28209479177387814f;
constexpr std::array<std::string_view, kRenderModeCount> kModeNames = {
    "rgb", "depth", "normal", "opacity", "size", "contribution", "floaters"};
const Eigen::Vector3f kSelectionTint(1.0f, 0.55f, 0.1f);
const Eigen::Vector3f kFloaterColour(1.0f, 0.1f, 0.1f);
constexpr float kDim = 0.35f;

/// The DC colour at 35 % (context for the highlighted Gaussians).
Eigen::Vector3f dimmed(const float* dc) {
  return {kDim * std::max(dc[0] * kShC0 + 0.5f, 0.f), kDim * std::max(dc[1] * kShC0 + 0.5f, 0.f),
          kDim * std::max(dc[2] * kShC0 + 0.5f, 0.f)};
}

float sigmoid(float x) {
  return 1.f / (1.f + std::exp(-x));
}

/// Camera-space normal of Gaussian i: the axis of its smallest scale, facing the camera (the
/// rasterizer's rule: n·t < 0).
Eigen::Vector3f camera_normal(const GaussianSet& m, std::size_t i, const Eigen::Matrix3f& R,
                              const Eigen::Vector3f& t_cam) {
  Eigen::Quaternionf q(m.quats[4 * i], m.quats[4 * i + 1], m.quats[4 * i + 2], m.quats[4 * i + 3]);
  q.normalize();
  const Eigen::Matrix3f rot = q.toRotationMatrix();
  int k = 0;
  for (int a = 1; a < 3; ++a)
    if (m.log_scales[3 * i + a] < m.log_scales[3 * i + k]) k = a;
  Eigen::Vector3f n = R * rot.col(k);
  if (n.dot(t_cam) > 0) n = -n;
  return n;
}

std::pair<float, float> percentiles(std::vector<float> v, std::pair<float, float> fallback) {
  if (v.empty()) return fallback;
  const auto lo_it = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 50);
  std::nth_element(v.begin(), lo_it, v.end());
  const float lo = *lo_it;
  const auto hi_it = v.begin() + static_cast<std::ptrdiff_t>(v.size() * 49 / 50);
  std::nth_element(v.begin(), hi_it, v.end());
  return {lo, std::max(*hi_it, lo + 1e-6f)};
}
}  // namespace

std::string_view to_string(RenderMode mode) {
  return kModeNames[static_cast<std::size_t>(mode)];
}

Result<RenderMode> parse_render_mode(std::string_view name) {
  for (std::size_t i = 0; i < kModeNames.size(); ++i)
    if (kModeNames[i] == name) return static_cast<RenderMode>(i);
  return fail(ErrorCode::kInvalidArgument,
              "unknown render mode '" + std::string(name) +
                  "' (rgb, depth, normal, opacity, size, contribution, floaters)");
}

Eigen::Vector3f turbo(float t) {
  t = std::clamp(t, 0.f, 1.f);
  const Eigen::Vector4f k4(1.f, t, t * t, t * t * t);
  const Eigen::Vector2f k2(k4[2] * k4[2], k4[3] * k4[2]);
  const Eigen::Vector4f r4(0.13572138f, 4.61539260f, -42.66032258f, 132.13108234f);
  const Eigen::Vector4f g4(0.09140261f, 2.19418839f, 4.84296658f, -14.18503333f);
  const Eigen::Vector4f b4(0.10667330f, 12.64194608f, -60.58204836f, 110.36276771f);
  const Eigen::Vector2f r2(-152.94239396f, 59.28637943f);
  const Eigen::Vector2f g2(4.27729857f, 2.82956604f);
  const Eigen::Vector2f b2(-89.90310912f, 27.34824973f);
  return {std::clamp(k4.dot(r4) + k2.dot(r2), 0.f, 1.f),
          std::clamp(k4.dot(g4) + k2.dot(g2), 0.f, 1.f),
          std::clamp(k4.dot(b4) + k2.dot(b2), 0.f, 1.f)};
}

std::pair<float, float> depth_range(const GaussianSet& model, const Camera& camera) {
  const Eigen::Matrix3f R = camera.cam_from_world.R.cast<float>();
  const Eigen::Vector3f t = camera.cam_from_world.t.cast<float>();
  std::vector<float> z;
  z.reserve(model.size());
  for (std::size_t i = 0; i < model.size(); ++i) {
    const float zi = R.row(2).dot(Eigen::Vector3f(model.means[3 * i], model.means[3 * i + 1],
                                                  model.means[3 * i + 2])) +
                     t[2];
    if (zi > 0.2f) z.push_back(zi);
  }
  return percentiles(std::move(z), {0.5f, 5.f});
}

std::pair<float, float> size_range(const GaussianSet& model) {
  std::vector<float> s(model.size());
  for (std::size_t i = 0; i < model.size(); ++i)
    s[i] = std::max({model.log_scales[3 * i], model.log_scales[3 * i + 1],
                     model.log_scales[3 * i + 2]}) /
           std::log(10.f);
  return percentiles(std::move(s), {-3.f, -1.f});
}

bool mode_model(const GaussianSet& model, const Camera& camera, const ModeParams& p,
                const GaussianTags& tags, GaussianSet& out) {
  const std::size_t n = model.size();
  const bool any_selected = [&] {
    if (!p.show_selection) return false;
    for (std::size_t i = 0; i < n; ++i)
      if (tags.values[4 * i + 2] > 0.5f) return true;
    return false;
  }();
  if (p.mode == RenderMode::kRgb && !any_selected) return false;
  const Eigen::Matrix3f R = camera.cam_from_world.R.cast<float>();
  const Eigen::Vector3f t = camera.cam_from_world.t.cast<float>();
  const int src_k = model.coeffs();
  const bool rgb = p.mode == RenderMode::kRgb;
  out.sh_degree = rgb ? model.sh_degree : 0;
  out.means = model.means;
  out.log_scales = model.log_scales;
  out.quats = model.quats;
  out.opacity_logits = model.opacity_logits;
  const int k_out = rgb ? src_k : 1;
  out.sh.assign(n * static_cast<std::size_t>(k_out) * 3, 0.f);
  const auto set_colour = [&](std::size_t i, const Eigen::Vector3f& c) {
    for (int ch = 0; ch < 3; ++ch) out.sh[i * 3 + ch] = (c[ch] - 0.5f) / kShC0;
  };
  for (std::size_t i = 0; i < n; ++i) {
    const bool selected = p.show_selection && tags.values[4 * i + 2] > 0.5f;
    if (rgb) {
      const float* src = &model.sh[i * src_k * 3];
      float* dst = &out.sh[i * k_out * 3];
      if (!selected) {
        std::copy_n(src, src_k * 3, dst);
        continue;
      }
      // 0.5·(SH + 0.5) + 0.5·tint = SH' + 0.5 with SH' = 0.5·SH and a shifted DC.
      for (int j = 0; j < src_k * 3; ++j) dst[j] = 0.5f * src[j];
      for (int ch = 0; ch < 3; ++ch) dst[ch] += (0.5f * kSelectionTint[ch] - 0.25f) / kShC0;
      continue;
    }
    const Eigen::Vector3f mean(model.means[3 * i], model.means[3 * i + 1], model.means[3 * i + 2]);
    const Eigen::Vector3f tc = R * mean + t;
    Eigen::Vector3f c;
    switch (p.mode) {
      case RenderMode::kDepth:
        c = turbo((tc.z() - p.depth_near) / std::max(p.depth_far - p.depth_near, 1e-6f));
        break;
      case RenderMode::kNormal:
        c = 0.5f * (camera_normal(model, i, R, tc) + Eigen::Vector3f::Ones());
        break;
      case RenderMode::kOpacity:
        c = turbo(sigmoid(model.opacity_logits[i]));
        break;
      case RenderMode::kSize: {
        const float s = std::max({model.log_scales[3 * i], model.log_scales[3 * i + 1],
                                  model.log_scales[3 * i + 2]}) /
                        std::log(10.f);
        c = turbo((s - p.size_lo) / std::max(p.size_hi - p.size_lo, 1e-6f));
        break;
      }
      case RenderMode::kContribution: {
        // Never dominant anywhere (count 0): the dimmed colour; 1 view: red … cap views: blue.
        const float count = tags.values[4 * i];
        const float* dc = &model.sh[i * src_k * 3];
        c = count < 0      ? Eigen::Vector3f(0.5f, 0.5f, 0.5f)
            : count < 0.5f ? dimmed(dc)
                           : turbo(0.9f - 0.8f * (std::min(count, p.contribution_cap) - 1.f) /
                                              std::max(p.contribution_cap - 1.f, 1.f));
        break;
      }
      case RenderMode::kFloaters:
      default: {
        c = tags.values[4 * i + 1] > 0.5f ? kFloaterColour : dimmed(&model.sh[i * src_k * 3]);
        break;
      }
    }
    if (selected) c = 0.5f * c + 0.5f * kSelectionTint;
    set_colour(i, c);
  }
  return true;
}

void tag_near_cameras(const GaussianSet& model, std::span<const Vec3> centers, float radius,
                      GaussianTags& tags) {
  const float r2 = radius * radius;
  for (std::size_t i = 0; i < model.size(); ++i) {
    const Eigen::Vector3f m(model.means[3 * i], model.means[3 * i + 1], model.means[3 * i + 2]);
    bool near = false;
    for (const Vec3& c : centers)
      if ((m - c.cast<float>()).squaredNorm() < r2) {
        near = true;
        break;
      }
    tags.values[4 * i + 1] = near ? 1.f : 0.f;
  }
}

std::size_t tag_in_box(const GaussianSet& model, const Eigen::Vector3f& lo,
                       const Eigen::Vector3f& hi, GaussianTags& tags) {
  std::size_t count = 0;
  for (std::size_t i = 0; i < model.size(); ++i) {
    bool in = true;
    for (int k = 0; k < 3; ++k)
      in = in && model.means[3 * i + k] >= lo[k] && model.means[3 * i + k] <= hi[k];
    tags.values[4 * i + 2] = in ? 1.f : 0.f;
    count += in;
  }
  return count;
}

void clear_selection(GaussianTags& tags) {
  for (std::size_t i = 0; i < tags.size(); ++i) tags.values[4 * i + 2] = 0.f;
}

}  // namespace mvgsr::view
