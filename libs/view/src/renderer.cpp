#include "mvgsr/view/renderer.h"

#include <fmt/core.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstring>

#include "mvgsr/splat/cpu_rasterizer.h"
#include "mvgsr/view/gl.h"
#include "mvgsr_view_shaders.h"

namespace mvgsr::view {

namespace {
using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

enum Binding : GLuint {
  kMeans = 0,
  kScales = 1,
  kQuats = 2,
  kOpacity = 3,
  kSh = 4,
  kTags = 5,
  kSplats = 6,
  kOrder = 7,
  kBindingCount = 8
};

/// Sorts `idx` (Gaussian indices) by `keys` ascending with a stable two-pass 16-bit LSD radix
/// sort; `tmp_*` are scratch of the same size.
void radix_sort(std::vector<std::uint32_t>& keys, std::vector<std::uint32_t>& idx,
                std::vector<std::uint32_t>& tmp_keys, std::vector<std::uint32_t>& tmp_idx) {
  const std::size_t n = keys.size();
  tmp_keys.resize(n);
  tmp_idx.resize(n);
  std::vector<std::uint32_t> count(65536);
  for (int pass = 0; pass < 2; ++pass) {
    const int shift = 16 * pass;
    std::fill(count.begin(), count.end(), 0u);
    for (std::size_t i = 0; i < n; ++i) ++count[(keys[i] >> shift) & 0xFFFFu];
    std::uint32_t sum = 0;
    for (auto& c : count) sum += std::exchange(c, sum);
    for (std::size_t i = 0; i < n; ++i) {
      const std::uint32_t pos = count[(keys[i] >> shift) & 0xFFFFu]++;
      tmp_keys[pos] = keys[i];
      tmp_idx[pos] = idx[i];
    }
    keys.swap(tmp_keys);
    idx.swap(tmp_idx);
  }
}

void set_matrix3(GLuint program, const char* name, const Mat3& m) {
  std::array<float, 9> v{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      v[static_cast<std::size_t>(3 * r + c)] = static_cast<float>(m(r, c));
  glProgramUniformMatrix3fv(program, glGetUniformLocation(program, name), 1, GL_TRUE, v.data());
}
void set_matrix4(GLuint program, const char* name, const Eigen::Matrix4f& m) {
  glProgramUniformMatrix4fv(program, glGetUniformLocation(program, name), 1, GL_FALSE, m.data());
}
GLint loc(GLuint program, const char* name) {
  return glGetUniformLocation(program, name);
}
}  // namespace

std::string_view to_string(RenderPath path) {
  return path == RenderPath::kGl ? "gl" : "cpu";
}

Result<RenderPath> parse_render_path(std::string_view name) {
  if (name == "gl") return RenderPath::kGl;
  if (name == "cpu") return RenderPath::kCpu;
  return fail(ErrorCode::kInvalidArgument,
              "unknown render path '" + std::string(name) + "' (gl, cpu)");
}

Eigen::Matrix4f clip_from_world(const Camera& camera, float n, float f) {
  const auto& k = camera.intrinsics;
  const double W = k.width, H = k.height;
  Mat4 P = Mat4::Zero();
  P(0, 0) = 2 * k.fx / W;
  P(0, 2) = 2 * k.cx / W - 1;
  P(1, 1) = -2 * k.fy / H;
  P(1, 2) = 1 - 2 * k.cy / H;
  P(2, 2) = (f + n) / (f - n);
  P(2, 3) = -2.0 * f * n / (f - n);
  P(3, 2) = 1;
  Mat4 V = Mat4::Identity();
  V.topLeftCorner<3, 3>() = camera.cam_from_world.R;
  V.topRightCorner<3, 1>() = camera.cam_from_world.t;
  return (P * V).cast<float>();
}

struct SceneRenderer::State {
  Program preprocess, splat, mesh, line, image;
  std::array<Buffer, kBindingCount> buffers;
  std::array<GLsizeiptr, kBindingCount> capacity{};
  VertexArray empty_vao;
  VertexArray mesh_vao;
  Buffer mesh_vbo, mesh_ebo;
  GLsizeiptr mesh_vbo_cap = 0, mesh_ebo_cap = 0;
  GLsizei mesh_indices = 0;
  VertexArray line_vao;
  Buffer line_vbo;
  GLsizeiptr line_cap = 0;
  GLsizei line_vertices = 0;
  Texture cpu_texture;
  int tex_w = 0, tex_h = 0;

