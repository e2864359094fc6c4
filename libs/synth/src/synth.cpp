// The synthetic scene: object layout, materials, cameras, rendering of every view and the sparse
// points with their tracks.

#include "mvgsr/synth/synth.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

#include "mvgsr/core/log.h"
#include "mvgsr/core/parallel.h"
#include "synth_internal.h"

namespace mvgsr {

using namespace synth_detail;

namespace {

constexpr double kGroundZ = -0.25;
constexpr double kGroundHalfSize = 1.3;
constexpr double kCameraNearZ = 0.05;

/// Random stream: std::mt19937_64 (bit-exact by the standard) with our own conversions.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}
  double uniform() { return unit_from_bits(engine_()); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [0, n).
  int index(int n) { return std::min(n - 1, static_cast<int>(uniform() * n)); }

 private:
  std::mt19937_64 engine_;
};

/// Independent stream per purpose, so adding draws to one never shifts another.
Rng stream(std::uint64_t seed, std::uint64_t purpose) {
  return Rng(mix64(seed ^ mix64(purpose)));
}

/// Uniformly random rotation (Shoemake's subgroup algorithm from three uniforms).
Mat3 random_rotation(Rng& rng) {
  const double u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
  const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  const double t2 = 2 * std::numbers::pi * u2, t3 = 2 * std::numbers::pi * u3;
  const Eigen::Quaterniond q(b * std::cos(t3), a * std::sin(t2), a * std::cos(t2),
                             b * std::sin(t3));
  return q.normalized().toRotationMatrix();
}

Mat3 yaw(double angle) {
  return Eigen::AngleAxisd(angle, Vec3::UnitZ()).toRotationMatrix();
}

/// One placed object before meshing.
struct Placement {
  SynthShape shape;
  double scale = 1.0;
  double yaw = 0.0;
  Vec3 base = Vec3::Zero();  ///< footprint centre on the ground plane
};

/// Nominal footprint radius (scale 1) used for the non-overlap test.
double footprint(SynthShape shape) {
  switch (shape) {
    case SynthShape::kBowl:
      return 0.26;
    case SynthShape::kTorus:
      return 0.255;
    case SynthShape::kPole:
      return 0.02;
    case SynthShape::kFin:
      return std::hypot(0.18, 0.015);
    case SynthShape::kNotchedBox:
      return std::hypot(0.16, 0.13);
    case SynthShape::kSphere:
      return 0.16;
    case SynthShape::kGround:
      return 0.0;
  }
  return 0.0;
}

/// The bowl in the centre, five objects on a ring around it; sizes, turns and positions jittered
/// and redrawn until footprints keep a gap (the unjittered layout always does).
std::vector<Placement> layout(Rng& rng) {
  std::array<SynthShape, 5> ring = {SynthShape::kTorus, SynthShape::kPole, SynthShape::kFin,
                                    SynthShape::kNotchedBox, SynthShape::kSphere};
  for (int i = static_cast<int>(ring.size()) - 1; i > 0; --i)
    std::swap(ring[static_cast<std::size_t>(i)], ring[static_cast<std::size_t>(rng.index(i + 1))]);
  const double ring_phase = rng.uniform(0, 2 * std::numbers::pi);
  constexpr double kRingRadius = 0.66, kGap = 0.04;

  auto draw = [&](bool jitter) {
    auto j = [&](double lo, double hi) { return jitter ? rng.uniform(lo, hi) : 0.5 * (lo + hi); };
    std::vector<Placement> out;
    out.push_back({SynthShape::kBowl, j(0.9, 1.1), rng.uniform(0, 2 * std::numbers::pi),
                   Vec3(j(-0.03, 0.03), j(-0.03, 0.03), kGroundZ)});
    for (std::size_t k = 0; k < ring.size(); ++k) {
      const double angle =
          ring_phase + 2 * std::numbers::pi * static_cast<double>(k) / ring.size() + j(-0.14, 0.14);
      const double radius = kRingRadius + j(-0.03, 0.03);
      out.push_back({ring[k], j(0.9, 1.1), rng.uniform(0, 2 * std::numbers::pi),
                     Vec3(radius * std::cos(angle), radius * std::sin(angle), kGroundZ)});
    }
    return out;
  };
  auto separated = [](const std::vector<Placement>& ps) {
    for (std::size_t a = 0; a < ps.size(); ++a)
      for (std::size_t b = a + 1; b < ps.size(); ++b) {
        const double need =
            footprint(ps[a].shape) * ps[a].scale + footprint(ps[b].shape) * ps[b].scale + kGap;
        if ((ps[a].base - ps[b].base).head<2>().norm() < need) return false;
      }
    return true;
  };
  for (int attempt = 0; attempt < 100; ++attempt) {
    auto ps = draw(true);
    if (separated(ps)) return ps;
  }
  return draw(false);
}

/// Meshes one placed object into the builder; fills its SynthObject description.
SynthObject build_object(MeshBuilder& mesh, const Placement& pl) {
  SynthObject obj;
  obj.shape = pl.shape;
  obj.name = to_string(pl.shape);
  obj.first_face = static_cast<int>(mesh.faces.size());
  obj.base_in_world = pl.base;
  const double s = pl.scale;
  const Rigid3 world_from_local{yaw(pl.yaw), pl.base};
  std::vector<ProfilePoint> profile;
  switch (pl.shape) {
    case SynthShape::kBowl: {
      // Closed shell of revolution: outer floor, outer wall, round rim, inner wall, inner floor;
      // one smooth profile from the bottom pole to the inner pole (walls meet floors tangentially).
      const double rb = 0.12 * s, rt = 0.26 * s, h = 0.2 * s, t = 0.03;
      constexpr int kFloor = 6, kWall = 36, kRim = 10;
      constexpr double kHalfPi = std::numbers::pi / 2;
      for (int i = 0; i < kFloor; ++i)
        profile.push_back(profile_point(rb * i / kFloor, 0.0, 1.0, 0.0));
      for (int i = 0; i <= kWall; ++i) {
        const double u = static_cast<double>(i) / kWall;
        profile.push_back(
            profile_point(rb + (rt - rb) * std::sin(u * kHalfPi), h * (1 - std::cos(u * kHalfPi)),
                          (rt - rb) * std::cos(u * kHalfPi), h * std::sin(u * kHalfPi)));
      }
      for (int i = 1; i <= kRim; ++i) {
        const double a = std::numbers::pi * i / (kRim + 1);
        profile.push_back(profile_point(rt - t / 2 + t / 2 * std::cos(a), h + t / 2 * std::sin(a),
                                        -std::sin(a), std::cos(a)));
      }
      for (int i = kWall; i >= 0; --i) {
        const double u = static_cast<double>(i) / kWall;
        const double dr = (rt - rb) * std::cos(u * kHalfPi), dz = (h - t) * std::sin(u * kHalfPi);
        profile.push_back(profile_point(rb - t + (rt - rb) * std::sin(u * kHalfPi),
                                        t + (h - t) * (1 - std::cos(u * kHalfPi)), -dr, -dz));
      }
      for (int i = kFloor - 1; i >= 0; --i)
        profile.push_back(profile_point((rb - t) * i / kFloor, t, -1.0, 0.0));
      add_revolution(mesh, profile, false, 96, world_from_local);
      obj.radius = rt;
      obj.height = h + t / 2;
      break;
    }
    case SynthShape::kTorus: {
      // Standing upright: its axis is horizontal, it touches the ground at one point.
      const double major = 0.2 * s, minor = 0.055 * s;
      constexpr int kAround = 32;
      for (int i = 0; i < kAround; ++i) {
        const double a = 2 * std::numbers::pi * i / kAround;
        profile.push_back(
            {major + minor * std::cos(a), minor * std::sin(a), std::cos(a), std::sin(a)});
      }
      const Mat3 upright =
          yaw(pl.yaw) * Eigen::AngleAxisd(std::numbers::pi / 2, Vec3::UnitY()).toRotationMatrix();
      const Rigid3 xf{upright, pl.base + Vec3(0, 0, major + minor)};
      add_revolution(mesh, profile, true, 72, xf);
      obj.axis_in_world = upright * Vec3::UnitZ();
      obj.radius = major + minor;
      obj.height = 2 * (major + minor);
      break;
    }
    case SynthShape::kPole: {
      // A thin cylinder (diameter 0.04) with flat caps; three profile pieces for sharp creases.
      const double r = 0.02, h = 0.65 * s;
      const std::vector<ProfilePoint> bottom = {{0, 0, 0, -1}, {r, 0, 0, -1}};
      std::vector<ProfilePoint> side;
      constexpr int kRows = 16;
      for (int i = 0; i <= kRows; ++i) side.push_back({r, h * i / kRows, 1, 0});
      const std::vector<ProfilePoint> top = {{r, h, 0, 1}, {0, h, 0, 1}};
      add_revolution(mesh, bottom, false, 24, world_from_local);
      add_revolution(mesh, side, false, 24, world_from_local);
      add_revolution(mesh, top, false, 24, world_from_local);
      obj.radius = r;
      obj.height = h;
      break;
    }
    case SynthShape::kFin: {
      // A thin upright plate: 0.36 wide, 0.30 tall, 0.03 thick.
      const double w = 0.36 * s, h = 0.3 * s, th = 0.03;
      add_cell_solid(mesh,
                     {std::vector<double>{-w / 2, w / 2}, std::vector<double>{-th / 2, th / 2},
                      std::vector<double>{0, h}},
                     std::vector<bool>{true}, 0.04, world_from_local);
      obj.radius = std::hypot(w / 2, th / 2);
      obj.height = h;
      break;
    }
    case SynthShape::kNotchedBox: {
      // 0.32 × 0.26 × 0.24 box with the top corner cell (0.14 × 0.14 × 0.12) cut out: an inner
      // corner where three concave edges meet.
      const std::array<std::vector<double>, 3> breaks = {
          std::vector<double>{-0.16 * s, 0.02 * s, 0.16 * s},
          std::vector<double>{-0.13 * s, -0.01 * s, 0.13 * s},
          std::vector<double>{0.0, 0.12 * s, 0.24 * s}};
      std::vector<bool> filled(8, true);
      filled[1 + 2 * (1 + 2 * 1)] = false;
      add_cell_solid(mesh, breaks, filled, 0.04, world_from_local);
      obj.radius = std::hypot(0.16, 0.13) * s;
      obj.height = 0.24 * s;
      break;
    }
    case SynthShape::kSphere: {
      const double r = 0.16 * s;
      constexpr int kRows = 32;
      for (int i = 0; i <= kRows; ++i) {
        const double phi = -std::numbers::pi / 2 + std::numbers::pi * i / kRows;
        const double c = i == 0 || i == kRows ? 0.0 : std::cos(phi);
        profile.push_back({r * c, r * std::sin(phi), c, std::sin(phi)});
      }
      add_revolution(mesh, profile, false, 64, Rigid3{yaw(pl.yaw), pl.base + Vec3(0, 0, r)});
      obj.radius = r;
      obj.height = 2 * r;
      break;
    }
    case SynthShape::kGround:
      break;
  }
  obj.face_count = static_cast<int>(mesh.faces.size()) - obj.first_face;
  return obj;
}

Material random_material(Rng& rng, Pattern pattern, double hue, double saturation, double cell) {
  Material m;
  m.pattern = pattern;
  m.palette[0] = hsv_to_rgb(hue, saturation * rng.uniform(0.85, 1.0), rng.uniform(0.85, 0.95));
  m.palette[1] = hsv_to_rgb(hue + rng.uniform(0.03, 0.08), saturation * rng.uniform(0.9, 1.1),
                            rng.uniform(0.28, 0.42));
  m.palette[2] = hsv_to_rgb(hue + rng.uniform(0.42, 0.58), 0.5 * saturation, rng.uniform(0.6, 0.8));
  m.tex_from_world = random_rotation(rng);
  m.tex_offset = Vec3(rng.uniform(0, 10), rng.uniform(0, 10), rng.uniform(0, 10));
  m.cell = cell * rng.uniform(0.9, 1.1);
  m.noise_cell = 0.03 * rng.uniform(0.9, 1.1);
  m.noise_seed = static_cast<std::uint64_t>(rng.uniform() * 0x1.0p53);
  return m;
}

/// Pattern and feature size per shape: sharp edges a few pixels apart at the default resolution.
std::pair<Pattern, double> texture_style(SynthShape shape) {
  switch (shape) {
    case SynthShape::kGround:
      return {Pattern::kChecker, 0.12};
    case SynthShape::kBowl:
      return {Pattern::kStripes, 0.035};
    case SynthShape::kTorus:
      return {Pattern::kChecker, 0.05};
    case SynthShape::kPole:
      return {Pattern::kStripes, 0.03};
    case SynthShape::kFin:
      return {Pattern::kBlobs, 0.05};
    case SynthShape::kNotchedBox:
      return {Pattern::kChecker, 0.045};
    case SynthShape::kSphere:
      return {Pattern::kBlobs, 0.04};
  }
  return {Pattern::kChecker, 0.05};
}

/// Cameras on a spiral over the elevation band: golden-angle azimuths and elevations uniform in
/// sin(elevation) (equal solid angle per view), each jittered a little.
std::vector<Camera> make_cameras(const SynthOptions& o, Rng& rng) {
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  const double deg = std::numbers::pi / 180.0;
  const double s_lo = std::sin(o.min_elevation_deg * deg),
               s_hi = std::sin(o.max_elevation_deg * deg);
  const double azimuth0 = rng.uniform(0, 2 * std::numbers::pi);
  Intrinsics k;
  k.width = o.width;
  k.height = o.height;
  k.fx = k.fy = o.focal_scale * o.width;
  k.cx = o.width / 2.0;
  k.cy = o.height / 2.0;
  std::vector<Camera> cams;
  for (int i = 0; i < o.num_views; ++i) {
    const double frac = std::clamp((i + 0.5 + rng.uniform(-0.3, 0.3)) / o.num_views, 0.0, 1.0);
    const double elevation = std::asin(s_lo + (s_hi - s_lo) * frac);
    const double azimuth = azimuth0 + golden * i + rng.uniform(-0.1, 0.1);
    const double dist = o.camera_distance * rng.uniform(0.97, 1.03);
    const Vec3 target(rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05),
                      -0.05 + rng.uniform(-0.05, 0.05));
    const Vec3 eye = dist * Vec3(std::cos(elevation) * std::cos(azimuth),
                                 std::cos(elevation) * std::sin(azimuth), std::sin(elevation));
    cams.push_back(Camera{k, look_at(eye, target, Vec3::UnitZ())});
  }
  return cams;
}

/// Samples points area-uniformly on the mesh and keeps those visible in at least two views.
std::vector<SynthPoint> sparse_points(const RenderScene& scene, const SynthScene& out,
                                      const SynthOptions& o) {
  const std::size_t nf = scene.faces.size();
  std::vector<double> cumulative(nf);
  double total = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    const auto& t = scene.faces[f];
    const Vec3& a = scene.positions[static_cast<std::size_t>(t[0])];
    total += 0.5 * (scene.positions[static_cast<std::size_t>(t[1])] - a)
                       .cross(scene.positions[static_cast<std::size_t>(t[2])] - a)
                       .norm();
    cumulative[f] = total;
  }
  Rng rng = stream(o.seed, 3);
  struct Sample {
    int face;
    Vec3 p;
  };
  std::vector<Sample> samples(static_cast<std::size_t>(o.sparse_points));
  for (auto& smp : samples) {
    const double pick = rng.uniform() * total;
    const auto it = std::upper_bound(cumulative.begin(), cumulative.end(), pick);
    const int f = static_cast<int>(
        std::min<std::ptrdiff_t>(it - cumulative.begin(), static_cast<std::ptrdiff_t>(nf) - 1));
    const double r1 = std::sqrt(rng.uniform()), r2 = rng.uniform();
    const auto& t = scene.faces[static_cast<std::size_t>(f)];
    smp.face = f;
    smp.p = (1 - r1) * scene.positions[static_cast<std::size_t>(t[0])] +
            r1 * (1 - r2) * scene.positions[static_cast<std::size_t>(t[1])] +
            r1 * r2 * scene.positions[static_cast<std::size_t>(t[2])];
  }

