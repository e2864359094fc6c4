// TSDF fusion and marching cubes on scenes with exact depth: analytic spheres (ray-sphere
// intersection per pixel), a box rendered by libs/synth, and Open3D's ScalableTSDFVolume as an
// independent reference when /usr/bin/python3 has open3d (Debian python3-open3d).
#include "mvgsr/recon/tsdf.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <numeric>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/random.h"
#include "mvgsr/io/npz.h"
#include "mvgsr/recon/geometry_eval.h"
#include "mvgsr/synth/synth.h"
#include "test_util.h"

using namespace mvgsr;
using namespace mvgsr::recon;

namespace {

struct Sphere {
  Vec3 centre;
  double radius;
};

/// Colour of a surface point: a smooth function of position, so fused colours can be checked.
Eigen::Vector3f colour_at(const Vec3& p) {
  return Eigen::Vector3f(static_cast<float>(0.5 + 0.4 * std::sin(3 * p.x())),
                         static_cast<float>(0.5 + 0.4 * std::cos(2 * p.y())),
                         static_cast<float>(0.5 + 0.4 * p.z()));
}

/// Cameras on a Fibonacci sphere of radius `distance` looking at the origin.
std::vector<Camera> cameras_around(int n, double distance, int w, int h, double focal) {
  std::vector<Camera> out;
  const double golden = M_PI * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - (i + 0.5) * 2.0 / n, r = std::sqrt(1 - z * z);
    const Vec3 eye = distance * Vec3(r * std::cos(golden * i), r * std::sin(golden * i), z);
    const Vec3 up = std::abs(z) > 0.9 ? Vec3::UnitX() : Vec3::UnitZ();
    out.push_back({{w, h, focal, focal, w / 2.0, h / 2.0}, look_at(eye, Vec3::Zero(), up)});
  }
  return out;
}

/// Exact depth (camera z) and colour of the nearest sphere hit at every pixel centre.
void render_spheres(const Camera& cam, std::span<const Sphere> spheres, ImageF& depth,
                    ImageF& rgb) {
  const auto& K = cam.intrinsics;
  depth = ImageF(K.width, K.height, 1);
  rgb = ImageF(K.width, K.height, 3);
  const Vec3 c = cam.center_in_world();
  for (int y = 0; y < K.height; ++y)
    for (int x = 0; x < K.width; ++x) {
      const Vec3 d = cam.ray_in_world(x + 0.5, y + 0.5);  // camera z = 1 per unit of s
      double best = std::numeric_limits<double>::infinity();
      for (const auto& s : spheres) {
        const Vec3 oc = c - s.centre;
        const double a = d.squaredNorm(), b = oc.dot(d), q = oc.squaredNorm() - s.radius * s.radius;
        const double disc = b * b - a * q;
        if (disc < 0) continue;
        const double t = (-b - std::sqrt(disc)) / a;
        if (t > 0) best = std::min(best, t);
      }
      if (!std::isfinite(best)) continue;
      depth.at(x, y) = static_cast<float>(best);
      const Eigen::Vector3f col = colour_at(c + best * d);
      for (int ch = 0; ch < 3; ++ch) rgb.at(x, y, ch) = col[ch];
    }
}

struct Fused {
  TsdfVolume volume;
  std::vector<Camera> cameras;
  std::vector<ImageF> depths, rgbs;
};

Fused fuse_spheres(std::span<const Sphere> spheres, const TsdfOptions& o, int views, int w, int h,
                   double distance = 2.0) {
  Fused f{TsdfVolume::create(o).value(), cameras_around(views, distance, w, h, 1.0 * w), {}, {}};
  for (const auto& cam : f.cameras) {
    ImageF depth, rgb;
    render_spheres(cam, spheres, depth, rgb);
    const auto st = f.volume.integrate(cam, depth, rgb);
    REQUIRE(st);
    f.depths.push_back(std::move(depth));
    f.rgbs.push_back(std::move(rgb));
  }
  return f;
}

