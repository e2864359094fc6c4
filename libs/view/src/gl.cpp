#include "mvgsr/view/gl.h"

#include <fmt/core.h>

#include <vector>

namespace mvgsr::view {

namespace detail {
void delete_buffer(GLuint id) {
  glDeleteBuffers(1, &id);
}
void delete_texture(GLuint id) {
  glDeleteTextures(1, &id);
}
void delete_vertex_array(GLuint id) {
  glDeleteVertexArrays(1, &id);
}
void delete_framebuffer(GLuint id) {
  glDeleteFramebuffers(1, &id);
}
void delete_program(GLuint id) {
  glDeleteProgram(id);
}
}  // namespace detail

Buffer make_buffer() {
  GLuint id = 0;
  glCreateBuffers(1, &id);
  return Buffer(id);
}

VertexArray make_vertex_array() {
  GLuint id = 0;
  glCreateVertexArrays(1, &id);
  return VertexArray(id);
}

Texture make_texture(int width, int height, GLenum internal_format) {
  GLuint id = 0;
  glCreateTextures(GL_TEXTURE_2D, 1, &id);
  glTextureStorage2D(id, 1, internal_format, width, height);
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTextureParameteri(id, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  return Texture(id);
}

void upload(const Buffer& buffer, std::span<const std::byte> bytes, GLsizeiptr& capacity) {
  const auto size = static_cast<GLsizeiptr>(bytes.size());
  if (size > capacity || capacity == 0) {
    capacity = std::max<GLsizeiptr>(size, 16);
    glNamedBufferData(buffer.id(), capacity, nullptr, GL_DYNAMIC_DRAW);
  }
  if (size > 0) glNamedBufferSubData(buffer.id(), 0, size, bytes.data());
}

namespace {
std::string shader_log(GLuint id, bool program) {
  GLint len = 0;
  if (program)
    glGetProgramiv(id, GL_INFO_LOG_LENGTH, &len);
  else
    glGetShaderiv(id, GL_INFO_LOG_LENGTH, &len);
  std::string log(static_cast<std::size_t>(std::max(len, 1)), '\0');
  if (program)
    glGetProgramInfoLog(id, len, nullptr, log.data());
  else
    glGetShaderInfoLog(id, len, nullptr, log.data());
  while (!log.empty() && (log.back() == '\0' || log.back() == '\n')) log.pop_back();
  return log;
}
}  // namespace

Result<Program> link_program(std::string_view label, std::span<const ShaderSource> stages) {
  Program program(glCreateProgram());
  std::vector<GLuint> shaders;
  const auto cleanup = [&] {
    for (GLuint s : shaders) glDeleteShader(s);
  };
  for (const ShaderSource& st : stages) {
    const GLuint s = glCreateShader(st.stage);
    shaders.push_back(s);
    const char* src = st.source.data();
    const auto len = static_cast<GLint>(st.source.size());
    glShaderSource(s, 1, &src, &len);
    glCompileShader(s);
    GLint okc = 0;
    glGetShaderiv(s, GL_COMPILE_STATUS, &okc);
    if (!okc) {
      const std::string log = shader_log(s, false);
      cleanup();
      return fail(ErrorCode::kInternal, fmt::format("{}: shader compile failed: {}", label, log));
    }
    glAttachShader(program.id(), s);
  }
  glLinkProgram(program.id());
  cleanup();
  GLint okl = 0;
  glGetProgramiv(program.id(), GL_LINK_STATUS, &okl);
  if (!okl)
    return fail(ErrorCode::kInternal,
                fmt::format("{}: link failed: {}", label, shader_log(program.id(), true)));
  return program;
}

Result<RenderTarget> RenderTarget::create(int width, int height) {
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384)
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("render target size {}x{} out of range", width, height));
  RenderTarget t;
  t.width_ = width;
  t.height_ = height;
  t.color_ = make_texture(width, height, GL_RGBA32F);
  t.depth_ = make_texture(width, height, GL_DEPTH_COMPONENT24);
  GLuint id = 0;
  glCreateFramebuffers(1, &id);
  t.fbo_ = Framebuffer(id);
  glNamedFramebufferTexture(id, GL_COLOR_ATTACHMENT0, t.color_.id(), 0);
  glNamedFramebufferTexture(id, GL_DEPTH_ATTACHMENT, t.depth_.id(), 0);
  const GLenum status = glCheckNamedFramebufferStatus(id, GL_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE)
    return fail(ErrorCode::kInternal, fmt::format("framebuffer incomplete (0x{:x})", status));
  return t;
}

void RenderTarget::bind() const {
  glBindFramebuffer(GL_FRAMEBUFFER, fbo_.id());
  glViewport(0, 0, width_, height_);
}

namespace {
ImageF read_rows_flipped(int width, int height, int channels) {
  std::vector<float> raw(static_cast<std::size_t>(width) * height * channels);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width, height, channels == 4 ? GL_RGBA : GL_RGB, GL_FLOAT, raw.data());
  ImageF img(width, height, channels);
  const std::size_t row = static_cast<std::size_t>(width) * channels;
  for (int y = 0; y < height; ++y)
    std::copy_n(raw.begin() + static_cast<std::ptrdiff_t>((height - 1 - y) * row), row,
                img.row(y).begin());
  return img;
}
}  // namespace

ImageF RenderTarget::read(int channels) const {
  glBindFramebuffer(GL_READ_FRAMEBUFFER, fbo_.id());
  glReadBuffer(GL_COLOR_ATTACHMENT0);
  return read_rows_flipped(width_, height_, channels);
}

ImageF read_framebuffer(int width, int height) {
  return read_rows_flipped(width, height, 3);
}

Result<void> check_gl(std::string_view where) {
  GLenum e = glGetError();
  if (e == GL_NO_ERROR) return ok();
  std::string codes;
  for (; e != GL_NO_ERROR; e = glGetError()) codes += fmt::format(" 0x{:x}", e);
  return fail(ErrorCode::kInternal, fmt::format("{}: OpenGL error{}", where, codes));
}

std::string gl_version_string() {
  const auto* s = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  return s ? s : "";
}
std::string gl_renderer_string() {
  const auto* s = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  return s ? s : "";
}

}  // namespace mvgsr::view
