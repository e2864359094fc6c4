#include "mvgsr/synth/synth.h"

#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>
#include <tuple>

using namespace mvgsr;

namespace {

SynthOptions small_options() {
  return SynthOptions{.seed = 7, .num_views = 6, .width = 96, .height = 72, .sparse_points = 1500};
}

/// Generated once: most cases only read it.
const SynthScene& small_scene() {
  static const SynthScene scene = generate_synth(small_options()).value();
  return scene;
}

Vec3 vertex(const TriangleMesh& m, int face, int corner) {
  return m.vertices[static_cast<std::size_t>(m.faces[static_cast<std::size_t>(face)][corner])]
      .cast<double>();
}

/// Closest point on triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5).
Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
  const double denom = 1.0 / (va + vb + vc);
  return a + ab * (vb * denom) + ac * (vc * denom);
}

/// Brute-force nearest-surface queries with a bounding-sphere cull per triangle.
class MeshDistance {
 public:
  explicit MeshDistance(const TriangleMesh& mesh) : mesh_(mesh) {
    for (int f = 0; f < static_cast<int>(mesh.faces.size()); ++f) {
      const Vec3 a = vertex(mesh, f, 0), b = vertex(mesh, f, 1), c = vertex(mesh, f, 2);
      const Vec3 centre = (a + b + c) / 3;
      centres_.push_back(centre);
      radii_.push_back(std::max({(a - centre).norm(), (b - centre).norm(), (c - centre).norm()}));
    }
  }
  /// Distance to the surface, and whether some triangle within `tol` has a unit face normal n
  /// with |n · normal| > min_dot.
  std::pair<double, bool> query(const Vec3& p, const Vec3& normal, double tol,
                                double min_dot) const {
    double best = std::numeric_limits<double>::infinity();
    bool normal_ok = false;
    for (int f = 0; f < static_cast<int>(centres_.size()); ++f) {
      const auto fi = static_cast<std::size_t>(f);
      if ((p - centres_[fi]).norm() - radii_[fi] > std::max(best, tol)) continue;
      const Vec3 a = vertex(mesh_, f, 0), b = vertex(mesh_, f, 1), c = vertex(mesh_, f, 2);
      const double d = (closest_on_triangle(p, a, b, c) - p).norm();
      best = std::min(best, d);
      if (d < tol) {
        const Vec3 n = (b - a).cross(c - a).normalized();
        if (std::abs(n.dot(normal)) > min_dot) normal_ok = true;
      }
    }
    return {best, normal_ok};
  }

 private:
  const TriangleMesh& mesh_;
  std::vector<Vec3> centres_;
  std::vector<double> radii_;
};

Vec3 normal_at(const SynthScene& s, int view, int x, int y) {
  const auto& n = s.normals[static_cast<std::size_t>(view)];
  return {n.at(x, y, 0), n.at(x, y, 1), n.at(x, y, 2)};
}

Vec3 backproject(const Camera& cam, int x, int y, double depth) {
  return cam.center_in_world() + depth * cam.ray_in_world(x + 0.5, y + 0.5);
}

/// Checks that every surface pixel of the listed views is on the mesh with a matching normal,
/// sampling pixels on a sparse lattice.
void check_gt_on_mesh(const SynthScene& s, int stride) {
  const MeshDistance dist(s.mesh);
  constexpr double kSceneSize = 2.0;
  const double tol = 1e-4 * kSceneSize;
  int tested = 0, off_surface = 0, bad_normal = 0;
  for (int v = 0; v < static_cast<int>(s.cameras.size()); ++v) {
    const Camera& cam = s.cameras[static_cast<std::size_t>(v)];
    const ImageF& depth = s.depth[static_cast<std::size_t>(v)];
    for (int y = v % stride; y < depth.height(); y += stride) {
      for (int x = (3 * v) % stride; x < depth.width(); x += stride) {
        const float d = depth.at(x, y);
        if (d <= 0) continue;
        const Vec3 p = backproject(cam, x, y, d);
        const Vec3 n = normal_at(s, v, x, y);
        const auto [distance, normal_ok] = dist.query(p, n, tol, 0.9);
        ++tested;
        if (distance >= tol) ++off_surface;
        if (!normal_ok) ++bad_normal;
      }
    }
  }
  INFO("tested " << tested << " off_surface " << off_surface << " bad_normal " << bad_normal);
  CHECK(tested > 200);
  CHECK(off_surface == 0);
  CHECK(bad_normal == 0);
}

