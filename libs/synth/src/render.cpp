// CPU renderer of the synthetic scene: a z-buffer rasterizer finds the visible triangle per sample,
// then the sample's ray is intersected with that triangle's plane in double precision, so depth,
// position and normal are exact for the triangle that is seen (the rasterizer's interpolated depth
// only decides visibility).

#include <cmath>
#include <limits>
#include <string>

#include "mvgsr/core/check.h"
#include "mvgsr/core/parallel.h"
#include "mvgsr/synth/synth.h"
#include "synth_internal.h"

namespace mvgsr::synth_detail {

namespace {

/// Near plane in camera z; the parts of triangles closer to the camera are clipped away.
constexpr double kNearZ = 0.05;
/// Tile edge in output pixels; one task rasterizes one tile.
constexpr int kTilePixels = 16;

/// A triangle (or part of one after near clipping) in sample-grid coordinates, where sample
/// (X, Y) sits at integer coordinates, i.e. at continuous pixel ((X + 0.5) / s, (Y + 0.5) / s).
struct ScreenTri {
  std::array<double, 3> x{}, y{}, inv_z{};
  double inv_area = 0;  ///< 1 / signed area
  int face = -1;
  int x0 = 0, x1 = -1, y0 = 0, y1 = -1;  ///< inclusive sample bounding box, clamped to the grid
};

/// Edge function of (a, b) at p, evaluated with the endpoints in a canonical order so that the two
/// triangles sharing an edge compute the very same number (negated): with inclusive inside tests,
/// no sample on a shared edge is missed by both, whatever the rounding.
inline double edge_fn(double ax, double ay, double bx, double by, double px, double py) {
  if (ax < bx || (ax == bx && ay < by)) return (bx - ax) * (py - ay) - (by - ay) * (px - ax);
  return -((ax - bx) * (py - by) - (ay - by) * (px - bx));
}

struct SampleGrid {
  int width = 0, height = 0, scale = 1;
  std::vector<int> face;  ///< visible face per sample, -1 where none
};

/// Clips a camera-space triangle to z >= kNearZ and appends its screen triangles.
void setup_triangle(const std::array<Vec3, 3>& q, int face, const Intrinsics& k, int scale,
                    int grid_w, int grid_h, std::vector<ScreenTri>& out) {
  std::array<Vec3, 4> poly;
  int count = 0;
  for (int i = 0; i < 3; ++i) {
    const Vec3& cur = q[static_cast<std::size_t>(i)];
    const Vec3& nxt = q[static_cast<std::size_t>((i + 1) % 3)];
    const bool cur_in = cur.z() >= kNearZ, nxt_in = nxt.z() >= kNearZ;
    if (cur_in) poly[static_cast<std::size_t>(count++)] = cur;
    if (cur_in != nxt_in) {
      // Interpolate from the inside end, so the neighbour sharing this edge (which walks it the
      // other way) computes the same point and no crack opens along the clipped edge.
      const Vec3& in = cur_in ? cur : nxt;
      const Vec3& out_end = cur_in ? nxt : cur;
      const double t = (kNearZ - in.z()) / (out_end.z() - in.z());
      Vec3 p = in + t * (out_end - in);
      p.z() = kNearZ;
      poly[static_cast<std::size_t>(count++)] = p;
    }
  }
  if (count < 3) return;
  std::array<double, 4> gx{}, gy{}, iz{};
  for (int i = 0; i < count; ++i) {
    const Vec3& p = poly[static_cast<std::size_t>(i)];
    gx[static_cast<std::size_t>(i)] = (k.fx * p.x() / p.z() + k.cx) * scale - 0.5;
    gy[static_cast<std::size_t>(i)] = (k.fy * p.y() / p.z() + k.cy) * scale - 0.5;
    iz[static_cast<std::size_t>(i)] = 1.0 / p.z();
  }
  for (int fan = 0; fan + 2 < count; ++fan) {
    const std::array<int, 3> idx = {0, fan + 1, fan + 2};
    ScreenTri t;
    t.face = face;
    for (int c = 0; c < 3; ++c) {
      const auto src = static_cast<std::size_t>(idx[static_cast<std::size_t>(c)]);
      t.x[static_cast<std::size_t>(c)] = gx[src];
      t.y[static_cast<std::size_t>(c)] = gy[src];
      t.inv_z[static_cast<std::size_t>(c)] = iz[src];
    }
    const double area =
        (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) - (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
    if (!(std::abs(area) > 0) || !std::isfinite(area)) continue;
    t.inv_area = 1.0 / area;
    const double min_x = std::min({t.x[0], t.x[1], t.x[2]}),
                 max_x = std::max({t.x[0], t.x[1], t.x[2]});
    const double min_y = std::min({t.y[0], t.y[1], t.y[2]}),
                 max_y = std::max({t.y[0], t.y[1], t.y[2]});
    if (max_x < 0 || max_y < 0 || min_x > grid_w - 1 || min_y > grid_h - 1) continue;
    t.x0 = static_cast<int>(std::ceil(std::max(min_x, 0.0)));
    t.x1 = static_cast<int>(std::floor(std::min(max_x, static_cast<double>(grid_w - 1))));
    t.y0 = static_cast<int>(std::ceil(std::max(min_y, 0.0)));
    t.y1 = static_cast<int>(std::floor(std::min(max_y, static_cast<double>(grid_h - 1))));
    if (t.x0 > t.x1 || t.y0 > t.y1) continue;
    out.push_back(t);
  }
}

/// Z-buffer rasterization of all faces onto a grid of (width·scale) × (height·scale) samples.
SampleGrid rasterize(const std::vector<Vec3>& p_in_cam, const std::vector<Eigen::Vector3i>& faces,
                     const Intrinsics& k, int scale, int threads) {
  SampleGrid grid;
  grid.width = k.width * scale;
  grid.height = k.height * scale;
  grid.scale = scale;
  grid.face.assign(static_cast<std::size_t>(grid.width) * grid.height, -1);

  std::vector<ScreenTri> tris;
  tris.reserve(faces.size());
  for (std::size_t f = 0; f < faces.size(); ++f) {
    const auto& tri = faces[f];
    const std::array<Vec3, 3> q = {p_in_cam[static_cast<std::size_t>(tri[0])],
                                   p_in_cam[static_cast<std::size_t>(tri[1])],
                                   p_in_cam[static_cast<std::size_t>(tri[2])]};
    if (q[0].z() < kNearZ && q[1].z() < kNearZ && q[2].z() < kNearZ) continue;
    setup_triangle(q, static_cast<int>(f), k, scale, grid.width, grid.height, tris);
  }

  // Bin into tiles in face order, so each tile sees its triangles in the same order on any run.
  const int tile = kTilePixels * scale;
  const int tiles_x = (grid.width + tile - 1) / tile, tiles_y = (grid.height + tile - 1) / tile;
  std::vector<std::vector<int>> bins(static_cast<std::size_t>(tiles_x) * tiles_y);
  for (std::size_t i = 0; i < tris.size(); ++i) {
    const ScreenTri& t = tris[i];
    for (int ty = t.y0 / tile; ty <= t.y1 / tile; ++ty)
      for (int tx = t.x0 / tile; tx <= t.x1 / tile; ++tx)
        bins[static_cast<std::size_t>(ty) * tiles_x + tx].push_back(static_cast<int>(i));
  }

  parallel_for(static_cast<std::int64_t>(bins.size()), threads, [&](std::int64_t b) {
    const int tx = static_cast<int>(b % tiles_x), ty = static_cast<int>(b / tiles_x);
    const int bx0 = tx * tile, by0 = ty * tile;
    const int bx1 = std::min(bx0 + tile, grid.width) - 1,
              by1 = std::min(by0 + tile, grid.height) - 1;
    const int bw = bx1 - bx0 + 1;
    std::vector<double> zbuf(static_cast<std::size_t>(bw) * (by1 - by0 + 1),
                             std::numeric_limits<double>::infinity());
    for (const int ti : bins[static_cast<std::size_t>(b)]) {
      const ScreenTri& t = tris[static_cast<std::size_t>(ti)];
      const double sign = t.inv_area > 0 ? 1.0 : -1.0;
      const int x0 = std::max(t.x0, bx0), x1 = std::min(t.x1, bx1);
      const int y0 = std::max(t.y0, by0), y1 = std::min(t.y1, by1);
      for (int y = y0; y <= y1; ++y) {
        const double py = y;
        for (int x = x0; x <= x1; ++x) {
          const double px = x;
          const double e12 = edge_fn(t.x[1], t.y[1], t.x[2], t.y[2], px, py);
          const double e20 = edge_fn(t.x[2], t.y[2], t.x[0], t.y[0], px, py);
          const double e01 = edge_fn(t.x[0], t.y[0], t.x[1], t.y[1], px, py);
          if (sign * e12 < 0 || sign * e20 < 0 || sign * e01 < 0) continue;
          // 1/z is affine in screen space: perspective-correct depth for the visibility test.
          const double inv_z =
              (e12 * t.inv_z[0] + e20 * t.inv_z[1] + e01 * t.inv_z[2]) * t.inv_area;
          const double z = 1.0 / inv_z;
          const std::size_t local = static_cast<std::size_t>(y - by0) * bw + (x - bx0);
          const std::size_t global = static_cast<std::size_t>(y) * grid.width + x;
          // Equal depths go to the lower face index, so the winner never depends on order.
          if (z < zbuf[local] || (z == zbuf[local] && t.face < grid.face[global])) {
            zbuf[local] = z;
            grid.face[global] = t.face;
          }
        }
      }
    }
  });
  return grid;
}

/// Exact intersection of the ray through continuous pixel (u, v) with face f.
SurfaceHit intersect(const RenderScene& scene, const std::vector<Vec3>& p_in_cam,
                     const Camera& camera, int face, double u, double v) {
  SurfaceHit hit;
  const auto& k = camera.intrinsics;
  const auto& tri = scene.faces[static_cast<std::size_t>(face)];
  const Vec3& a = p_in_cam[static_cast<std::size_t>(tri[0])];
  const Vec3& b = p_in_cam[static_cast<std::size_t>(tri[1])];
  const Vec3& c = p_in_cam[static_cast<std::size_t>(tri[2])];
  const Vec3 d((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
  const Vec3 n = (b - a).cross(c - a);
  const double denom = n.dot(d);
  const double t = n.dot(a) / denom;
  if (!(t > 0) || !std::isfinite(t)) return hit;  // grazing ray along the plane: treat as a miss
  const Vec3 q = t * d;
  hit.face = face;
  hit.depth = t;  // d.z() == 1
  hit.p_in_world = camera.cam_from_world.R.transpose() * (q - camera.cam_from_world.t);
  hit.back_side = denom > 0;  // the camera (origin) is on the side opposite to n
  // Barycentrics by sub-triangle areas (q is on the plane; samples on edges may be a hair outside).
  double wa = std::max(0.0, n.dot((b - q).cross(c - q)));
  double wb = std::max(0.0, n.dot((c - q).cross(a - q)));
  double wc = std::max(0.0, n.dot((a - q).cross(b - q)));
  const double sum = wa + wb + wc;
  if (sum > 0) {
    wa /= sum, wb /= sum, wc /= sum;
  } else {
    wa = wb = wc = 1.0 / 3.0;
  }
  const Vec3 face_normal = camera.cam_from_world.R.transpose() * n.normalized();
  if (scene.flat_normals) {
    hit.outward_normal = face_normal;
    return hit;
  }
  const Vec3 n_interp = wa * scene.normals[static_cast<std::size_t>(tri[0])] +
                        wb * scene.normals[static_cast<std::size_t>(tri[1])] +
                        wc * scene.normals[static_cast<std::size_t>(tri[2])];
  const double len = n_interp.norm();
  hit.outward_normal = len > 1e-12 ? Vec3(n_interp / len) : face_normal;
  return hit;
}

}  // namespace

Vec3 interpolated_normal(const RenderScene& scene, int face, const Vec3& p_in_world) {
  const auto& tri = scene.faces[static_cast<std::size_t>(face)];
  const Vec3& a = scene.positions[static_cast<std::size_t>(tri[0])];
  const Vec3& b = scene.positions[static_cast<std::size_t>(tri[1])];
  const Vec3& c = scene.positions[static_cast<std::size_t>(tri[2])];
  const Vec3 n = (b - a).cross(c - a);
  if (scene.flat_normals) return n.normalized();
  const double wa = std::max(0.0, n.dot((b - p_in_world).cross(c - p_in_world)));
  const double wb = std::max(0.0, n.dot((c - p_in_world).cross(a - p_in_world)));
  const double wc = std::max(0.0, n.dot((a - p_in_world).cross(b - p_in_world)));
  const Vec3 n_interp = wa * scene.normals[static_cast<std::size_t>(tri[0])] +
                        wb * scene.normals[static_cast<std::size_t>(tri[1])] +
                        wc * scene.normals[static_cast<std::size_t>(tri[2])];
  const double len = n_interp.norm();
  return len > 1e-12 ? Vec3(n_interp / len) : Vec3(n.normalized());
}

Vec3 surface_color(const RenderScene& scene, int face, const Vec3& p_in_world,
                   const Vec3& outward_normal) {
  const Material& m =
      scene.materials[static_cast<std::size_t>(scene.face_object[static_cast<std::size_t>(face)])];
  return scene.shading.shade(m.albedo(p_in_world), outward_normal);
}

ViewRender render_view(const RenderScene& scene, const Camera& camera, int supersample, int threads,
                       ColorPass color) {
  const auto& k = camera.intrinsics;
  MVGSR_CHECK(supersample >= 1, "supersample must be positive");
  std::vector<Vec3> p_in_cam(scene.positions.size());
  for (std::size_t i = 0; i < p_in_cam.size(); ++i)
    p_in_cam[i] = camera.cam_from_world * scene.positions[i];

  const SampleGrid centres = rasterize(p_in_cam, scene.faces, k, 1, threads);
  const bool with_color = color == ColorPass::kRender;
  SampleGrid fine_storage;
  if (with_color && supersample > 1)
    fine_storage = rasterize(p_in_cam, scene.faces, k, supersample, threads);
  const SampleGrid& fine = supersample > 1 ? fine_storage : centres;

  ViewRender out;
  if (with_color) out.rgb = ImageF(k.width, k.height, 3);
  out.depth = ImageF(k.width, k.height, 1);
  out.normal = ImageF(k.width, k.height, 3);
  out.object_mask = ImageU8(k.width, k.height, 1);
  const int s = supersample;
  const Vec3 background = Vec3::Constant(scene.background);
  parallel_for(k.height, threads, [&](std::int64_t row) {
    const int y = static_cast<int>(row);
    for (int x = 0; x < k.width; ++x) {
      const int f = centres.face[static_cast<std::size_t>(y) * k.width + x];
      if (f >= 0) {
        const SurfaceHit hit = intersect(scene, p_in_cam, camera, f, x + 0.5, y + 0.5);
        if (hit.face >= 0) {
          const Vec3 n = hit.back_side ? Vec3(-hit.outward_normal) : hit.outward_normal;
          out.depth.at(x, y) = static_cast<float>(hit.depth);
          for (int c = 0; c < 3; ++c) out.normal.at(x, y, c) = static_cast<float>(n[c]);
          if (scene.face_object[static_cast<std::size_t>(f)] != scene.ground_object)
            out.object_mask.at(x, y) = 255;
        }
      }
      if (!with_color) continue;
      Vec3 sum = Vec3::Zero();
      for (int j = 0; j < s; ++j) {
        for (int i = 0; i < s; ++i) {
          const int sx = x * s + i, sy = y * s + j;
          const int sf = fine.face[static_cast<std::size_t>(sy) * fine.width + sx];
          const SurfaceHit hit =
              sf >= 0 ? intersect(scene, p_in_cam, camera, sf, (sx + 0.5) / s, (sy + 0.5) / s)
                      : SurfaceHit{};
          sum += hit.face >= 0 ? surface_color(scene, hit.face, hit.p_in_world, hit.outward_normal)
                               : background;
        }
      }
      const Vec3 rgb = sum / (s * s);
      for (int c = 0; c < 3; ++c) out.rgb.at(x, y, c) = static_cast<float>(rgb[c]);
    }
  });
  return out;
}

}  // namespace mvgsr::synth_detail

namespace mvgsr {

Result<MeshDepthMaps> render_mesh_depth(const TriangleMesh& mesh, const Camera& camera,
                                        int threads) {
  MVGSR_TRY_VOID_CTX(camera.intrinsics.validate(), "rendering mesh depth");
  if (!mesh.normals.empty() && mesh.normals.size() != mesh.vertices.size())
    return fail(ErrorCode::kInvalidArgument,
                "rendering mesh depth: " + std::to_string(mesh.normals.size()) + " normals for " +
                    std::to_string(mesh.vertices.size()) + " vertices");
  const auto nv = static_cast<int>(mesh.vertices.size());
  for (const auto& f : mesh.faces)
    if (f.minCoeff() < 0 || f.maxCoeff() >= nv)
      return fail(ErrorCode::kInvalidArgument, "rendering mesh depth: face index out of range");
  synth_detail::RenderScene scene;
  scene.faces = mesh.faces;
  scene.face_object.assign(mesh.faces.size(), 0);
  scene.ground_object = -1;
  scene.flat_normals = mesh.normals.empty();
  scene.positions.reserve(mesh.vertices.size());
  for (const auto& p : mesh.vertices) scene.positions.push_back(p.cast<double>());
  for (const auto& n : mesh.normals) scene.normals.push_back(n.cast<double>().normalized());
  auto view = synth_detail::render_view(scene, camera, 1, threads, synth_detail::ColorPass::kSkip);
  return MeshDepthMaps{std::move(view.depth), std::move(view.normal)};
}

}  // namespace mvgsr