std::vector<Eigen::Vector3f> sphere_points(const Sphere& s, std::size_t n, std::uint64_t seed) {
  Rng rng(seed);
  std::vector<Eigen::Vector3f> out(n);
  for (auto& p : out) {
    Vec3 d(rng.normal(), rng.normal(), rng.normal());
    p = (s.centre + s.radius * d.normalized()).cast<float>();
  }
  return out;
}

/// Undirected edges used by exactly one face, and pairs of faces that traverse an edge in the same
/// direction (inconsistent winding).
std::pair<std::size_t, std::size_t> boundary_and_flipped_edges(const TriangleMesh& m) {
  std::map<std::pair<int, int>, std::pair<int, int>> edges;  // (lo, hi) -> (forward, backward)
  for (const auto& f : m.faces)
    for (int k = 0; k < 3; ++k) {
      const int a = f[k], b = f[(k + 1) % 3];
      auto& e = edges[{std::min(a, b), std::max(a, b)}];
      (a < b ? e.first : e.second)++;
    }
  std::size_t boundary = 0, flipped = 0;
  for (const auto& [k, e] : edges) {
    if (e.first + e.second == 1) ++boundary;
    if (e.first > 1 || e.second > 1) ++flipped;
  }
  return {boundary, flipped};
}

}  // namespace

TEST_CASE("recon/tsdf: an analytic sphere fuses to a closed mesh on the surface") {
  const Sphere sphere{Vec3::Zero(), 0.5};
  const double voxel = 0.01;
  const TsdfOptions o{.voxel_size = voxel, .threads = 2};
  auto f = fuse_spheres(std::span(&sphere, 1), o, 20, 320, 240);
  const TriangleMesh mesh = f.volume.extract_mesh({.threads = 2});
  REQUIRE(mesh.faces.size() > 1000);
  REQUIRE(mesh.colors.size() == mesh.vertices.size());
  REQUIRE(mesh.normals.size() == mesh.vertices.size());

  // Every vertex on the sphere.
  double max_err = 0, mean_err = 0, max_colour_err = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Vec3 v = mesh.vertices[i].cast<double>();
    const double e = std::abs(v.norm() - sphere.radius);
    max_err = std::max(max_err, e);
    mean_err += e / static_cast<double>(mesh.vertices.size());
    max_colour_err = std::max(
        max_colour_err, static_cast<double>((mesh.colors[i] - colour_at(v)).cwiseAbs().maxCoeff()));
  }
  MESSAGE("sphere r=0.5, voxel " << voxel << ": " << mesh.vertices.size() << " vertices, "
                                 << mesh.faces.size() << " faces, " << f.volume.block_count()
                                 << " blocks (" << f.volume.memory_bytes() / 1024
                                 << " KiB); vertex "
                                 << "error mean " << mean_err / voxel << " max " << max_err / voxel
                                 << " voxels; colour error max " << max_colour_err);
  // Nearest-pixel sampling (Open3D's) costs accuracy at grazing views: 0.47 voxels at most here.
  CHECK(max_err < 0.55 * voxel);
  CHECK(mean_err < 0.1 * voxel);
  CHECK(max_colour_err < 0.05);

  // Closed and consistently wound: a genus-0 surface (V − E + F = 2), normals outward.
  const auto [boundary, flipped] = boundary_and_flipped_edges(mesh);
  CHECK(boundary == 0);
  CHECK(flipped == 0);
  CHECK(count_components(mesh) == 1);
  const std::size_t edges = 3 * mesh.faces.size() / 2;
  CHECK(static_cast<long>(mesh.vertices.size()) - static_cast<long>(edges) +
            static_cast<long>(mesh.faces.size()) ==
        2);
  std::size_t outward = 0;
  for (const auto& face : mesh.faces) {
    const Eigen::Vector3f a = mesh.vertices[static_cast<std::size_t>(face[0])];
    const Eigen::Vector3f n = (mesh.vertices[static_cast<std::size_t>(face[1])] - a)
                                  .cross(mesh.vertices[static_cast<std::size_t>(face[2])] - a);
    if (n.dot(a) > 0) ++outward;
  }
  CHECK(outward == mesh.faces.size());
  // Normals from the faces around each vertex: marching-cubes slivers make a few of them coarse.
  double mean_dot = 0, min_dot = 1;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const double d = mesh.normals[i].dot(mesh.vertices[i].normalized());
    mean_dot += d / static_cast<double>(mesh.vertices.size());
    min_dot = std::min(min_dot, d);
  }
  CHECK(mean_dot > 0.995);
  CHECK(min_dot > 0.7);

  // Chamfer against the analytic surface (dominated by the sampling at 0.004: the mean vertex
  // error above is the sharper measure).
  const auto gt = sphere_points(sphere, 200000, 7);
  const auto pred = sample_surface(mesh, 0.004, 3);
  const auto r = evaluate_point_clouds(pred, gt, {.f1_threshold = voxel / 2}).value();
  MESSAGE("Chamfer vs analytic sphere: " << r.chamfer << " (accuracy " << r.accuracy
                                         << ", completeness " << r.completeness << "), F1@"
                                         << voxel / 2 << " " << r.f1);
  CHECK(r.chamfer < 0.5 * voxel);
  CHECK(r.f1 > 0.95);

  // Voxels deep inside (beyond the truncation) are never touched.
  CHECK(f.volume.voxel(Eigen::Vector3i(0, 0, 0)).second == 0);
  // Voxel 49 on the x axis has its centre 0.005 inside the surface, voxel 50 0.005 outside.
  const auto [tsdf_in, weight_in] = f.volume.voxel(Eigen::Vector3i(49, 0, 0));
  const auto [tsdf_out, weight_out] = f.volume.voxel(Eigen::Vector3i(50, 0, 0));
  CHECK(weight_in > 0);
  CHECK(weight_out > 0);
  CHECK(tsdf_in < 0);
  CHECK(tsdf_out > 0);
  CHECK(tsdf_out < 0.5f);
  CHECK(tsdf_in > -0.5f);
}