/// Every pixel ray that meets the ground square must hit the ground or something in front of it:
/// catches cracks between triangles and triangles lost or misplaced by near-plane clipping.
void check_no_holes(const SynthScene& s) {
  for (std::size_t v = 0; v < s.cameras.size(); ++v) {
    const Camera& cam = s.cameras[v];
    const Vec3 c = cam.center_in_world();
    const int w = cam.intrinsics.width, h = cam.intrinsics.height;
    int ground_rays = 0, holes = 0, behind = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const Vec3 ray = cam.ray_in_world(x + 0.5, y + 0.5);  // camera z = 1 per unit
        const double t = (s.ground_z - c.z()) / ray.z();
        if (!(t > 0)) continue;
        const Vec3 p = c + t * ray;
        if (std::abs(p.x()) > s.ground_half_size - 1e-3 ||
            std::abs(p.y()) > s.ground_half_size - 1e-3)
          continue;
        ++ground_rays;
        const float d = s.depth[v].at(x, y);
        if (d <= 0) ++holes;
        if (d > t * (1 + 1e-5)) ++behind;
      }
    INFO("view " << v << " ground rays " << ground_rays);
    CHECK(ground_rays > w * h / 4);
    CHECK(holes == 0);
    CHECK(behind == 0);
  }
}

double gray(const ImageF& im, int x, int y) {
  return (im.at(x, y, 0) + im.at(x, y, 1) + im.at(x, y, 2)) / 3.0;
}

}  // namespace

TEST_CASE("synth/generator: options are validated with the offending field named") {
  CHECK(SynthOptions{}.validate());
  CHECK(small_options().validate());
  auto expect_bad = [](SynthOptions o, const std::string& field) {
    const auto r = o.validate();
    REQUIRE_FALSE(r);
    CHECK(r.error().code() == ErrorCode::kInvalidArgument);
    CHECK(r.error().what().find(field) != std::string::npos);
    const auto g = generate_synth(o);
    REQUIRE_FALSE(g);
    CHECK(g.error().code() == ErrorCode::kInvalidArgument);
  };
  expect_bad(SynthOptions{.num_views = 1}, "num_views");
  expect_bad(SynthOptions{.width = 8}, "image size");
  expect_bad(SynthOptions{.focal_scale = 0}, "focal_scale");
  expect_bad(SynthOptions{.camera_distance = 1.0}, "camera_distance");
  expect_bad(SynthOptions{.min_elevation_deg = 50, .max_elevation_deg = 40}, "elevation");
  expect_bad(SynthOptions{.max_elevation_deg = 89}, "elevation");
  expect_bad(SynthOptions{.supersample = 0}, "supersample");
  expect_bad(SynthOptions{.sparse_points = -1}, "sparse_points");
  expect_bad(SynthOptions{.threads = -2}, "threads");
}

