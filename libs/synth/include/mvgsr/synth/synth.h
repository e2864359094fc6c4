#pragma once
/// Synthetic object-centric scenes with exact ground truth, for tests and benchmarks of the
/// reconstruction chain.
///
/// The scene is a fixed set of procedural objects (a bowl with inner and outer walls, an upright
/// torus, a thin pole, a thin fin, a notched box, a sphere) standing on a textured square ground
/// plane, all triangle meshes built parametrically. Every view is rendered on the CPU by a z-buffer
/// rasterizer whose visible triangle is then intersected exactly with the pixel ray in double
/// precision, so depth, normals and masks are exact at pixel centres (not approximations of a
/// blurred render). Colour is a procedural 3D texture evaluated at the surface point times a
/// view-independent Lambertian shading (one directional light + ambient, no shadows), averaged over
/// `supersample`² samples per pixel.
///
/// Frame: world z is up, the ground plane is z = `SynthScene::ground_z`, the objects lie roughly
/// inside the unit sphere around the origin. Cameras follow docs/conventions.md (OpenCV axes,
/// continuous pixel coordinates with pixel (x, y) centred at (x + 0.5, y + 0.5)).
///
/// Output is a pure function of the options: the random stream is std::mt19937_64 with a
/// hand-written conversion to doubles (std::uniform_real_distribution is implementation-defined),
/// and every pixel is written by exactly one task, so the thread count never changes a bit.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"

namespace mvgsr {

/// What to generate. Defaults give a 32-view 256×192 scene in well under a second per core.
struct SynthOptions {
  /// Seed of every random choice (object placement, sizes, colours, cameras, sparse points).
  std::uint64_t seed = 1;
  /// Number of views, 2..9999 (names are 4-digit indices).
  int num_views = 32;
  /// Image size in pixels, each 16..8192.
  int width = 256;
  int height = 192;
  /// Focal length in units of the image width: fx = fy = focal_scale × width; 0.2..10.
  /// 1.1 gives a 49° horizontal field of view that frames the objects from camera_distance 3.
  double focal_scale = 1.1;
  /// Distance of the camera centres from the origin, world units (the objects lie within about
  /// 1.05 of it); 1.2..100. Each camera jitters it by ±3 %.
  double camera_distance = 3.0;
  /// Camera elevation above the ground plane's horizon, degrees; 1 <= min <= max <= 85.
  double min_elevation_deg = 15.0;
  double max_elevation_deg = 60.0;
  /// Anti-aliasing samples per pixel and axis for the RGB images (supersample² per pixel); 1..8.
  /// Depth, normals and masks are always taken at the pixel centre.
  int supersample = 2;
  /// Number of points sampled on the surfaces (area-uniform) before the visibility filter; the
  /// scene keeps those seen in at least 2 views. 0..10'000'000.
  int sparse_points = 4000;
  /// Grey level 0..1 of the RGB background where no surface is hit.
  double background = 0.0;
  /// Worker threads: 0 = all hardware threads. Never changes the output.
  int threads = 0;