  std::vector<SynthPoint> candidates(samples.size());
  parallel_for(static_cast<std::int64_t>(samples.size()), o.threads, [&](std::int64_t i) {
    const Sample& smp = samples[static_cast<std::size_t>(i)];
    const auto& t = scene.faces[static_cast<std::size_t>(smp.face)];
    const Vec3& a = scene.positions[static_cast<std::size_t>(t[0])];
    const Vec3 face_n = (scene.positions[static_cast<std::size_t>(t[1])] - a)
                            .cross(scene.positions[static_cast<std::size_t>(t[2])] - a);
    SynthPoint& pt = candidates[static_cast<std::size_t>(i)];
    for (std::size_t v = 0; v < out.cameras.size(); ++v) {
      const Camera& cam = out.cameras[v];
      if (face_n.dot(cam.center_in_world() - smp.p) <= 0) continue;
      const Vec3 proj = cam.project(smp.p);
      if (!(proj.z() > kCameraNearZ)) continue;
      if (!(proj.x() >= 0 && proj.x() < o.width && proj.y() >= 0 && proj.y() < o.height)) continue;
      const float d = out.depth[v].at(static_cast<int>(proj.x()), static_cast<int>(proj.y()));
      if (d <= 0 || std::abs(d - proj.z()) > kSynthVisibilityTolerance * proj.z()) continue;
      pt.observations.emplace_back(static_cast<int>(v), proj.head<2>());
    }
    if (pt.observations.size() < 2) return;
    pt.xyz = smp.p;
    pt.color = surface_color(scene, smp.face, smp.p, interpolated_normal(scene, smp.face, smp.p))
                   .cast<float>();
  });
  std::vector<SynthPoint> kept;
  for (auto& pt : candidates)
    if (pt.observations.size() >= 2) kept.push_back(std::move(pt));
  return kept;
}

}  // namespace

