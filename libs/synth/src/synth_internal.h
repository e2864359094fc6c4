#pragma once
// Private pieces of the synthetic generator shared by its translation units: the random stream,
// procedural materials, parametric mesh builders and the CPU renderer.

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr::synth_detail {

// ---------------------------------------------------------------------------------------------
// Random numbers: std::mt19937_64 is specified bit-exactly by the standard; the conversions below
// are ours, so a seed gives the same scene on every standard library.

/// splitmix64 finaliser: decorrelates seeds and hashes lattice coordinates.
constexpr std::uint64_t mix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// Uniform double in [0, 1) from the top 53 bits of a 64-bit word.
constexpr double unit_from_bits(std::uint64_t bits) {
  return static_cast<double>(bits >> 11) * 0x1.0p-53;
}

// ---------------------------------------------------------------------------------------------
// Materials and shading.

enum class Pattern { kChecker, kStripes, kBlobs };

/// Colour as a function of world position: a sharp pattern between two palette colours, mixed with
/// two octaves of value noise towards a third, so every patch is textured and locally unique.
struct Material {
  Pattern pattern = Pattern::kChecker;
  std::array<Vec3, 3> palette{Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
  Mat3 tex_from_world = Mat3::Identity();  ///< rotates the pattern off the world axes
  Vec3 tex_offset = Vec3::Zero();          ///< keeps cell boundaries off the planar faces
  double cell = 0.06;        ///< checker cell / stripe period / blob size, world units
  double noise_cell = 0.03;  ///< lattice spacing of the fine noise octave
  std::uint64_t noise_seed = 0;

  [[nodiscard]] Vec3 albedo(const Vec3& p_in_world) const;
};

/// Lambertian: albedo × (ambient + diffuse × max(0, n·l)). Uses the outward normal, never the
/// camera-facing one, so the colour of a surface point is the same in every view.
struct Shading {
  Vec3 light_dir = Vec3::UnitZ();
  double ambient = 0.35;
  double diffuse = 0.65;

  [[nodiscard]] Vec3 shade(const Vec3& albedo, const Vec3& outward_normal) const {
    const double lambert = std::max(0.0, outward_normal.dot(light_dir));
    return albedo * (ambient + diffuse * lambert);
  }
};

// ---------------------------------------------------------------------------------------------
// Mesh building in double precision.

struct MeshBuilder {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;
  std::vector<Eigen::Vector3i> faces;

  int add_vertex(const Vec3& p, const Vec3& n) {
    positions.push_back(p);
    normals.push_back(n.normalized());
    return static_cast<int>(positions.size()) - 1;
  }
  /// Counter-clockwise seen from the side the normals point to.
  void add_face(int a, int b, int c) { faces.emplace_back(a, b, c); }
};

/// A point of a profile in the (r, z) half-plane with its outward unit normal (nr, nz).
struct ProfilePoint {
  double r = 0, z = 0, nr = 0, nz = 0;
};

/// Profile point and normal of a curve sampled by the caller: normal = (dz, -dr) normalised, which
/// is outward when the profile runs counter-clockwise around the solid's cross-section (r right,
/// z up).
ProfilePoint profile_point(double r, double z, double dr, double dz);

/// Revolves a profile polyline around the local z axis with `segments` steps and appends it,
/// mapped by world_from_local. Ends with r == 0 become single pole vertices (triangle fans);
/// `closed_loop` joins the last profile point to the first (a torus).
void add_revolution(MeshBuilder& mesh, std::span<const ProfilePoint> profile, bool closed_loop,
                    int segments, const Rigid3& world_from_local);

/// Appends the boundary of a union of axis-aligned cells: breaks[a] are the sorted cell bounds
/// along axis a; filled[i + nx * (j + ny * k)] says whether cell (i, j, k) is solid. Each break
/// interval is split into pieces no longer than max_edge, shared by every face touching it, so
/// there are no T-junctions. Flat normals, one vertex set per face.
void add_cell_solid(MeshBuilder& mesh, const std::array<std::vector<double>, 3>& breaks,
                    const std::vector<bool>& filled, double max_edge,
                    const Rigid3& world_from_local);

/// Appends the square z = 0, |x|, |y| <= half_size, normal +z, as an n × n grid.
void add_ground(MeshBuilder& mesh, double half_size, int n, const Rigid3& world_from_local);

// ---------------------------------------------------------------------------------------------
// Rendering.

/// The scene as the renderer sees it: the float mesh in double, with per-face material index.
struct RenderScene {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;
  std::vector<Eigen::Vector3i> faces;
  std::vector<int> face_object;     ///< index into materials / SynthScene::objects
  std::vector<Material> materials;  ///< one per object
  Shading shading;
  int ground_object = 0;
  double background = 0.0;
  bool flat_normals = false;  ///< use face normals instead of interpolating `normals`
};

/// Exact surface sample of one ray.
struct SurfaceHit {
  int face = -1;       ///< -1: nothing hit
  double depth = 0.0;  ///< camera z
  Vec3 p_in_world = Vec3::Zero();
  Vec3 outward_normal = Vec3::Zero();  ///< interpolated vertex normal, unit
  bool back_side = false;  ///< the camera sees the side opposite to the face's winding normal
};

/// Outputs of one view.
struct ViewRender {
  ImageF rgb;
  ImageF depth;
  ImageF normal;
  ImageU8 object_mask;
};

enum class ColorPass { kRender, kSkip };

/// Renders one camera: colour with supersample² samples per pixel (unless skipped: rgb stays
/// empty, materials are not used), depth/normal/mask at centres. Threads over tiles and rows;
/// every output pixel is written by one task.
ViewRender render_view(const RenderScene& scene, const Camera& camera, int supersample, int threads,
                       ColorPass color = ColorPass::kRender);

/// Colour of a surface point with the given interpolated outward normal.
Vec3 surface_color(const RenderScene& scene, int face, const Vec3& p_in_world,
                   const Vec3& outward_normal);

/// Unit outward normal at p (on or near the plane of `face`), interpolated from its vertex normals.
Vec3 interpolated_normal(const RenderScene& scene, int face, const Vec3& p_in_world);

}  // namespace mvgsr::synth_detail