TEST_CASE("synth/generator: output is a function of the seed only, not of the thread count") {
  SynthOptions one = small_options();
  one.threads = 1;
  SynthOptions two = small_options();
  two.threads = 2;
  const SynthScene a = generate_synth(one).value();
  const SynthScene b = generate_synth(two).value();
  const SynthScene& c = small_scene();  // threads = 0 (all)
  for (const SynthScene* other : {&b, &c}) {
    CHECK(a.images == other->images);
    CHECK(a.depth == other->depth);
    CHECK(a.normals == other->normals);
    CHECK(a.object_masks == other->object_masks);
    CHECK(a.mesh.vertices == other->mesh.vertices);
    CHECK(a.mesh.normals == other->mesh.normals);
    CHECK(a.mesh.colors == other->mesh.colors);
    CHECK(a.mesh.faces == other->mesh.faces);
    REQUIRE(a.points.size() == other->points.size());
    for (std::size_t i = 0; i < a.points.size(); ++i) {
      CHECK(a.points[i].xyz == other->points[i].xyz);
      CHECK(a.points[i].color == other->points[i].color);
      CHECK(a.points[i].observations == other->points[i].observations);
    }
    for (std::size_t v = 0; v < a.cameras.size(); ++v) {
      CHECK(a.cameras[v].cam_from_world.R == other->cameras[v].cam_from_world.R);
      CHECK(a.cameras[v].cam_from_world.t == other->cameras[v].cam_from_world.t);
    }
  }

  SynthOptions other_seed = small_options();
  other_seed.seed = 8;
  const SynthScene d = generate_synth(other_seed).value();
  CHECK(d.mesh.vertices != a.mesh.vertices);
  CHECK(d.images != a.images);
  CHECK(d.cameras[0].cam_from_world.t != a.cameras[0].cam_from_world.t);
}

TEST_CASE("synth/generator: scene layout, names and cameras follow the conventions") {
  const SynthScene& s = small_scene();
  const SynthOptions o = small_options();
  REQUIRE(s.cameras.size() == 6);
  REQUIRE(s.images.size() == 6);
  REQUIRE(s.depth.size() == 6);
  REQUIRE(s.normals.size() == 6);
  REQUIRE(s.object_masks.size() == 6);
  CHECK(s.names == std::vector<std::string>{"0000", "0001", "0002", "0003", "0004", "0005"});
  for (std::size_t v = 0; v < s.cameras.size(); ++v) {
    const Camera& cam = s.cameras[v];
    CHECK(cam.intrinsics.width == 96);
    CHECK(cam.intrinsics.height == 72);
    CHECK(cam.intrinsics.cx == doctest::Approx(48.0));
    CHECK(cam.intrinsics.cy == doctest::Approx(36.0));
    CHECK(cam.intrinsics.fx == doctest::Approx(o.focal_scale * 96));
    CHECK(s.images[v].channels() == 3);
    CHECK(s.depth[v].channels() == 1);
    CHECK(s.normals[v].channels() == 3);
    const Vec3 c = cam.center_in_world();
    CHECK(c.norm() == doctest::Approx(o.camera_distance).epsilon(0.031));
    const double elevation = std::asin(c.z() / c.norm()) * 180 / 3.14159265358979;
    CHECK(elevation > o.min_elevation_deg - 3);
    CHECK(elevation < o.max_elevation_deg + 3);
    // Looking at the origin, upright: world +z points up the image (towards smaller v).
    const Vec3 centre_px = cam.project(Vec3(0, 0, -0.05));
    CHECK(std::abs(centre_px.x() - 48) < 10);
    CHECK(std::abs(centre_px.y() - 36) < 10);
    CHECK(cam.project(Vec3(0, 0, 0.3)).y() < centre_px.y());
  }

  // Objects: ground first, then the six shapes with contiguous face ranges covering the mesh.
  REQUIRE(s.objects.size() == 7);
  CHECK(s.objects[0].shape == SynthShape::kGround);
  std::set<std::string> names;
  int next_face = 0;
  for (const SynthObject& obj : s.objects) {
    names.insert(obj.name);
    CHECK(obj.first_face == next_face);
    CHECK(obj.face_count > 0);
    next_face += obj.face_count;
  }
  CHECK(next_face == static_cast<int>(s.mesh.faces.size()));
  CHECK(names ==
        std::set<std::string>{"ground", "bowl", "torus", "pole", "fin", "notched_box", "sphere"});
  CHECK(s.mesh.faces.size() <= 60000);

  // Objects within ~the unit sphere, on top of the ground plane.
  double max_radius = 0;
  for (std::size_t f = static_cast<std::size_t>(s.objects[1].first_face); f < s.mesh.faces.size();
       ++f)
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3f& p = s.mesh.vertices[static_cast<std::size_t>(s.mesh.faces[f][k])];
      max_radius = std::max(max_radius, static_cast<double>(p.norm()));
      CHECK(p.z() >= s.ground_z - 1e-6);
    }
  CHECK(max_radius < 1.1);
  CHECK(max_radius > 0.6);
}