TEST_CASE("recon/tsdf: the result does not depend on the thread count") {
  const Sphere sphere{Vec3(0.05, -0.02, 0.01), 0.4};
  const auto a = fuse_spheres(std::span(&sphere, 1), {.voxel_size = 0.02, .threads = 1}, 8, 96, 72);
  const auto b = fuse_spheres(std::span(&sphere, 1), {.voxel_size = 0.02, .threads = 2}, 8, 96, 72);
  const auto ma = a.volume.extract_mesh({.threads = 1});
  const auto mb = b.volume.extract_mesh({.threads = 2});
  CHECK(a.volume.block_count() == b.volume.block_count());
  CHECK(ma.vertices == mb.vertices);
  CHECK(ma.faces == mb.faces);
  CHECK(ma.colors == mb.colors);
}

TEST_CASE("recon/tsdf: keep_largest_components keeps the bigger of two spheres") {
  const std::array<Sphere, 2> spheres = {Sphere{Vec3(-0.45, 0, 0), 0.3},
                                         Sphere{Vec3(0.5, 0.05, 0), 0.15}};
  const double voxel = 0.02;
  auto f = fuse_spheres(spheres, {.voxel_size = voxel, .threads = 2}, 16, 128, 96);
  const auto mesh = f.volume.extract_mesh({.threads = 2});
  // Besides the two spheres, projective TSDF leaves a few one-voxel blobs next to silhouettes
  // (voxels seen just behind the small sphere's rim by grazing rays); they are what
  // keep_largest_components is for.
  const std::size_t components = count_components(mesh);
  MESSAGE("two spheres: " << components << " components, " << mesh.faces.size() << " faces");
  CHECK(components >= 2);
  CHECK(components <= 6);
  const auto one = keep_largest_components(mesh, 1);
  const auto two = keep_largest_components(mesh, 2);
  const auto all = keep_largest_components(mesh, 0);
  CHECK(count_components(one) == 1);
  CHECK(count_components(two) == 2);
  CHECK(two.faces.size() > mesh.faces.size() * 99 / 100);
  CHECK(all.vertices.size() == mesh.vertices.size());
  CHECK(all.faces == mesh.faces);
  std::size_t on_small = 0;
  for (const auto& v : two.vertices)
    on_small += std::abs((v.cast<double>() - spheres[1].centre).norm() - spheres[1].radius) < voxel;
  CHECK(on_small > 100);
  REQUIRE_FALSE(one.vertices.empty());
  CHECK(one.colors.size() == one.vertices.size());
  CHECK(one.normals.size() == one.vertices.size());
  for (const auto& v : one.vertices)
    CHECK(std::abs((v.cast<double>() - spheres[0].centre).norm() - spheres[0].radius) < voxel);
  // Faces still index the right (copied) vertices.
  for (const auto& face : one.faces)
    for (int k = 0; k < 3; ++k) REQUIRE(face[k] < static_cast<int>(one.vertices.size()));
  const auto [boundary, flipped] = boundary_and_flipped_edges(one);
  CHECK(boundary == 0);
  CHECK(flipped == 0);
}