  std::shared_ptr<const GaussianSet> model;
  GLint64 max_ssbo_bytes = 0;
  bool gl_ok = true;
  GaussianTags tags;
  splat::CpuRasterizer raster;
  splat::ForwardOutput fwd;
  GaussianSet mode_scratch;
  // What mode_scratch was built for: rebuilding it copies the whole model, so it is reused while
  // the model, tags, mode parameters and (for the camera-dependent modes) the pose are unchanged.
  std::uint64_t tags_generation = 0, scratch_generation = ~0ull;
  const GaussianSet* scratch_model = nullptr;
  ModeParams scratch_params;
  Rigid3 scratch_pose;
  bool scratch_used = false;
  std::vector<std::uint32_t> keys, order, tmp_keys, tmp_order;
};

SceneRenderer::SceneRenderer() : s_(std::make_unique<State>()) {}
SceneRenderer::SceneRenderer(SceneRenderer&&) noexcept = default;
SceneRenderer& SceneRenderer::operator=(SceneRenderer&&) noexcept = default;
SceneRenderer::~SceneRenderer() = default;

Result<SceneRenderer> SceneRenderer::create() {
  SceneRenderer r;
  State& s = *r.s_;
  {
    const std::array<ShaderSource, 1> st{{{GL_COMPUTE_SHADER, shaders::kSplatPreprocess}}};
    s.preprocess = MVGSR_TRY(link_program("splat_preprocess", st));
  }
  {
    const std::array<ShaderSource, 2> st{
        {{GL_VERTEX_SHADER, shaders::kSplatVertex}, {GL_FRAGMENT_SHADER, shaders::kSplatFragment}}};
    s.splat = MVGSR_TRY(link_program("splat", st));
  }
  {
    const std::array<ShaderSource, 2> st{
        {{GL_VERTEX_SHADER, shaders::kMeshVertex}, {GL_FRAGMENT_SHADER, shaders::kMeshFragment}}};
    s.mesh = MVGSR_TRY(link_program("mesh", st));
  }
  {
    const std::array<ShaderSource, 2> st{
        {{GL_VERTEX_SHADER, shaders::kLineVertex}, {GL_FRAGMENT_SHADER, shaders::kLineFragment}}};
    s.line = MVGSR_TRY(link_program("line", st));
  }
  {
    const std::array<ShaderSource, 2> st{
        {{GL_VERTEX_SHADER, shaders::kImageVertex}, {GL_FRAGMENT_SHADER, shaders::kImageFragment}}};
    s.image = MVGSR_TRY(link_program("image", st));
  }
  for (auto& b : s.buffers) b = make_buffer();
  s.empty_vao = make_vertex_array();
  s.mesh_vao = make_vertex_array();
  s.mesh_vbo = make_buffer();
  s.mesh_ebo = make_buffer();
  // Mesh: interleaved position, normal, colour (9 floats).
  glVertexArrayVertexBuffer(s.mesh_vao.id(), 0, s.mesh_vbo.id(), 0, 9 * sizeof(float));
  glVertexArrayElementBuffer(s.mesh_vao.id(), s.mesh_ebo.id());
  for (GLuint a = 0; a < 3; ++a) {
    glEnableVertexArrayAttrib(s.mesh_vao.id(), a);
    glVertexArrayAttribFormat(s.mesh_vao.id(), a, 3, GL_FLOAT, GL_FALSE, 3 * a * sizeof(float));
    glVertexArrayAttribBinding(s.mesh_vao.id(), a, 0);
  }
  s.line_vao = make_vertex_array();
  s.line_vbo = make_buffer();
  static_assert(sizeof(LineVertex) == 6 * sizeof(float));
  glVertexArrayVertexBuffer(s.line_vao.id(), 0, s.line_vbo.id(), 0, sizeof(LineVertex));
  for (GLuint a = 0; a < 2; ++a) {
    glEnableVertexArrayAttrib(s.line_vao.id(), a);
    glVertexArrayAttribFormat(s.line_vao.id(), a, 3, GL_FLOAT, GL_FALSE, 3 * a * sizeof(float));
    glVertexArrayAttribBinding(s.line_vao.id(), a, 0);
  }
  glGetInteger64v(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &s.max_ssbo_bytes);
  MVGSR_TRY_VOID(check_gl("creating the renderer"));
  return r;
}

void SceneRenderer::set_model(std::shared_ptr<const GaussianSet> model) {
  State& s = *s_;
  s.model = std::move(model);
  s.scratch_model = nullptr;  // a new model (possibly at the old address)
  const GaussianSet& m = *s.model;
  const auto largest =
      static_cast<GLint64>(sizeof(float) * std::max({m.sh.size(), 12 * m.size(), m.quats.size()}));
  s.gl_ok = largest <= s.max_ssbo_bytes;
  upload(s.buffers[kMeans], std::span<const float>(m.means), s.capacity[kMeans]);
  upload(s.buffers[kScales], std::span<const float>(m.log_scales), s.capacity[kScales]);
  upload(s.buffers[kQuats], std::span<const float>(m.quats), s.capacity[kQuats]);
  upload(s.buffers[kOpacity], std::span<const float>(m.opacity_logits), s.capacity[kOpacity]);
  upload(s.buffers[kSh], std::span<const float>(m.sh), s.capacity[kSh]);
  const std::vector<float> splats(12 * std::max<std::size_t>(m.size(), 1), 0.f);
  upload(s.buffers[kSplats], std::span<const float>(splats), s.capacity[kSplats]);
  GaussianTags tags;
  tags.reset(m.size());
  set_tags(tags);
}

const GaussianSet* SceneRenderer::model() const {
  return s_->model.get();
}
bool SceneRenderer::gl_path_available() const {
  return s_->gl_ok;
}

void SceneRenderer::set_tags(const GaussianTags& tags) {
  State& s = *s_;
  s.tags = tags;
  ++s.tags_generation;
  std::vector<float> padded = tags.values;
  if (padded.empty()) padded.assign(4, 0.f);
  upload(s.buffers[kTags], std::span<const float>(padded), s.capacity[kTags]);
}

void SceneRenderer::set_mesh(const TriangleMesh& mesh) {
  State& s = *s_;
  std::vector<float> v;
  v.reserve(mesh.vertices.size() * 9);
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3f n =
        mesh.normals.size() == mesh.vertices.size() ? mesh.normals[i] : Eigen::Vector3f(0, 0, 1);
    const Eigen::Vector3f c = mesh.colors.size() == mesh.vertices.size()
                                  ? mesh.colors[i]
                                  : Eigen::Vector3f(0.75f, 0.75f, 0.75f);
    for (const auto* p : {&mesh.vertices[i], &n, &c}) v.insert(v.end(), p->data(), p->data() + 3);
  }
  std::vector<std::uint32_t> idx;
  idx.reserve(mesh.faces.size() * 3);
  for (const auto& f : mesh.faces)
    for (int k = 0; k < 3; ++k) idx.push_back(static_cast<std::uint32_t>(f[k]));
  upload(s.mesh_vbo, std::span<const float>(v), s.mesh_vbo_cap);
  upload(s.mesh_ebo, std::span<const std::uint32_t>(idx), s.mesh_ebo_cap);
  s.mesh_indices = static_cast<GLsizei>(idx.size());
}

void SceneRenderer::clear_mesh() {
  s_->mesh_indices = 0;
}

void SceneRenderer::set_lines(std::span<const LineVertex> segments) {
  State& s = *s_;
  upload(s.line_vbo, std::span<const LineVertex>(segments), s.line_cap);
  s.line_vertices = static_cast<GLsizei>(segments.size());
}

Result<FrameStats> SceneRenderer::render(const Camera& camera, const FrameSettings& fs) {
  State& s = *s_;
  const auto t0 = Clock::now();
  FrameStats stats;
  const auto& k = camera.intrinsics;
  const int W = k.width, H = k.height;
  glViewport(0, 0, W, H);
  glClearColor(fs.background.x(), fs.background.y(), fs.background.z(), 0.f);
  glClearDepth(1.0);
  glDepthMask(GL_TRUE);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glDisable(GL_CULL_FACE);
  const Eigen::Matrix4f clip = clip_from_world(camera, fs.near_plane, fs.far_plane);
  const GaussianSet* model = s.model.get();
  const bool splats = fs.show_splats && model != nullptr && model->size() > 0;
  const int degree =
      model ? (fs.sh_degree < 0 ? model->sh_degree : std::min(fs.sh_degree, model->sh_degree)) : 0;

  if (splats && fs.path == RenderPath::kCpu) {
    const auto ts = Clock::now();
    splat::RenderOptions ro;
    ro.background = fs.background;
    ro.near_plane = fs.near_plane;
    ro.threads = fs.cpu_threads;
    ro.geometry = false;
    const bool camera_dependent =
        fs.mode.mode == RenderMode::kDepth || fs.mode.mode == RenderMode::kNormal;
    const auto same_params = [](const ModeParams& a, const ModeParams& b) {
      return a.mode == b.mode && a.depth_near == b.depth_near && a.depth_far == b.depth_far &&
             a.size_lo == b.size_lo && a.size_hi == b.size_hi &&
             a.contribution_cap == b.contribution_cap && a.show_selection == b.show_selection;
    };
    const bool cached = s.scratch_model == model && s.scratch_generation == s.tags_generation &&
                        same_params(s.scratch_params, fs.mode) &&
                        (!camera_dependent || (s.scratch_pose.R == camera.cam_from_world.R &&
                                               s.scratch_pose.t == camera.cam_from_world.t));
    if (!cached) {
      s.scratch_used = mode_model(*model, camera, fs.mode, s.tags, s.mode_scratch);
      s.scratch_model = model;
      s.scratch_generation = s.tags_generation;
      s.scratch_params = fs.mode;
      s.scratch_pose = camera.cam_from_world;
    }
    const bool modified = s.scratch_used;
    ro.sh_degree = modified ? std::min(degree, s.mode_scratch.sh_degree) : degree;
    MVGSR_TRY_VOID(s.raster.forward(modified ? s.mode_scratch : *model, camera, ro, s.fwd));
    stats.drawn = s.fwd.counters.visible;
    if (s.tex_w != W || s.tex_h != H || !s.cpu_texture) {
      s.cpu_texture = make_texture(W, H, GL_RGBA32F);
      glTextureParameteri(s.cpu_texture.id(), GL_TEXTURE_MIN_FILTER, GL_NEAREST);
      glTextureParameteri(s.cpu_texture.id(), GL_TEXTURE_MAG_FILTER, GL_NEAREST);
      s.tex_w = W;
      s.tex_h = H;
    }
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage2D(s.cpu_texture.id(), 0, 0, 0, W, H, GL_RGB, GL_FLOAT,
                        s.fwd.rgb.data().data());
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
    glUseProgram(s.image.id());
    glBindTextureUnit(0, s.cpu_texture.id());
    glUniform1i(loc(s.image.id(), "u_image"), 0);
    glBindVertexArray(s.empty_vao.id());
    glDrawArrays(GL_TRIANGLES, 0, 3);
    stats.splat_ms = ms_since(ts);
  }

  // Meshes and lines, depth-tested.
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDisable(GL_BLEND);
  if (fs.show_mesh && s.mesh_indices > 0) {
    glUseProgram(s.mesh.id());
    set_matrix4(s.mesh.id(), "u_clip_from_world", clip);
    set_matrix3(s.mesh.id(), "u_R", camera.cam_from_world.R);
    glUniform1i(loc(s.mesh.id(), "u_shaded"), fs.shade_mesh ? 1 : 0);
    glUniform1i(loc(s.mesh.id(), "u_vertex_colours"), fs.mesh_vertex_colours ? 1 : 0);
    glBindVertexArray(s.mesh_vao.id());
    glDrawElements(GL_TRIANGLES, s.mesh_indices, GL_UNSIGNED_INT, nullptr);
  }
  if (fs.show_lines && s.line_vertices > 0) {
    glUseProgram(s.line.id());
    set_matrix4(s.line.id(), "u_clip_from_world", clip);
    glBindVertexArray(s.line_vao.id());
    glDrawArrays(GL_LINES, 0, s.line_vertices);
  }

  if (splats && fs.path == RenderPath::kGl) {
    if (!s.gl_ok)
      return fail(ErrorCode::kUnsupported,
                  fmt::format("the GL path cannot hold {} Gaussians at SH degree {} (shader "
                              "storage blocks are limited to {} MB here); use the CPU path",
                              model->size(), model->sh_degree, s.max_ssbo_bytes >> 20));
    const auto ts = Clock::now();
    const auto n = static_cast<GLuint>(model->size());
    const GLuint p = s.preprocess.id();
    glUseProgram(p);
    set_matrix3(p, "u_R", camera.cam_from_world.R);
    const Vec3 t = camera.cam_from_world.t, c = camera.center_in_world();
    glUniform1ui(loc(p, "u_count"), n);
    glUniform3f(loc(p, "u_t"), static_cast<float>(t.x()), static_cast<float>(t.y()),
                static_cast<float>(t.z()));
    glUniform3f(loc(p, "u_center"), static_cast<float>(c.x()), static_cast<float>(c.y()),
                static_cast<float>(c.z()));
    glUniform4f(loc(p, "u_intr"), static_cast<float>(k.fx), static_cast<float>(k.fy),
                static_cast<float>(k.cx), static_cast<float>(k.cy));
    glUniform2f(loc(p, "u_size"), static_cast<float>(W), static_cast<float>(H));
    glUniform4f(loc(p, "u_lim"), static_cast<float>((k.cx + 0.15 * W) / k.fx),
                static_cast<float>((W - k.cx + 0.15 * W) / k.fx),
                static_cast<float>((k.cy + 0.15 * H) / k.fy),
                static_cast<float>((H - k.cy + 0.15 * H) / k.fy));
    glUniform1f(loc(p, "u_near"), fs.near_plane);
    glUniform1i(loc(p, "u_sh_k"), model->coeffs());
    glUniform1i(loc(p, "u_sh_active"), sh_coeff_count(degree));
    glUniform1i(loc(p, "u_mode"), static_cast<int>(fs.mode.mode));
    glUniform2f(loc(p, "u_depth_range"), fs.mode.depth_near, fs.mode.depth_far);
    glUniform2f(loc(p, "u_size_range"), fs.mode.size_lo, fs.mode.size_hi);
    glUniform1f(loc(p, "u_contribution_cap"), fs.mode.contribution_cap);
    glUniform1i(loc(p, "u_show_selection"), fs.mode.show_selection ? 1 : 0);
    for (GLuint b = 0; b < kBindingCount; ++b)
      glBindBufferBase(GL_SHADER_STORAGE_BUFFER, b, s.buffers[b].id());
    glDispatchCompute((n + 127) / 128, 1, 1);

    // Back-to-front order of the Gaussians in front of the near plane (CPU radix sort on the
    // float bits of z, inverted for descending order), overlapping the compute dispatch.
    const Eigen::Matrix3f R = camera.cam_from_world.R.cast<float>();
    const float tz = static_cast<float>(t.z());
    s.keys.clear();
    s.order.clear();
    for (GLuint i = 0; i < n; ++i) {
      const float z = R(2, 0) * model->means[3 * i] + R(2, 1) * model->means[3 * i + 1] +
                      R(2, 2) * model->means[3 * i + 2] + tz;
      if (!(z > fs.near_plane)) continue;
      std::uint32_t bits = 0;
      std::memcpy(&bits, &z, sizeof bits);
      s.keys.push_back(~bits);
      s.order.push_back(i);
    }
    radix_sort(s.keys, s.order, s.tmp_keys, s.tmp_order);
    stats.drawn = s.order.size();
    if (s.order.empty()) s.order.push_back(0);
    upload(s.buffers[kOrder], std::span<const std::uint32_t>(s.order), s.capacity[kOrder]);
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);

    glEnable(GL_BLEND);
    glBlendFuncSeparate(GL_ONE, GL_ONE_MINUS_SRC_ALPHA, GL_ONE, GL_ONE_MINUS_SRC_ALPHA);
    glDepthMask(GL_FALSE);
    glUseProgram(s.splat.id());
    glUniform2f(loc(s.splat.id(), "u_size"), static_cast<float>(W), static_cast<float>(H));
    const float nf = fs.near_plane, ff = fs.far_plane;
    glUniform2f(loc(s.splat.id(), "u_depth_map"), (ff + nf) / (ff - nf), 2 * ff * nf / (ff - nf));
    glBindVertexArray(s.empty_vao.id());
    if (stats.drawn > 0)
      glDrawArraysInstanced(GL_TRIANGLE_STRIP, 0, 4, static_cast<GLsizei>(stats.drawn));
    glDepthMask(GL_TRUE);
    glDisable(GL_BLEND);
    glFinish();
    stats.splat_ms = ms_since(ts);
  }
  glFinish();
  MVGSR_TRY_VOID(check_gl("rendering a frame"));
  stats.total_ms = ms_since(t0);
  return stats;
}

}  // namespace mvgsr::view