TEST_CASE("synth/generator: objects are closed, consistently wound, with outward unit normals") {
  const SynthScene& s = small_scene();
  const TriangleMesh& m = s.mesh;
  REQUIRE(m.normals.size() == m.vertices.size());
  REQUIRE(m.colors.size() == m.vertices.size());
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    CHECK(std::abs(m.normals[i].norm() - 1.0f) < 1e-5f);
    CHECK(m.colors[i].minCoeff() >= 0.0f);
    CHECK(m.colors[i].maxCoeff() <= 1.0f);
  }
  int wrong_winding = 0, degenerate = 0;
  for (int f = 0; f < static_cast<int>(m.faces.size()); ++f) {
    const Vec3 a = vertex(m, f, 0), b = vertex(m, f, 1), c = vertex(m, f, 2);
    const Vec3 n = (b - a).cross(c - a);
    if (n.norm() < 1e-12) {
      ++degenerate;
      continue;
    }
    Vec3 vn = Vec3::Zero();
    for (int k = 0; k < 3; ++k)
      vn += m.normals[static_cast<std::size_t>(m.faces[static_cast<std::size_t>(f)][k])]
                .cast<double>();
    if (n.dot(vn) <= 0) ++wrong_winding;
  }
  CHECK(degenerate == 0);
  CHECK(wrong_winding == 0);

  // Watertight: welding vertices by position, every directed edge of an object has exactly one
  // opposite twin (closed 2-manifold with consistent orientation).
  for (std::size_t o = 1; o < s.objects.size(); ++o) {
    const SynthObject& obj = s.objects[o];
    std::map<std::tuple<float, float, float>, int> weld;
    auto id = [&](int v) {
      const auto& p = m.vertices[static_cast<std::size_t>(v)];
      return weld.emplace(std::make_tuple(p.x(), p.y(), p.z()), static_cast<int>(weld.size()))
          .first->second;
    };
    std::map<std::pair<int, int>, int> directed;
    for (int f = obj.first_face; f < obj.first_face + obj.face_count; ++f)
      for (int k = 0; k < 3; ++k) {
        const auto& tri = m.faces[static_cast<std::size_t>(f)];
        ++directed[{id(tri[k]), id(tri[(k + 1) % 3])}];
      }
    int unmatched = 0, duplicated = 0;
    for (const auto& [edge, count] : directed) {
      if (count != 1) ++duplicated;
      const auto twin = directed.find({edge.second, edge.first});
      if (twin == directed.end() || twin->second != 1) ++unmatched;
    }
    INFO(obj.name);
    CHECK(unmatched == 0);
    CHECK(duplicated == 0);
  }
}

TEST_CASE("synth/generator: depth and normal maps are exact samples of the mesh") {
  const SynthScene& s = small_scene();
  check_gt_on_mesh(s, 7);
  for (std::size_t v = 0; v < s.cameras.size(); ++v) {
    const Camera& cam = s.cameras[v];
    int surface = 0, facing = 0;
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 96; ++x) {
        const float d = s.depth[v].at(x, y);
        const Vec3 n = normal_at(s, static_cast<int>(v), x, y);
        if (s.object_masks[v].at(x, y)) CHECK(d > 0);
        if (d <= 0) {
          CHECK(n.norm() == 0.0);
          continue;
        }
        ++surface;
        CHECK(std::abs(n.norm() - 1) < 1e-5);
        if (n.dot(cam.center_in_world() - backproject(cam, x, y, d)) > 0) ++facing;
      }
    CHECK(facing >= 0.99 * surface);
  }
}