TEST_CASE("recon/tsdf: components on a hand-made mesh: ties, unreferenced vertices") {
  TriangleMesh m;
  // Vertex 0 is unused; triangles {1,2,3}, {4,5,6}+{4,6,7} (two faces), {8,9,10}.
  for (int i = 0; i < 11; ++i) m.vertices.emplace_back(static_cast<float>(i), 0.f, 0.f);
  m.colors.assign(m.vertices.size(), Eigen::Vector3f::Ones());
  m.faces = {{1, 2, 3}, {4, 5, 6}, {8, 9, 10}, {4, 6, 7}};
  CHECK(count_components(m) == 3);
  const auto one = keep_largest_components(m, 1);
  REQUIRE(one.faces.size() == 2);
  CHECK(one.vertices.size() == 4);
  CHECK(one.vertices[0].x() == 4.f);
  CHECK(one.faces[0] == Eigen::Vector3i(0, 1, 2));
  CHECK(one.faces[1] == Eigen::Vector3i(0, 2, 3));
  // A tie between {1,2,3} and {8,9,10}: the one whose face comes first wins.
  const auto two = keep_largest_components(m, 2);
  REQUIRE(two.faces.size() == 3);
  CHECK(two.vertices[0].x() == 1.f);
  CHECK(remove_unreferenced_vertices(m).vertices.size() == 10);
  CHECK(keep_largest_components(TriangleMesh{}, 1).faces.empty());
}

