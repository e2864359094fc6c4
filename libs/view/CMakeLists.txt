# The viewer's renderer (OpenGL 4.5 core): GL splats (compute preprocess + sorted instanced quads),
# the CPU rasterizer's image as a texture, meshes and lines; a surfaceless EGL context for headless
# screenshots; run-dir watching. GLFW and Dear ImGui stay in apps/mvgsr-view.
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
mvgsr_add_library(view DEPS mvgsr::tools OpenGL::OpenGL OpenGL::EGL)
# Shaders from shaders/ are compiled into the library (no install-relative paths at run time).
file(GLOB shader_files CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/shaders/*.glsl)
set(embedded ${CMAKE_CURRENT_BINARY_DIR}/generated/mvgsr_view_shaders.h)
add_custom_command(
  OUTPUT ${embedded}
  COMMAND ${CMAKE_COMMAND} -DOUT=${embedded} -DSHADERS="${shader_files}"
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedShaders.cmake
  DEPENDS ${shader_files} ${PROJECT_SOURCE_DIR}/cmake/EmbedShaders.cmake
  COMMENT "Embedding shaders")
target_sources(mvgsr_view PRIVATE ${embedded})
target_include_directories(mvgsr_view PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
