#pragma once
/// The viewer's renderer, shared by the window and the headless screenshots (same code, any
/// current OpenGL 4.5 core context). Two paths draw the Gaussians:
/// - kGl: a compute shader projects every Gaussian (the CPU rasterizer's rules), the CPU sorts the
///   visible ones by camera z, and sorted instanced quads are alpha-blended back to front in float;
/// - kCpu: the CPU rasterizer renders the frame (tiles, SIMD, threads) and it is shown as a
///   texture, exactly.
/// Both give the rasterizer's image up to blending order ties and the T < 1e-4 stop, which only
/// the CPU path has. Meshes and lines (camera frustums, the crop box) are drawn with depth testing
/// in either path (the CPU path's splats have no depth, so meshes are drawn over them).

#include <Eigen/Core>
#include <memory>
#include <span>
#include <vector>

#include "mvgsr/core/result.h"
#include "mvgsr/geometry/camera.h"
#include "mvgsr/geometry/mesh.h"
#include "mvgsr/view/modes.h"

namespace mvgsr::view {

enum class RenderPath { kGl, kCpu };
[[nodiscard]] std::string_view to_string(RenderPath path);
/// "gl" or "cpu".
[[nodiscard]] Result<RenderPath> parse_render_path(std::string_view name);

struct LineVertex {
  Eigen::Vector3f position;
  Eigen::Vector3f colour;
};

struct FrameSettings {
  RenderPath path = RenderPath::kCpu;
  ModeParams mode;
  Eigen::Vector3f background = Eigen::Vector3f::Zero();
  int sh_degree = -1;  ///< −1 = the model's
  bool show_splats = true;
  bool show_mesh = false;
  bool shade_mesh = true;
  bool mesh_vertex_colours = true;  ///< false: light grey (judge the geometry)
  bool show_lines = true;
  float near_plane = 0.2f;  ///< Gaussians at or below this camera z are culled (rasterizer rule)
  float far_plane = 1000.f;
  int cpu_threads = 0;
};

struct FrameStats {
  double total_ms = 0;    ///< CPU wall time of render() including glFinish
  double splat_ms = 0;    ///< GL: preprocess + sort + draw; CPU: rasterizer forward + upload
  std::size_t drawn = 0;  ///< Gaussians drawn (GL: sorted visible; CPU: rasterizer's visible)
};

/// The 4×4 matrix from world to GL clip space for `camera` (OpenCV camera axes, pixel centres at
/// +0.5, image row 0 at the top of the framebuffer).
[[nodiscard]] Eigen::Matrix4f clip_from_world(const Camera& camera, float near_plane,
                                              float far_plane);

class SceneRenderer {
 public:
  /// Compiles the shaders. A 4.5 core context must be current. Errors: kInternal with the driver
  /// log.
  [[nodiscard]] static Result<SceneRenderer> create();
  SceneRenderer(SceneRenderer&&) noexcept;
  SceneRenderer& operator=(SceneRenderer&&) noexcept;
  ~SceneRenderer();

  /// Uploads a model (replacing the previous one) and resets its tags.
  void set_model(std::shared_ptr<const GaussianSet> model);
  [[nodiscard]] const GaussianSet* model() const;
  /// False when a buffer of the current model exceeds GL_MAX_SHADER_STORAGE_BLOCK_SIZE (the GL
  /// path cannot draw it; render() with kGl then fails and choose_path() takes the CPU path).
  [[nodiscard]] bool gl_path_available() const;
  /// Per-Gaussian tags (modes.h); size must match the model.
  void set_tags(const GaussianTags& tags);
  void set_mesh(const TriangleMesh& mesh);
  void clear_mesh();
  void set_lines(std::span<const LineVertex> segments);  ///< pairs of vertices

  /// Renders into the currently bound framebuffer, whose size must be the camera's image size.
  [[nodiscard]] Result<FrameStats> render(const Camera& camera, const FrameSettings& settings);

 private:
  SceneRenderer();
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace mvgsr::view
