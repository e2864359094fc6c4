#include "mvgsr/view/egl_context.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <fmt/core.h>

namespace mvgsr::view {

struct EglContext::State {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  ~State() {
    if (display == EGL_NO_DISPLAY) return;
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    if (context != EGL_NO_CONTEXT) eglDestroyContext(display, context);
    eglTerminate(display);
  }
};

EglContext::EglContext() : state_(std::make_unique<State>()) {}
EglContext::EglContext(EglContext&&) noexcept = default;
EglContext& EglContext::operator=(EglContext&&) noexcept = default;
EglContext::~EglContext() = default;

namespace {
constexpr const char* kHint =
    " (headless rendering needs Mesa's EGL: apt install libegl-mesa0 libgl1-mesa-dri)";
}

Result<EglContext> EglContext::create() {
  EglContext ctx;
  State& s = *ctx.state_;
  const auto get_platform_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (!get_platform_display)
    return fail(ErrorCode::kUnsupported,
                std::string("EGL has no eglGetPlatformDisplayEXT") + kHint);
  s.display = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  EGLint major = 0, minor = 0;
  if (s.display == EGL_NO_DISPLAY || !eglInitialize(s.display, &major, &minor)) {
    s.display = EGL_NO_DISPLAY;
    return fail(
        ErrorCode::kUnsupported,
        fmt::format("cannot open the surfaceless EGL display (0x{:x}){}", eglGetError(), kHint));
  }
  const EGLint config_attribs[] = {EGL_SURFACE_TYPE,
                                   EGL_PBUFFER_BIT,
                                   EGL_RENDERABLE_TYPE,
                                   EGL_OPENGL_BIT,
                                   EGL_RED_SIZE,
                                   8,
                                   EGL_GREEN_SIZE,
                                   8,
                                   EGL_BLUE_SIZE,
                                   8,
                                   EGL_ALPHA_SIZE,
                                   8,
                                   EGL_NONE};
  EGLConfig config = nullptr;
  EGLint n = 0;
  if (!eglChooseConfig(s.display, config_attribs, &config, 1, &n) || n < 1)
    return fail(ErrorCode::kUnsupported, std::string("no OpenGL-capable EGL config") + kHint);
  if (!eglBindAPI(EGL_OPENGL_API))
    return fail(ErrorCode::kUnsupported, std::string("EGL cannot bind the OpenGL API") + kHint);
  const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION,
                                    4,
                                    EGL_CONTEXT_MINOR_VERSION,
                                    5,
                                    EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                    EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                    EGL_NONE};
  s.context = eglCreateContext(s.display, config, EGL_NO_CONTEXT, context_attribs);
  if (s.context == EGL_NO_CONTEXT)
    return fail(
        ErrorCode::kUnsupported,
        fmt::format("no OpenGL 4.5 core context (EGL error 0x{:x}){}", eglGetError(), kHint));
  if (!eglMakeCurrent(s.display, EGL_NO_SURFACE, EGL_NO_SURFACE, s.context))
    return fail(
        ErrorCode::kUnsupported,
        fmt::format("eglMakeCurrent without a surface failed (0x{:x}){}", eglGetError(), kHint));
  return ctx;
}

}  // namespace mvgsr::view
