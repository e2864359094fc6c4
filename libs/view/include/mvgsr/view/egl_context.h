#pragma once
/// A headless OpenGL 4.5 core context through surfaceless EGL (Mesa: llvmpipe on CPUs, the GPU
/// driver where there is one). Rendering goes into framebuffer objects (gl.h RenderTarget).

#include <memory>

#include "mvgsr/core/result.h"

namespace mvgsr::view {

class EglContext {
 public:
  /// Creates a context and makes it current on this thread. Errors: kUnsupported when the EGL
  /// platform, an OpenGL-capable config or a 4.5 core context is not available (the message says
  /// which, and what to install).
  [[nodiscard]] static Result<EglContext> create();
  EglContext(EglContext&&) noexcept;
  EglContext& operator=(EglContext&&) noexcept;
  ~EglContext();

 private:
  EglContext();
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace mvgsr::view