TEST_CASE("recon/tsdf: a box rendered by libs/synth has flat faces within half a voxel") {
  // An axis-aligned box, half sizes (0.4, 0.3, 0.2), rotated so no face is grid-aligned.
  TriangleMesh box;
  const Eigen::Vector3f half(0.4f, 0.3f, 0.2f);
  const Eigen::Matrix3f rot =
      Eigen::AngleAxisf(0.4f, Eigen::Vector3f(1, 2, 3).normalized()).toRotationMatrix();
  for (int c = 0; c < 8; ++c)
    box.vertices.push_back(rot * Eigen::Vector3f((c & 1 ? 1 : -1) * half.x(),
                                                 (c & 2 ? 1 : -1) * half.y(),
                                                 (c & 4 ? 1 : -1) * half.z()));
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    box.faces.emplace_back(q[0], q[1], q[2]);
    box.faces.emplace_back(q[0], q[2], q[3]);
  }
  const double voxel = 0.01;
  auto volume = TsdfVolume::create({.voxel_size = voxel, .colors = false, .threads = 2}).value();
  for (const auto& cam : cameras_around(20, 2.0, 256, 192, 256)) {
    const auto maps = render_mesh_depth(box, cam, 2).value();
    REQUIRE(volume.integrate(cam, maps.depth, ImageF{}));
  }
  const auto mesh = volume.extract_mesh({.normals = false, .threads = 2});
  REQUIRE(mesh.faces.size() > 500);
  CHECK(mesh.colors.empty());
  CHECK(mesh.normals.empty());
  // Distance to the box surface in its own frame. Near edges and corners a projective TSDF bulges:
  // rays grazing an edge see voxels just outside the hidden face as up to sdf_trunc behind the
  // visible one, so vertices within the truncation band (plus a voxel) of a second face are left
  // out of the tight bound.
  std::vector<double> flat_err;
  double max_any = 0;
  for (const auto& v : mesh.vertices) {
    const Eigen::Vector3f p = rot.transpose() * v;
    const Eigen::Vector3f q = p.cwiseAbs() - half;
    const double outside = q.cwiseMax(0.f).norm();
    const double inside = std::min(q.maxCoeff(), 0.f);
    const double dist = std::abs(outside + inside);
    max_any = std::max(max_any, dist);
    int near_faces = 0;
    for (int k = 0; k < 3; ++k) near_faces += std::abs(q[k]) < 5 * voxel;
    if (near_faces == 1) flat_err.push_back(dist);
  }
  REQUIRE(flat_err.size() > mesh.vertices.size() / 2);
  const double flat_max = *std::max_element(flat_err.begin(), flat_err.end());
  MESSAGE("box: " << mesh.vertices.size() << " vertices; flat-face error max " << flat_max / voxel
                  << " voxels, anywhere max " << max_any / voxel << " voxels");
  CHECK(flat_max < 0.5 * voxel);
  CHECK(max_any < 4 * voxel);
  // The same bulge leaves a few one-voxel blobs at the corners.
  const auto kept = keep_largest_components(mesh, 1);
  CHECK(kept.faces.size() > mesh.faces.size() * 99 / 100);
  const auto [boundary, flipped] = boundary_and_flipped_edges(kept);
  CHECK(boundary == 0);
  CHECK(flipped == 0);
}

TEST_CASE("recon/tsdf: alpha, masks, depth_trunc and bad input") {
  const Sphere sphere{Vec3::Zero(), 0.5};
  const auto cams = cameras_around(1, 2.0, 64, 48, 64);
  ImageF depth, rgb;
  render_spheres(cams[0], std::span(&sphere, 1), depth, rgb);
  std::size_t hits = 0;
  for (float d : depth.data()) hits += d > 0;
  auto volume = TsdfVolume::create({.voxel_size = 0.02}).value();

  const ImageF low_alpha(64, 48, 1, 0.49f);
  auto st = volume.integrate(cams[0], depth, rgb, &low_alpha);
  REQUIRE(st);
  CHECK(st->valid_pixels == 0);
  CHECK(volume.block_count() == 0);
  ImageU8 mask(64, 48, 1, 0);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 32; ++x) mask.at(x, y) = 255;
  const ImageF alpha(64, 48, 1, 0.5f);
  st = volume.integrate(cams[0], depth, rgb, &alpha, &mask);
  REQUIRE(st);
  CHECK(st->valid_pixels > 0);
  CHECK(st->valid_pixels < hits);
  CHECK(st->new_blocks == volume.block_count());
  CHECK(st->touched_blocks == volume.block_count());

  auto near_only = TsdfVolume::create({.voxel_size = 0.02, .depth_trunc = 1.0}).value();
  st = near_only.integrate(cams[0], depth, rgb);
  REQUIRE(st);
  CHECK(st->valid_pixels == 0);

  const ImageF wrong(32, 48, 1);
  CHECK_FALSE(volume.integrate(cams[0], wrong, rgb));
  CHECK_FALSE(volume.integrate(cams[0], depth, ImageF(64, 48, 1)));
  CHECK_FALSE(volume.integrate(cams[0], depth, rgb, &wrong));
  const ImageU8 small_mask(64, 47, 1);
  CHECK_FALSE(volume.integrate(cams[0], depth, rgb, nullptr, &small_mask));
  // A failed call changes nothing.
  const std::size_t blocks = volume.block_count();
  CHECK_FALSE(volume.integrate(Camera{}, depth, rgb));
  CHECK(volume.block_count() == blocks);
  CHECK_FALSE(TsdfVolume::create({.voxel_size = 0}));
  CHECK_FALSE(TsdfVolume::create({.voxel_size = 0.01, .sdf_trunc = -1}));
  CHECK_FALSE(TsdfVolume::create({.voxel_size = 0.01, .min_alpha = 2}));
  CHECK(TsdfOptions{.voxel_size = 0.01}.truncation() == doctest::Approx(0.04));
  CHECK(TsdfOptions{.voxel_size = 0.01, .sdf_trunc = 0.03}.truncation() == doctest::Approx(0.03));
}