Vec3 hsv_to_rgb(double h, double s, double v) {
  h = (h - std::floor(h)) * 6.0;
  const int sector = std::min(5, static_cast<int>(h));
  const double f = h - sector;
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (sector) {
    case 0:
      return {v, t, p};
    case 1:
      return {q, v, p};
    case 2:
      return {p, v, t};
    case 3:
      return {p, q, v};
    case 4:
      return {t, p, v};
    default:
      return {v, p, q};
  }
}

const char* to_string(SynthShape shape) {
  switch (shape) {
    case SynthShape::kGround:
      return "ground";
    case SynthShape::kBowl:
      return "bowl";
    case SynthShape::kTorus:
      return "torus";
    case SynthShape::kPole:
      return "pole";
    case SynthShape::kFin:
      return "fin";
    case SynthShape::kNotchedBox:
      return "notched_box";
    case SynthShape::kSphere:
      return "sphere";
  }
  return "unknown";
}

Result<void> SynthOptions::validate() const {
  auto bad = [](const std::string& what) {
    return fail(ErrorCode::kInvalidArgument, "synth: " + what);
  };
  if (num_views < 2 || num_views > 9999)
    return bad("num_views must be in 2..9999, got " + std::to_string(num_views));
  if (width < 16 || width > 8192 || height < 16 || height > 8192)
    return bad("image size must be in 16..8192, got " + std::to_string(width) + "x" +
               std::to_string(height));
  if (!(focal_scale >= 0.2 && focal_scale <= 10)) return bad("focal_scale must be in 0.2..10");
  // The objects lie within about 1.05 of the origin and the cameras jitter by 3 %: 1.2 keeps every
  // camera outside them. Closer than ~1.35 the ground square reaches behind low cameras and is
  // clipped at the near plane.
  if (!(camera_distance >= 1.2 && camera_distance <= 100))
    return bad("camera_distance must be in 1.2..100");
  if (!(min_elevation_deg >= 1 && max_elevation_deg <= 85 &&
        min_elevation_deg <= max_elevation_deg))
    return bad("elevations must satisfy 1 <= min_elevation_deg <= max_elevation_deg <= 85");
  if (supersample < 1 || supersample > 8) return bad("supersample must be in 1..8");
  if (sparse_points < 0 || sparse_points > 10'000'000)
    return bad("sparse_points must be in 0..10000000");
  if (!(background >= 0 && background <= 1)) return bad("background must be in 0..1");
  if (threads < 0) return bad("threads must be >= 0 (0 = all hardware threads)");
  return ok();
}

