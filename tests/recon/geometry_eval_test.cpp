// Chamfer / F1 against an independent implementation: scipy's cKDTree under /usr/bin/python3.
#include "mvgsr/recon/geometry_eval.h"

#include <doctest/doctest.h>

#include <cmath>
#include <fstream>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/random.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/io/npz.h"
#include "test_util.h"

using namespace mvgsr;
using namespace mvgsr::recon;

namespace {

bool have_scipy() {
  return test::run_command("/usr/bin/python3 -c 'import scipy.spatial' >/dev/null 2>&1") == 0;
}

void write_cloud(const fs::path& p, const std::vector<Eigen::Vector3f>& pts) {
  std::vector<float> flat;
  for (const auto& q : pts) flat.insert(flat.end(), {q.x(), q.y(), q.z()});
  const std::vector<std::size_t> shape = {pts.size(), 3};
  REQUIRE(write_file_atomic(p, encode_npy_f32(flat, shape)));
}

/// scipy reference: prints accuracy completeness precision recall (clamp rule) for τ and max_d.
std::vector<double> scipy_metrics(const test::ScratchDir& dir,
                                  const std::vector<Eigen::Vector3f>& a,
                                  const std::vector<Eigen::Vector3f>& b, double tau, double max_d,
                                  bool exclude) {
  write_cloud(dir / "a.npy", a);
  write_cloud(dir / "b.npy", b);
  std::ofstream(dir / "ref.py")
      << "import numpy as np, sys\n"
         "from scipy.spatial import cKDTree\n"
         "a = np.load(sys.argv[1]).astype(np.float64); b = "
         "np.load(sys.argv[2]).astype(np.float64)\n"
         "tau = float(sys.argv[3]); md = float(sys.argv[4]); ex = sys.argv[5] == '1'\n"
         "d2s = cKDTree(b).query(a)[0]; s2d = cKDTree(a).query(b)[0]\n"
         "def m(d): return d[d <= md].mean() if ex else np.minimum(d, md).mean()\n"
         "print(m(d2s), m(s2d), (d2s < tau).mean(), (s2d < tau).mean())\n";
  const auto out = dir / "out.txt";
  const std::string cmd = "/usr/bin/python3 " + (dir / "ref.py").string() + " " +
                          (dir / "a.npy").string() + " " + (dir / "b.npy").string() + " " +
                          std::to_string(tau) + " " + std::to_string(max_d) + " " +
                          (exclude ? "1" : "0") + " > " + out.string();
  REQUIRE(test::run_command(cmd) == 0);
  std::ifstream in(out);
  std::vector<double> v(4);
  for (auto& x : v) in >> x;
  return v;
}

std::vector<Eigen::Vector3f> random_cloud(std::size_t n, std::uint64_t seed, double extent) {
  Rng rng(seed);
  std::vector<Eigen::Vector3f> pts(n);
  for (auto& p : pts)
    p = Eigen::Vector3f(rng.uniform(-extent, extent), rng.uniform(-extent, extent),
                        rng.uniform(-extent, extent));
  return pts;
}

}  // namespace

TEST_CASE("recon/geometry-eval: Chamfer and F1 match scipy cKDTree on random clouds") {
  if (!have_scipy()) {
    MESSAGE("scipy not available under /usr/bin/python3; skipped");
    return;
  }
  test::ScratchDir dir("geo_rand");
  const auto a = random_cloud(3000, 1, 1.0);
  const auto b = random_cloud(2000, 2, 1.2);
  for (const bool exclude : {false, true}) {
    GeometryEvalOptions o{.max_distance = 0.08,
                          .far_points = exclude ? FarPoints::kExclude : FarPoints::kClamp,
                          .f1_threshold = 0.05};
    const auto r = evaluate_point_clouds(a, b, o).value();
    const auto ref = scipy_metrics(dir, a, b, 0.05, 0.08, exclude);
    CHECK(r.accuracy == doctest::Approx(ref[0]).epsilon(1e-6));
    CHECK(r.completeness == doctest::Approx(ref[1]).epsilon(1e-6));
    CHECK(r.precision == doctest::Approx(ref[2]).epsilon(1e-12));
    CHECK(r.recall == doctest::Approx(ref[3]).epsilon(1e-12));
    CHECK(r.f1 == doctest::Approx(2 * ref[2] * ref[3] / (ref[2] + ref[3])).epsilon(1e-12));
  }
}