TEST_CASE("synth/generator: depth maps of different views agree where both see the surface") {
  const SynthScene& s = small_scene();
  for (std::size_t a = 0; a < s.cameras.size(); ++a) {
    const std::size_t b = (a + 1) % s.cameras.size();
    const Camera& ca = s.cameras[a];
    const Camera& cb = s.cameras[b];
    int agree = 0, occluded = 0, violated = 0;
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 96; ++x) {
        const float d = s.depth[a].at(x, y);
        if (d <= 0) continue;
        const Vec3 p = backproject(ca, x, y, d);
        const Vec3 q = cb.project(p);
        if (q.z() <= 0 || q.x() < 0 || q.y() < 0 || q.x() >= 96 || q.y() >= 72) continue;
        const int bx = static_cast<int>(q.x()), by = static_cast<int>(q.y());
        // Only where B's depth is smooth around the pixel (no silhouette between the pixel centre
        // and the projection): there B's depth at the centre is within ~1 % of its depth at q.
        if (bx < 1 || by < 1 || bx > 94 || by > 70) continue;
        float lo = std::numeric_limits<float>::infinity(), hi = 0;
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            lo = std::min(lo, s.depth[b].at(bx + dx, by + dy));
            hi = std::max(hi, s.depth[b].at(bx + dx, by + dy));
          }
        if (lo <= 0 || hi > 1.03f * lo) continue;
        const float db = s.depth[b].at(bx, by);
        if (std::abs(db - q.z()) <= 0.02 * q.z())
          ++agree;
        else if (db < q.z())
          ++occluded;
        else
          ++violated;  // B sees through a surface point that is in front of it
      }
    INFO("views " << a << "-" << b << " agree " << agree << " occluded " << occluded << " violated "
                  << violated);
    CHECK(agree > 100);
    CHECK(violated <= 0.002 * (agree + occluded + violated));
  }
}

TEST_CASE("synth/generator: no holes: every ray towards the visible ground square hits something") {
  check_no_holes(small_scene());
}

TEST_CASE("synth/generator: close, low cameras stay exact") {
  // The ground square reaches behind these cameras, so its triangles straddle the near plane
  // (clipping itself is checked on a large triangle in synth/render below).
  const SynthOptions o{.seed = 3,
                       .num_views = 3,
                       .width = 64,
                       .height = 48,
                       .camera_distance = 1.25,
                       .min_elevation_deg = 8,
                       .max_elevation_deg = 12,
                       .sparse_points = 200};
  const SynthScene s = generate_synth(o).value();
  bool ground_behind = false;
  for (const Camera& cam : s.cameras)
    for (const double x : {-1.3, 1.3})
      for (const double y : {-1.3, 1.3})
        if ((cam.cam_from_world * Vec3(x, y, s.ground_z)).z() < 0) ground_behind = true;
  REQUIRE(ground_behind);
  for (std::size_t v = 0; v < s.cameras.size(); ++v)
    for (const float d : s.depth[v].data()) {
      CHECK(std::isfinite(d));
      CHECK((d == 0 || d >= 0.05f));
    }
  check_gt_on_mesh(s, 3);
  check_no_holes(s);
}