  /// Errors: kInvalidArgument naming the first field out of range.
  [[nodiscard]] Result<void> validate() const;
};

/// What an object is; the ground plane is an object too (it is not in the object masks).
enum class SynthShape { kGround, kBowl, kTorus, kPole, kFin, kNotchedBox, kSphere };

/// Where one object lies in `SynthScene::mesh`, and its placement.
struct SynthObject {
  SynthShape shape = SynthShape::kGround;
  std::string name;    ///< "ground", "bowl", "torus", "pole", "fin", "notched_box", "sphere"
  int first_face = 0;  ///< its faces are mesh.faces[first_face, first_face + face_count)
  int face_count = 0;
  Vec3 base_in_world = Vec3::Zero();   ///< centre of its footprint on the ground (axis of the bowl)
  Vec3 axis_in_world = Vec3::UnitZ();  ///< symmetry axis (bowl, pole, sphere: up; torus: its axis)
  double radius = 0.0;                 ///< footprint radius around base_in_world (horizontal bound)
  double height = 0.0;                 ///< top above the ground plane
};

/// Relative depth tolerance of the sparse-point visibility test: a point is seen in a view when it
/// projects inside the image, its triangle faces the camera, and the depth map at the pixel that
/// contains the projection differs from the point's camera z by at most this fraction of it.
inline constexpr double kSynthVisibilityTolerance = 0.005;

/// A sparse point seen in at least two views (COLMAP points3D with tracks).
struct SynthPoint {
  Vec3 xyz;               ///< world position, exactly on the mesh surface
  Eigen::Vector3f color;  ///< shaded texture colour at xyz, 0..1 RGB (as in the images)
  /// (view index, continuous pixel coordinates of the projection) for every view that sees it.
  std::vector<std::pair<int, Eigen::Vector2d>> observations;
};

/// A generated scene. All per-view vectors have num_views entries, in view order.
struct SynthScene {
  /// Every surface in world coordinates: per-vertex outward normals and colours (the texture at
  /// the vertex, shaded). Faces wind counter-clockwise seen from outside; the objects are closed,
  /// the ground plane is an open square seen from above.
  TriangleMesh mesh;
  std::vector<SynthObject> objects;  ///< objects[0] is the ground plane
  double ground_z = 0.0;  ///< the ground plane is z = ground_z, |x|, |y| <= ground_half_size
  double ground_half_size = 0.0;
  Vec3 light_dir_in_world = Vec3::UnitZ();  ///< unit vector towards the directional light

  std::vector<Camera> cameras;
  std::vector<std::string> names;  ///< "0000", "0001", …
  std::vector<ImageF> images;      ///< RGB 0..1, supersampled
  /// One channel: camera z of the surface at the pixel centre; 0 where the ray hits nothing.
  std::vector<ImageF> depth;
  /// Three channels: world-space unit normal at the pixel centre, interpolated from the vertex
  /// normals (smooth on curved objects, flat on boxes and plates) and flipped to the camera's side
  /// of the hit triangle; 0 where the ray hits nothing.
  std::vector<ImageF> normals;
  /// One channel: 255 where an object (not the ground) is visible at the pixel centre, else 0.
  std::vector<ImageU8> object_masks;
  std::vector<SynthPoint> points;
};

/// Generates the scene. Errors: kInvalidArgument from options.validate().
[[nodiscard]] Result<SynthScene> generate_synth(const SynthOptions& options);

/// Depth and normal maps of a mesh seen by one camera.
struct MeshDepthMaps {
  ImageF depth;    ///< one channel: camera z at pixel centres, 0 where no triangle is hit
  ImageF normals;  ///< three channels: world unit normals facing the camera, 0 where none
};

/// Renders any triangle mesh the way generate_synth renders its ground truth: z-buffer
/// visibility, depth from the exact ray–triangle intersection at each pixel centre, triangles
/// two-sided and clipped at camera z = 0.05. Normals are the interpolated vertex normals when
/// mesh.normals is vertex-sized, the face normals when it is empty. Useful for ground-truth depth
/// in other cameras, or for the depth of a reconstructed mesh.
/// Errors: kInvalidArgument for invalid intrinsics, normals neither empty nor vertex-sized, or a
/// face index out of range.
[[nodiscard]] Result<MeshDepthMaps> render_mesh_depth(const TriangleMesh& mesh,
                                                      const Camera& camera, int threads = 0);

/// HSV (h in [0, 1), wrapping; s, v in [0, 1]) to RGB in [0, 1].
[[nodiscard]] Vec3 hsv_to_rgb(double h, double s, double v);

/// Name of a shape ("bowl", …) as used in SynthObject::name.
[[nodiscard]] const char* to_string(SynthShape shape);

}  // namespace mvgsr
