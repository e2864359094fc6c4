#pragma once
/// Plain geometry containers shared by the synthetic generator, mesh extraction, evaluation and IO.

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <span>
#include <vector>

namespace mvgsr {

/// Indexed triangle mesh; `normals` and `colors` are per vertex and either empty or vertex-sized.
/// Colours are 0..1 RGB. Faces wind counter-clockwise seen from outside (normal side).
struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3f> colors;
  std::vector<Eigen::Vector3i> faces;
};

/// Point cloud with optional per-point normals and 0..1 colours (empty or point-sized).
struct PointCloud {
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector3f> colors;
};

/// Number of SH coefficients per colour channel for a degree (0..3): (d+1)².
constexpr int sh_coeff_count(int degree) {
  return (degree + 1) * (degree + 1);
}

/// A set of 3D Gaussians as structure-of-arrays, in the parameterisation the trainer optimises and
/// the standard 3DGS `.ply` stores: log-scales, unnormalised quaternions (w, x, y, z), opacity
/// logits, SH coefficients. Layout: `means[3i+k]`, `log_scales[3i+k]`, `quats[4i+k]`,
/// `opacity_logits[i]`, `sh[(i*K + k)*3 + c]` with K = sh_coeff_count(sh_degree), k the SH
/// coefficient (0 = DC), c the colour channel.
struct GaussianSet {
  int sh_degree = 0;
  std::vector<float> means;
  std::vector<float> log_scales;
  std::vector<float> quats;
  std::vector<float> opacity_logits;
  std::vector<float> sh;

  [[nodiscard]] std::size_t size() const { return opacity_logits.size(); }
  [[nodiscard]] int coeffs() const { return sh_coeff_count(sh_degree); }
  void resize(std::size_t n) {
    means.resize(3 * n);
    log_scales.resize(3 * n);
    quats.resize(4 * n);
    opacity_logits.resize(n);
    sh.resize(n * static_cast<std::size_t>(coeffs()) * 3);
  }
  bool operator==(const GaussianSet&) const = default;
};

/// Keeps, in place and in order, the rows `i` of a row-major array (`stride` values per row) with
/// `keep[i] != 0`; `keep` has one entry per row.
template <typename T>
void keep_rows(std::vector<T>& v, std::span<const std::uint8_t> keep, std::size_t stride) {
  std::size_t w = 0;
  for (std::size_t i = 0; i < keep.size(); ++i) {
    if (!keep[i]) continue;
    if (w != i)
      std::copy_n(v.begin() + static_cast<std::ptrdiff_t>(i * stride), stride,
                  v.begin() + static_cast<std::ptrdiff_t>(w * stride));
    ++w;
  }
  v.resize(w * stride);
}

/// Keeps, in place and in order, the Gaussians `i` of `g` with `keep[i] != 0` (one entry per
/// Gaussian).
void keep_gaussians(GaussianSet& g, std::span<const std::uint8_t> keep);

/// The Gaussians `idx` of `g`, in that order (an index may repeat).
[[nodiscard]] GaussianSet gather_gaussians(const GaussianSet& g, std::span<const std::size_t> idx);

/// Reorders the rows of a row-major array (`stride` values per row): row k becomes old row
/// order[k]. `order` is a permutation of the rows.
template <typename T>
void permute_rows(std::vector<T>& v, std::span<const std::uint32_t> order, std::size_t stride) {
  std::vector<T> out(v.size());
  for (std::size_t k = 0; k < order.size(); ++k)
    std::copy_n(v.begin() + static_cast<std::ptrdiff_t>(order[k] * stride), stride,
                out.begin() + static_cast<std::ptrdiff_t>(k * stride));
  v.swap(out);
}

/// Reorders the Gaussians: Gaussian k becomes old Gaussian order[k] (a permutation).
void permute_gaussians(GaussianSet& g, std::span<const std::uint32_t> order);

/// The Gaussians' order along a Morton (Z-order) curve of their means, quantised to 21 bits per
/// axis in the means' bounding box; ties keep index order, non-finite means go last. Gaussians
/// near each other in space are then near each other in memory: a view's frustum holds whole
/// runs of them, so a 16-Gaussian batch is mostly all in or all out.
[[nodiscard]] std::vector<std::uint32_t> morton_order(const GaussianSet& g);
/// The same for bare means (x, y, z per Gaussian).
[[nodiscard]] std::vector<std::uint32_t> morton_order(std::span<const float> means);

/// SH band-0 constant: colour = 0.5 + kShC0 * f_dc.
inline constexpr float kShC0 = 0.28209479177387814f;

}  // namespace mvgsr