TEST_CASE("synth/generator: sparse points reproject exactly into views that see them") {
  const SynthScene& s = small_scene();
  REQUIRE(s.points.size() > 400);  // of 1500 samples; the rest are hidden or seen once
  std::vector<double> colour_errors;
  for (const SynthPoint& pt : s.points) {
    REQUIRE(pt.observations.size() >= 2);
    int previous_view = -1;
    for (const auto& [view, pixel] : pt.observations) {
      CHECK(view > previous_view);  // sorted, each view once
      previous_view = view;
      const Camera& cam = s.cameras[static_cast<std::size_t>(view)];
      const Vec3 proj = cam.project(pt.xyz);
      CHECK((proj.head<2>() - pixel).norm() < 1e-9);
      REQUIRE(pixel.x() >= 0);
      REQUIRE(pixel.y() >= 0);
      REQUIRE(pixel.x() < 96);
      REQUIRE(pixel.y() < 72);
      const int px = static_cast<int>(pixel.x()), py = static_cast<int>(pixel.y());
      const float d = s.depth[static_cast<std::size_t>(view)].at(px, py);
      CHECK(d > 0);
      CHECK(std::abs(d - proj.z()) <= kSynthVisibilityTolerance * proj.z());
      const auto& im = s.images[static_cast<std::size_t>(view)];
      colour_errors.push_back(
          (Eigen::Vector3f(im.at(px, py, 0), im.at(px, py, 1), im.at(px, py, 2)) - pt.color)
              .cwiseAbs()
              .maxCoeff());
    }
    CHECK(pt.color.minCoeff() >= 0.0f);
    CHECK(pt.color.maxCoeff() <= 1.0f);
  }
  // The point's colour is the texture at the point; the pixel averages a small neighbourhood, so
  // the two agree closely for most observations (not at texture edges).
  std::sort(colour_errors.begin(), colour_errors.end());
  CHECK(colour_errors[colour_errors.size() / 2] < 0.08);
}

TEST_CASE("synth/generator: images are textured, masks cover the objects, the bowl is concave") {
  const SynthScene& s = small_scene();
  for (std::size_t v = 0; v < s.cameras.size(); ++v) {
    const ImageF& im = s.images[v];
    double sum = 0, sum2 = 0, obj_sum = 0, obj_sum2 = 0;
    int masked = 0;
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 96; ++x) {
        const double g = gray(im, x, y);
        sum += g;
        sum2 += g * g;
        if (s.object_masks[v].at(x, y) == 255) {
          ++masked;
          obj_sum += g;
          obj_sum2 += g * g;
        } else {
          CHECK(s.object_masks[v].at(x, y) == 0);
        }
      }
    const double n = 96.0 * 72.0;
    const double stddev = std::sqrt(sum2 / n - (sum / n) * (sum / n));
    const double obj_stddev =
        std::sqrt(obj_sum2 / masked - (obj_sum / masked) * (obj_sum / masked));
    INFO("view " << v << " mask fraction " << masked / n << " stddev " << stddev
                 << " object stddev " << obj_stddev);
    CHECK(masked / n > 0.05);
    CHECK(masked / n < 0.60);
    CHECK(stddev > 0.08);
    CHECK(obj_stddev > 0.05);
    for (const float c : im.data()) {
      CHECK(c >= 0.0f);
      CHECK(c <= 1.0f);
    }
    // Texture everywhere: local gray variation inside 4x4 blocks of surface pixels.
    int blocks = 0, flat_blocks = 0;
    for (int by = 0; by + 4 <= 72; by += 4)
      for (int bx = 0; bx + 4 <= 96; bx += 4) {
        double lo = 1, hi = 0;
        bool all_surface = true;
        for (int y = by; y < by + 4; ++y)
          for (int x = bx; x < bx + 4; ++x) {
            all_surface = all_surface && s.depth[v].at(x, y) > 0;
            lo = std::min(lo, gray(im, x, y));
            hi = std::max(hi, gray(im, x, y));
          }
        if (!all_surface) continue;
        ++blocks;
        if (hi - lo < 0.01) ++flat_blocks;
      }
    CHECK(flat_blocks <= 0.05 * blocks);
  }

  // Inner wall of the bowl: surface points near its axis whose normal points towards the axis.
  const auto bowl = std::find_if(s.objects.begin(), s.objects.end(),
                                 [](const SynthObject& o) { return o.shape == SynthShape::kBowl; });
  REQUIRE(bowl != s.objects.end());
  int concave = 0;
  for (std::size_t v = 0; v < s.cameras.size(); ++v)
    for (int y = 0; y < 72; ++y)
      for (int x = 0; x < 96; ++x) {
        const float d = s.depth[v].at(x, y);
        if (d <= 0 || !s.object_masks[v].at(x, y)) continue;
        const Vec3 p = backproject(s.cameras[v], x, y, d);
        const Vec3 n = normal_at(s, static_cast<int>(v), x, y);
        const Eigen::Vector2d to_axis = (bowl->base_in_world - p).head<2>();
        const double height = p.z() - s.ground_z;
        if (to_axis.norm() > 0.85 * bowl->radius || height < 0.05 || height > bowl->height - 0.03)
          continue;
        if (n.head<2>().dot(to_axis.normalized()) > 0.5) ++concave;
      }
  CHECK(concave > 30);
}