Result<SynthScene> generate_synth(const SynthOptions& options) {
  MVGSR_TRY_VOID_CTX(options.validate(), "generating synthetic scene");
  const auto start = std::chrono::steady_clock::now();
  SynthScene out;
  out.ground_z = kGroundZ;
  out.ground_half_size = kGroundHalfSize;
  out.light_dir_in_world = Vec3(0.4, -0.35, 0.85).normalized();

  // Geometry.
  MeshBuilder builder;
  {
    SynthObject ground;
    ground.shape = SynthShape::kGround;
    ground.name = to_string(SynthShape::kGround);
    ground.base_in_world = Vec3(0, 0, kGroundZ);
    add_ground(builder, kGroundHalfSize, 40, Rigid3{Mat3::Identity(), Vec3(0, 0, kGroundZ)});
    ground.face_count = static_cast<int>(builder.faces.size());
    ground.radius = kGroundHalfSize * std::sqrt(2.0);
    out.objects.push_back(ground);
  }
  Rng layout_rng = stream(options.seed, 1);
  for (const Placement& pl : layout(layout_rng)) out.objects.push_back(build_object(builder, pl));

  RenderScene scene;
  scene.faces = builder.faces;
  scene.background = options.background;
  scene.shading.light_dir = out.light_dir_in_world;
  scene.face_object.resize(scene.faces.size());
  for (std::size_t o = 0; o < out.objects.size(); ++o)
    for (int f = 0; f < out.objects[o].face_count; ++f)
      scene.face_object[static_cast<std::size_t>(out.objects[o].first_face) +
                        static_cast<std::size_t>(f)] = static_cast<int>(o);
  Rng material_rng = stream(options.seed, 2);
  const double hue0 = material_rng.uniform();
  for (std::size_t o = 0; o < out.objects.size(); ++o) {
    const auto [pattern, cell] = texture_style(out.objects[o].shape);
    const double hue =
        hue0 + static_cast<double>(o) / out.objects.size() + material_rng.uniform(-0.03, 0.03);
    const double saturation = o == 0 ? 0.25 : 0.65;
    scene.materials.push_back(random_material(material_rng, pattern, hue, saturation, cell));
  }

  // The float mesh is the ground truth; the renderer works on exactly those coordinates.
  TriangleMesh& mesh = out.mesh;
  mesh.faces = builder.faces;
  mesh.vertices.reserve(builder.positions.size());
  for (std::size_t i = 0; i < builder.positions.size(); ++i) {
    mesh.vertices.push_back(builder.positions[i].cast<float>());
    mesh.normals.push_back(builder.normals[i].cast<float>());
    scene.positions.push_back(mesh.vertices.back().cast<double>());
    scene.normals.push_back(mesh.normals.back().cast<double>().normalized());
  }
  mesh.colors.resize(mesh.vertices.size());
  std::vector<int> vertex_face(mesh.vertices.size(), 0);
  for (std::size_t f = 0; f < mesh.faces.size(); ++f)
    for (int c = 0; c < 3; ++c)
      vertex_face[static_cast<std::size_t>(mesh.faces[f][c])] = static_cast<int>(f);
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
    mesh.colors[i] =
        surface_color(scene, vertex_face[i], scene.positions[i], scene.normals[i]).cast<float>();

  // Views.
  Rng camera_rng = stream(options.seed, 4);
  out.cameras = make_cameras(options, camera_rng);
  for (int v = 0; v < options.num_views; ++v) {
    char name[16];
    std::snprintf(name, sizeof name, "%04d", v);
    out.names.emplace_back(name);
    ViewRender r = render_view(scene, out.cameras[static_cast<std::size_t>(v)], options.supersample,
                               options.threads);
    out.images.push_back(std::move(r.rgb));
    out.depth.push_back(std::move(r.depth));
    out.normals.push_back(std::move(r.normal));
    out.object_masks.push_back(std::move(r.object_mask));
  }

  out.points = sparse_points(scene, out, options);
  log::debug("synth: {} faces, {} views {}x{}, {} sparse points in {:.2f}s", mesh.faces.size(),
             options.num_views, options.width, options.height, out.points.size(),
             std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return out;
}

}  // namespace mvgsr
