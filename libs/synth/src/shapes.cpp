// Parametric mesh builders and procedural materials of the synthetic scene.

#include <cmath>
#include <numbers>

#include "synth_internal.h"

namespace mvgsr::synth_detail {

namespace {

/// Hash of an integer lattice point, uniform in [0, 1).
double lattice_value(std::int64_t ix, std::int64_t iy, std::int64_t iz, std::uint64_t seed) {
  const std::uint64_t h = static_cast<std::uint64_t>(ix) * 0x8DA6B343ull ^
                          static_cast<std::uint64_t>(iy) * 0xD8163841ull ^
                          static_cast<std::uint64_t>(iz) * 0xCB1AB31Full;
  return unit_from_bits(mix64(h ^ mix64(seed)));
}

/// Trilinear value noise with smoothstep weights, in [0, 1]; lattice spacing 1.
double value_noise(const Vec3& q, std::uint64_t seed) {
  const Vec3 fl(std::floor(q.x()), std::floor(q.y()), std::floor(q.z()));
  const Vec3 f = q - fl;
  const Vec3 w = f.cwiseProduct(f).cwiseProduct(Vec3::Constant(3.0) - 2.0 * f);
  const auto ix = static_cast<std::int64_t>(fl.x());
  const auto iy = static_cast<std::int64_t>(fl.y());
  const auto iz = static_cast<std::int64_t>(fl.z());
  double corners[2][2][2];
  for (int dz = 0; dz < 2; ++dz)
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx)
        corners[dz][dy][dx] = lattice_value(ix + dx, iy + dy, iz + dz, seed);
  auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
  const double y0 = lerp(lerp(corners[0][0][0], corners[0][0][1], w.x()),
                         lerp(corners[0][1][0], corners[0][1][1], w.x()), w.y());
  const double y1 = lerp(lerp(corners[1][0][0], corners[1][0][1], w.x()),
                         lerp(corners[1][1][0], corners[1][1][1], w.x()), w.y());
  return lerp(y0, y1, w.z());
}

std::int64_t cell_index(double v) {
  return static_cast<std::int64_t>(std::floor(v));
}

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

}  // namespace

Vec3 Material::albedo(const Vec3& p_in_world) const {
  const Vec3 q = tex_from_world * p_in_world + tex_offset;
  bool first = false;
  switch (pattern) {
    case Pattern::kChecker:
      first = ((cell_index(q.x() / cell) + cell_index(q.y() / cell) + cell_index(q.z() / cell)) &
               1) == 0;
      break;
    case Pattern::kStripes:
      first = (cell_index(q.x() / cell) & 1) == 0;
      break;
    case Pattern::kBlobs:
      first = value_noise(q / cell, noise_seed + 1) > 0.5;
      break;
  }
  const double coarse = value_noise(q / (2.5 * cell), noise_seed + 2);
  const double fine = value_noise(q / noise_cell, noise_seed + 3);
  const Vec3& base = first ? palette[0] : palette[1];
  const Vec3 mixed = base + (palette[2] - base) * (0.65 * smoothstep(0.35, 0.75, coarse));
  return (mixed * (0.7 + 0.3 * fine)).cwiseMax(0.0).cwiseMin(1.0);
}

ProfilePoint profile_point(double r, double z, double dr, double dz) {
  const double len = std::hypot(dr, dz);
  return {r, z, dz / len, -dr / len};
}

void add_revolution(MeshBuilder& mesh, std::span<const ProfilePoint> profile, bool closed_loop,
                    int segments, const Rigid3& world_from_local) {
  const int n = static_cast<int>(profile.size());
  std::vector<double> cos_t(static_cast<std::size_t>(segments)),
      sin_t(static_cast<std::size_t>(segments));
  for (int j = 0; j < segments; ++j) {
    const double theta = 2.0 * std::numbers::pi * j / segments;
    cos_t[static_cast<std::size_t>(j)] = std::cos(theta);
    sin_t[static_cast<std::size_t>(j)] = std::sin(theta);
  }
  const Mat3& rotation = world_from_local.R;
  std::vector<int> ring_start(static_cast<std::size_t>(n));
  std::vector<bool> pole(static_cast<std::size_t>(n), false);
  for (int i = 0; i < n; ++i) {
    const ProfilePoint& pp = profile[static_cast<std::size_t>(i)];
    const bool is_end = i == 0 || i == n - 1;
    if (!closed_loop && is_end && pp.r == 0.0) {
      pole[static_cast<std::size_t>(i)] = true;
      ring_start[static_cast<std::size_t>(i)] = mesh.add_vertex(
          world_from_local * Vec3(0, 0, pp.z), rotation * Vec3(0, 0, pp.nz >= 0 ? 1.0 : -1.0));
      continue;
    }
    ring_start[static_cast<std::size_t>(i)] = static_cast<int>(mesh.positions.size());
    for (int j = 0; j < segments; ++j) {
      const double c = cos_t[static_cast<std::size_t>(j)], s = sin_t[static_cast<std::size_t>(j)];
      mesh.add_vertex(world_from_local * Vec3(pp.r * c, pp.r * s, pp.z),
                      rotation * Vec3(pp.nr * c, pp.nr * s, pp.nz));
    }
  }
  auto index = [&](int i, int j) {
    const auto si = static_cast<std::size_t>(i);
    return pole[si] ? ring_start[si] : ring_start[si] + j % segments;
  };
  // Along the profile (tangent T) and around the axis (Θ): Θ × T is the outward normal, so
  // (i, j), (i, j+1), (i+1, j) winds counter-clockwise seen from outside.
  const int bands = closed_loop ? n : n - 1;
  for (int i = 0; i < bands; ++i) {
    const int i2 = (i + 1) % n;
    for (int j = 0; j < segments; ++j) {
      const int a = index(i, j), b = index(i, j + 1), c = index(i2, j), d = index(i2, j + 1);
      if (a != b) mesh.add_face(a, b, c);
      if (c != d) mesh.add_face(b, d, c);
    }
  }
}

