#pragma once
/// Thin RAII over OpenGL 4.5 core objects. Functions come from GLVND's libOpenGL (core entry
/// points are exported there, so no loader is needed); a context must be current — an EGL one
/// (egl_context.h) or a GLFW window's. Handles are move-only values and delete their object when
/// they go out of scope; they must die while their context is current.

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <span>
#include <string>
#include <string_view>
#include <utility>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"

namespace mvgsr::view {

/// A GL object name with the function that deletes it.
template <void (*Delete)(GLuint)>
class GlHandle {
 public:
  GlHandle() = default;
  explicit GlHandle(GLuint id) : id_(id) {}
  ~GlHandle() { reset(); }
  GlHandle(const GlHandle&) = delete;
  GlHandle& operator=(const GlHandle&) = delete;
  GlHandle(GlHandle&& o) noexcept : id_(std::exchange(o.id_, 0)) {}
  GlHandle& operator=(GlHandle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, 0);
    }
    return *this;
  }
  [[nodiscard]] GLuint id() const { return id_; }
  [[nodiscard]] explicit operator bool() const { return id_ != 0; }
  void reset() {
    if (id_ != 0) Delete(id_);
    id_ = 0;
  }

 private:
  GLuint id_ = 0;
};

namespace detail {
void delete_buffer(GLuint id);
void delete_texture(GLuint id);
void delete_vertex_array(GLuint id);
void delete_framebuffer(GLuint id);
void delete_program(GLuint id);
}  // namespace detail

using Buffer = GlHandle<detail::delete_buffer>;
using Texture = GlHandle<detail::delete_texture>;
using VertexArray = GlHandle<detail::delete_vertex_array>;
using Framebuffer = GlHandle<detail::delete_framebuffer>;
using Program = GlHandle<detail::delete_program>;

[[nodiscard]] Buffer make_buffer();
[[nodiscard]] VertexArray make_vertex_array();
/// A 2D texture with storage `internal_format` (GL_RGBA32F, GL_RGBA8, …), linear filtering.
[[nodiscard]] Texture make_texture(int width, int height, GLenum internal_format);

/// Uploads `bytes` into `buffer` (glNamedBufferData; reallocates only when the size grows).
void upload(const Buffer& buffer, std::span<const std::byte> bytes, GLsizeiptr& capacity);
template <typename T>
void upload(const Buffer& buffer, std::span<const T> values, GLsizeiptr& capacity) {
  upload(buffer, std::as_bytes(values), capacity);
}

/// Links a program from (stage, source) pairs. `label` names it in errors ("splat program").
/// Errors: kInternal with the driver's compile or link log.
struct ShaderSource {
  GLenum stage;
  std::string_view source;
};
[[nodiscard]] Result<Program> link_program(std::string_view label,
                                           std::span<const ShaderSource> stages);

/// An offscreen target: RGBA32F colour (blending in float, as the CPU rasterizer does) and a
/// 24-bit depth buffer.
class RenderTarget {
 public:
  /// Errors: kInternal when the framebuffer is incomplete.
  [[nodiscard]] static Result<RenderTarget> create(int width, int height);
  [[nodiscard]] int width() const { return width_; }
  [[nodiscard]] int height() const { return height_; }
  void bind() const;
  [[nodiscard]] GLuint framebuffer() const { return fbo_.id(); }
  /// Reads the colour attachment back: RGB (3 channels) or RGBA (4), rows top to bottom.
  [[nodiscard]] ImageF read(int channels = 3) const;

 private:
  int width_ = 0, height_ = 0;
  Framebuffer fbo_;
  Texture color_;
  Texture depth_;
};

/// Reads the currently bound framebuffer (default framebuffer's back buffer in a window) as RGB
/// float 0..1, rows top to bottom.
[[nodiscard]] ImageF read_framebuffer(int width, int height);

/// Collects glGetError codes; returns kInternal naming `where` when any is set.
[[nodiscard]] Result<void> check_gl(std::string_view where);

/// "4.5 (Core Profile) Mesa 22.3.6" and "llvmpipe (LLVM 15.0.6, 256 bits)".
[[nodiscard]] std::string gl_version_string();
[[nodiscard]] std::string gl_renderer_string();

}  // namespace mvgsr::view