TEST_CASE("synth/render: triangles crossing the near plane are clipped, depth stays exact") {
  // A 20 × 20 floor at z = 0 under a camera 1 above it looking along +x: both floor triangles have
  // corners behind the camera, and every pixel below the horizon sees the floor.
  TriangleMesh floor;
  floor.vertices = {{-10, -10, 0}, {10, -10, 0}, {10, 10, 0}, {-10, 10, 0}};
  floor.faces = {{0, 1, 2}, {0, 2, 3}};
  Camera cam;
  cam.intrinsics = {64, 48, 40, 40, 32, 24};
  Mat3 rotation;
  rotation.row(0) = Vec3(0, -1, 0).transpose();  // image right = world -y when looking along +x
  rotation.row(1) = Vec3(0, 0, -1).transpose();  // image down = world down
  rotation.row(2) = Vec3(1, 0, 0).transpose();
  const Vec3 eye(0, 0, 1);
  cam.cam_from_world = {rotation, -rotation * eye};

  for (const bool with_normals : {false, true}) {
    floor.normals.clear();
    if (with_normals) floor.normals.assign(4, Eigen::Vector3f(0, 0, 1));
    const MeshDepthMaps maps = render_mesh_depth(floor, cam, 2).value();
    int floor_rays = 0;
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 64; ++x) {
        const Vec3 ray = cam.ray_in_world(x + 0.5, y + 0.5);
        const float d = maps.depth.at(x, y);
        const double t = -eye.z() / ray.z();
        const Vec3 p = eye + t * ray;
        if (!(t > 0) || std::abs(p.x()) > 9.99 || std::abs(p.y()) > 9.99) {
          if (ray.z() >= 0) CHECK(d == 0.0f);  // at or above the horizon: nothing
          continue;
        }
        ++floor_rays;
        CHECK(d == doctest::Approx(t).epsilon(1e-6));  // ray z_cam = 1 per unit, so depth = t
        CHECK(maps.normals.at(x, y, 2) == doctest::Approx(1.0));
      }
    CHECK(floor_rays >= 64 * 18);
  }

  TriangleMesh bad = floor;
  bad.normals.assign(3, Eigen::Vector3f(0, 0, 1));
  CHECK(render_mesh_depth(bad, cam).error().code() == ErrorCode::kInvalidArgument);
  bad.normals.clear();
  bad.faces.push_back({0, 1, 7});
  CHECK(render_mesh_depth(bad, cam).error().code() == ErrorCode::kInvalidArgument);
}

TEST_CASE("synth/render: rendering the synthetic mesh reproduces the scene's depth maps") {
  const SynthScene& s = small_scene();
  const MeshDepthMaps maps = render_mesh_depth(s.mesh, s.cameras[2]).value();
  CHECK(maps.depth == s.depth[2]);
  CHECK(maps.normals == s.normals[2]);
}