namespace {
bool have_open3d() {
  return test::run_command("/usr/bin/python3 -c 'import open3d' >/dev/null 2>&1") == 0;
}
}  // namespace

TEST_CASE("recon/tsdf: matches Open3D's ScalableTSDFVolume on the same depth maps") {
  if (!have_open3d()) {
    MESSAGE("open3d not available under /usr/bin/python3 (Debian python3-open3d); skipped");
    return;
  }
  const std::array<Sphere, 2> spheres = {Sphere{Vec3(-0.1, 0, 0), 0.45},
                                         Sphere{Vec3(0.45, 0.1, 0.2), 0.2}};
  const double voxel = 0.01;
  const TsdfOptions o{.voxel_size = voxel, .threads = 2};
  auto f = fuse_spheres(spheres, o, 20, 160, 120);
  const auto mesh = f.volume.extract_mesh({.normals = false, .threads = 2});

  test::ScratchDir dir("tsdf_open3d");
  std::vector<double> intr, extr;
  for (std::size_t i = 0; i < f.cameras.size(); ++i) {
    REQUIRE(write_file_atomic(dir / ("depth_" + std::to_string(i) + ".npy"),
                              encode_npy_image(f.depths[i])));
    REQUIRE(write_file_atomic(dir / ("rgb_" + std::to_string(i) + ".npy"),
                              encode_npy_image(f.rgbs[i])));
    const auto& K = f.cameras[i].intrinsics;
    intr.insert(intr.end(), {K.fx, K.fy, K.cx, K.cy});
    Mat4 E = Mat4::Identity();
    E.topRows<3>() = f.cameras[i].cam_from_world.matrix();
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) extr.push_back(E(r, c));
  }
  const std::size_t n = f.cameras.size();
  REQUIRE(write_file_atomic(dir / "intrinsics.npy",
                            encode_npy(intr, std::vector<std::size_t>{n, 4}, NpyDtype::kFloat64)));
  REQUIRE(
      write_file_atomic(dir / "cam_from_world.npy",
                        encode_npy(extr, std::vector<std::size_t>{n, 4, 4}, NpyDtype::kFloat64)));
  const auto t0 = std::chrono::steady_clock::now();
  REQUIRE(test::run_command("/usr/bin/python3 " +
                            (test::source_dir() / "tests" / "recon" / "open3d_tsdf.py").string() +
                            " " + dir.path().string() + " " + std::to_string(n) + " " +
                            std::to_string(voxel) + " " + std::to_string(o.truncation()) + " " +
                            std::to_string(o.depth_trunc)) == 0);
  const double o3d_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const auto v = read_npy(dir / "o3d_vertices.npy").value();
  const auto fc = read_npy(dir / "o3d_faces.npy").value();
  TriangleMesh ref;
  for (std::size_t i = 0; i + 2 < v.data.size(); i += 3)
    ref.vertices.emplace_back(static_cast<float>(v.data[i]), static_cast<float>(v.data[i + 1]),
                              static_cast<float>(v.data[i + 2]));
  for (std::size_t i = 0; i + 2 < fc.data.size(); i += 3)
    ref.faces.emplace_back(static_cast<int>(fc.data[i]), static_cast<int>(fc.data[i + 1]),
                           static_cast<int>(fc.data[i + 2]));
  REQUIRE(ref.faces.size() > 1000);
  const auto r = evaluate_meshes(mesh, ref, 0.003, {.f1_threshold = voxel / 2}).value();
  const double count_ratio =
      static_cast<double>(mesh.vertices.size()) / static_cast<double>(ref.vertices.size());
  MESSAGE("vs Open3D "
          << "(python, " << o3d_s << " s): ours " << mesh.vertices.size() << " vertices / "
          << mesh.faces.size() << " faces, Open3D " << ref.vertices.size() << " / "
          << ref.faces.size() << "; Chamfer " << r.chamfer << " (" << r.chamfer / voxel
          << " voxels), F1@" << voxel / 4 << " " << r.f1);
  CHECK(r.chamfer < 0.5 * voxel);
  CHECK(r.f1 > 0.9);
  CHECK(count_ratio == doctest::Approx(1.0).epsilon(0.05));
  // Open3D's faces wind the same way (outward).
  std::size_t agree = 0;
  for (const auto& face : ref.faces) {
    const Eigen::Vector3f a = ref.vertices[static_cast<std::size_t>(face[0])];
    const Eigen::Vector3f nrm = (ref.vertices[static_cast<std::size_t>(face[1])] - a)
                                    .cross(ref.vertices[static_cast<std::size_t>(face[2])] - a);
    const Vec3 p = a.cast<double>();
    const auto err = [&](const Sphere& s) { return std::abs((p - s.centre).norm() - s.radius); };
    const Vec3 c = err(spheres[0]) < err(spheres[1]) ? spheres[0].centre : spheres[1].centre;
    if (nrm.cast<double>().dot(p - c) > 0) ++agree;
  }
  CHECK(agree > ref.faces.size() * 99 / 100);
}