TEST_CASE(
    "recon/geometry-eval: mesh-sampled clouds match scipy and a shifted mesh scores its shift") {
  if (!have_scipy()) return;
  const auto mesh_path = test::source_dir() / "data" / "sample" / "gt" / "mesh.ply";
  const TriangleMesh gt = read_mesh_ply(mesh_path).value();
  TriangleMesh shifted = gt;
  for (auto& v : shifted.vertices) v += Eigen::Vector3f(0, 0, 0.01f);  // 1 cm up in a ~2 m scene
  test::ScratchDir dir("geo_mesh");
  const double spacing = 0.01;
  const auto a = sample_surface(shifted, spacing, 1);
  const auto b = sample_surface(gt, spacing, 2);
  GeometryEvalOptions o{.max_distance = 0.05, .f1_threshold = 0.005};
  const auto r = evaluate_point_clouds(a, b, o).value();
  const auto ref = scipy_metrics(dir, a, b, 0.005, 0.05, false);
  CHECK(r.accuracy == doctest::Approx(ref[0]).epsilon(1e-6));
  CHECK(r.completeness == doctest::Approx(ref[1]).epsilon(1e-6));
  CHECK(r.precision == doctest::Approx(ref[2]).epsilon(1e-12));
  // The ground plane dominates the area and moved exactly 0.01 up; random sampling adds its own
  // nearest-neighbour spacing (~0.5 × spacing for two independent samplings) in quadrature.
  CHECK(r.chamfer < 0.013);
  CHECK(r.chamfer > 0.004);
  // Identical surfaces sampled with different seeds: Chamfer of the order of the sampling spacing.
  const auto self = evaluate_meshes(gt, gt, spacing, o).value();
  MESSAGE("self Chamfer at spacing " << spacing << ": " << self.chamfer
                                     << ", shifted by 0.01: " << r.chamfer);
  CHECK(self.chamfer < 0.7 * spacing);
  CHECK(self.f1 > 0.3);
}

TEST_CASE("recon/geometry-eval: crop, k nearest neighbours and bad input") {
  const std::vector<Eigen::Vector3f> a = {{0, 0, 0}, {1, 0, 0}, {5, 5, 5}};
  const std::vector<Eigen::Vector3f> b = {{0, 0, 0.1f}, {1, 0, 0.2f}};
  GeometryEvalOptions o{
      .crop = Eigen::AlignedBox3f(Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(2, 2, 2)),
      .f1_threshold = 0.15};
  const auto r = evaluate_point_clouds(a, b, o).value();
  CHECK(r.prediction_points == 2);
  CHECK(r.accuracy == doctest::Approx(0.15).epsilon(1e-6));
  CHECK(r.precision == doctest::Approx(0.5));
  const NearestNeighbors nn(b);
  const auto k2 = nn.knn_distances(a, 2, 1);
  CHECK(k2[0] == doctest::Approx(0.1).epsilon(1e-6));
  CHECK(k2[1] == doctest::Approx(std::sqrt(1.0 + 0.04)).epsilon(1e-6));
  CHECK_FALSE(evaluate_point_clouds({}, b, o));
  CHECK_FALSE(evaluate_point_clouds(a, b, {.f1_threshold = 0}));
  // Meshes: a spacing that would need more samples than memory holds, and a mesh without faces,
  // are refused before anything is allocated.
  TriangleMesh tri;
  tri.vertices = {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(0, 1, 0)};
  tri.faces = {Eigen::Vector3i(0, 1, 2)};
  const auto tiny = evaluate_meshes(tri, tri, 1e-12, {});
  REQUIRE_FALSE(tiny);
  CHECK(tiny.error().what().find("spacing") != std::string::npos);
  CHECK(evaluate_meshes(tri, tri, 0.05, {}));
  TriangleMesh no_faces;
  no_faces.vertices = tri.vertices;
  const auto empty = evaluate_meshes(no_faces, tri, 0.05, {});
  REQUIRE_FALSE(empty);
  CHECK(empty.error().what().find("predicted mesh has no faces") != std::string::npos);
  // A NaN vertex that a face uses: its area is NaN, which passed the sample-count guard.
  TriangleMesh nan_mesh = tri;
  nan_mesh.vertices[1].x() = std::nanf("");
  const auto nan = evaluate_meshes(nan_mesh, tri, 0.05, {});
  REQUIRE_FALSE(nan);
  CHECK(nan.error().what().find("predicted mesh has a face with a non-finite vertex") !=
        std::string::npos);
}
