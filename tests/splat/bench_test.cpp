// The benchmark driver behind `mvgsr-bench raster`, on a tiny configuration.
#include "mvgsr/splat/bench.h"

#include <doctest/doctest.h>

#include <cmath>

#include "splat/scenes.h"

using namespace mvgsr;
using namespace mvgsr::splat;

TEST_CASE("splat/bench: runs every configuration and formats a table") {
  TriangleMesh mesh;  // a 2×2 square at z = 0 seen from above
  mesh.vertices = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}};
  mesh.faces = {{0, 1, 2}, {0, 2, 3}};
  Camera cam;
  cam.intrinsics = {64, 48, 60, 60, 32, 24};
  cam.cam_from_world = look_at(Vec3(0.2, -0.3, 2.5), Vec3(0, 0, 0), Vec3(0, 1, 0));
  RasterBenchOptions o;
  o.gaussian_counts = {500, 1500};
  o.widths = {32, 64};
  o.threads = {1, 2};
  o.repeats = 1;
  o.warmup = 0;
  const auto rows = run_raster_bench(mesh, cam, o).value();
  REQUIRE(rows.size() == 8);
  for (const auto& r : rows) {
    CHECK(r.height == r.width * 3 / 4);
    CHECK(r.visible > 0);
    CHECK(r.evaluations > 0);
    CHECK(r.traversed >= r.evaluations);
    CHECK(r.forward_ms > 0);
    CHECK(r.backward_ms > 0);
    CHECK(r.forward_rate() > 0);
  }
  // Same scene, different thread counts: the same work.
  CHECK(rows[0].evaluations == rows[1].evaluations);
  const std::string table = format_raster_bench(rows, o, nullptr);
  CHECK(table.find("| 1500 | 64×48 | all | 2 |") != std::string::npos);
  KernelReference k;
  k.forward_rate = 4;
  k.forward_backward_rate = 1;
  CHECK(format_raster_bench(rows, o, &k).find("measured kernel") != std::string::npos);
  o.repeats = 0;
  CHECK(!run_raster_bench(mesh, cam, o));
}

TEST_CASE("splat/bench: the blend micro-kernel reference walks every pair until it stops") {
  KernelReferenceOptions o;
  o.threads = 2;
  o.entries = 64;
  o.tiles = 2;
  o.repeats = 2;
  const KernelReference k = run_kernel_reference(o).value();
  // At most every pixel walks every entry; with opacities ≤ 0.25 most pixels never stop early.
  const std::uint64_t all = 2ull * 2 * 2 * 256 * 64;
  CHECK(k.walked <= all);
  CHECK(k.walked > all / 2);
  CHECK(k.forward_rate > 0);
  CHECK(k.forward_backward_rate > 0);
  CHECK(k.forward_backward_rate < k.forward_rate);
  CHECK(std::isfinite(k.checksum));
  o.entries = 4;
  CHECK(!run_kernel_reference(o));
}