TEST_CASE("recon/tsdf: benchmark, sphere r=0.5 from 49 views at 400x300" * doctest::skip()) {
  // Run by hand: mvgsr_test_recon --no-skip -tc='*benchmark*'
  const Sphere sphere{Vec3::Zero(), 0.5};
  const auto cams = cameras_around(49, 2.0, 400, 300, 400 * 1.1);
  std::vector<ImageF> depths(cams.size()), rgbs(cams.size());
  for (std::size_t i = 0; i < cams.size(); ++i)
    render_spheres(cams[i], std::span(&sphere, 1), depths[i], rgbs[i]);
  for (const double voxel : {0.004, 0.002}) {
    auto volume = TsdfVolume::create({.voxel_size = voxel}).value();
    const auto t0 = std::chrono::steady_clock::now();
    for (std::size_t i = 0; i < cams.size(); ++i)
      REQUIRE(volume.integrate(cams[i], depths[i], rgbs[i]));
    const auto t1 = std::chrono::steady_clock::now();
    const auto mesh = volume.extract_mesh();
    const auto t2 = std::chrono::steady_clock::now();
    const auto kept = keep_largest_components(mesh, 1);
    const auto t3 = std::chrono::steady_clock::now();
    const auto gt = sphere_points(sphere, 1000000, 5);
    const auto r =
        evaluate_point_clouds(sample_surface(kept, 0.002, 1), gt, {.f1_threshold = voxel / 2})
            .value();
    double mean_err = 0, max_err = 0;
    for (const auto& v : kept.vertices) {
      const double e = std::abs(v.cast<double>().norm() - sphere.radius);
      mean_err += e / static_cast<double>(kept.vertices.size());
      max_err = std::max(max_err, e);
    }
    const auto sec = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
    MESSAGE("voxel " << voxel << ": integrate 49 views " << sec(t0, t1) << " s, extract "
                     << sec(t1, t2) << " s, components " << sec(t2, t3) << " s; "
                     << volume.block_count() << " blocks, " << volume.memory_bytes() / 1e6
                     << " MB; mesh " << kept.vertices.size() << " vertices, " << kept.faces.size()
                     << " faces; vertex error mean " << mean_err / voxel << " max "
                     << max_err / voxel << " voxels; Chamfer vs analytic " << r.chamfer << " ("
                     << r.chamfer / voxel << " voxels, limited by the sampling)");
  }
}