namespace {

/// Subdivision points of [b0, b1] into pieces of at most max_edge; the ends are exactly b0, b1.
std::vector<double> split_interval(double b0, double b1, double max_edge) {
  const int count = std::max(1, static_cast<int>(std::ceil((b1 - b0) / max_edge - 1e-9)));
  std::vector<double> out(static_cast<std::size_t>(count) + 1);
  for (int k = 0; k <= count; ++k)
    out[static_cast<std::size_t>(k)] = k == count ? b1 : b0 + (b1 - b0) * k / count;
  return out;
}

}  // namespace

void add_cell_solid(MeshBuilder& mesh, const std::array<std::vector<double>, 3>& breaks,
                    const std::vector<bool>& filled, double max_edge,
                    const Rigid3& world_from_local) {
  const std::array<int, 3> cells = {static_cast<int>(breaks[0].size()) - 1,
                                    static_cast<int>(breaks[1].size()) - 1,
                                    static_cast<int>(breaks[2].size()) - 1};
  auto solid = [&](std::array<int, 3> c) {
    for (int a = 0; a < 3; ++a)
      if (c[static_cast<std::size_t>(a)] < 0 ||
          c[static_cast<std::size_t>(a)] >= cells[static_cast<std::size_t>(a)])
        return false;
    const std::size_t index =
        static_cast<std::size_t>(c[0]) +
        static_cast<std::size_t>(cells[0]) *
            (static_cast<std::size_t>(c[1]) +
             static_cast<std::size_t>(cells[1]) * static_cast<std::size_t>(c[2]));
    return static_cast<bool>(filled[index]);
  };
  for (int a = 0; a < 3; ++a) {
    const int u = (a + 1) % 3, v = (a + 2) % 3;  // e_u × e_v = e_a
    const auto& bu = breaks[static_cast<std::size_t>(u)];
    const auto& bv = breaks[static_cast<std::size_t>(v)];
    for (int m = 0; m <= cells[static_cast<std::size_t>(a)]; ++m) {
      for (int iu = 0; iu < cells[static_cast<std::size_t>(u)]; ++iu) {
        for (int iv = 0; iv < cells[static_cast<std::size_t>(v)]; ++iv) {
          std::array<int, 3> before{}, after{};
          before[static_cast<std::size_t>(a)] = m - 1;
          after[static_cast<std::size_t>(a)] = m;
          before[static_cast<std::size_t>(u)] = after[static_cast<std::size_t>(u)] = iu;
          before[static_cast<std::size_t>(v)] = after[static_cast<std::size_t>(v)] = iv;
          const bool sb = solid(before), sa = solid(after);
          if (sb == sa) continue;
          const double sign = sb ? 1.0 : -1.0;  // outward: away from the solid cell
          Vec3 n_local = Vec3::Zero();
          n_local[a] = sign;
          const Vec3 n_world = world_from_local.R * n_local;
          const auto su = split_interval(bu[static_cast<std::size_t>(iu)],
                                         bu[static_cast<std::size_t>(iu) + 1], max_edge);
          const auto sv = split_interval(bv[static_cast<std::size_t>(iv)],
                                         bv[static_cast<std::size_t>(iv) + 1], max_edge);
          const int nu = static_cast<int>(su.size()), nv = static_cast<int>(sv.size());
          const int first = static_cast<int>(mesh.positions.size());
          for (int t = 0; t < nv; ++t) {
            for (int s = 0; s < nu; ++s) {
              Vec3 p;
              p[a] = breaks[static_cast<std::size_t>(a)][static_cast<std::size_t>(m)];
              p[u] = su[static_cast<std::size_t>(s)];
              p[v] = sv[static_cast<std::size_t>(t)];
              mesh.add_vertex(world_from_local * p, n_world);
            }
          }
          for (int t = 0; t + 1 < nv; ++t) {
            for (int s = 0; s + 1 < nu; ++s) {
              const int p00 = first + t * nu + s, p10 = p00 + 1, p01 = p00 + nu, p11 = p01 + 1;
              if (sign > 0) {
                mesh.add_face(p00, p10, p01);
                mesh.add_face(p10, p11, p01);
              } else {
                mesh.add_face(p00, p01, p10);
                mesh.add_face(p10, p01, p11);
              }
            }
          }
        }
      }
    }
  }
}

void add_ground(MeshBuilder& mesh, double half_size, int n, const Rigid3& world_from_local) {
  const int first = static_cast<int>(mesh.positions.size());
  const Vec3 up = world_from_local.R * Vec3::UnitZ();
  for (int t = 0; t <= n; ++t) {
    for (int s = 0; s <= n; ++s) {
      const double x = s == n ? half_size : -half_size + 2.0 * half_size * s / n;
      const double y = t == n ? half_size : -half_size + 2.0 * half_size * t / n;
      mesh.add_vertex(world_from_local * Vec3(x, y, 0.0), up);
    }
  }
  for (int t = 0; t < n; ++t) {
    for (int s = 0; s < n; ++s) {
      const int p00 = first + t * (n + 1) + s, p10 = p00 + 1, p01 = p00 + n + 1, p11 = p01 + 1;
      mesh.add_face(p00, p10, p01);
      mesh.add_face(p10, p11, p01);
    }
  }
}

}  // namespace mvgsr::synth_detail
