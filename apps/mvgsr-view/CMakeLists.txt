# mvgsr-view: the GLFW + Dear ImGui window (window.cpp) and the headless EGL mode (main.cpp),
# both over libs/view's renderer. Debian's libimgui-dev is a static library with the GLFW and
# OpenGL3 backends inside (pkg-config imgui, which adds -lstb).
find_package(PkgConfig REQUIRED)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
find_package(glfw3 3.3 REQUIRED)
add_executable(mvgsr-view main.cpp window.cpp)
target_link_libraries(mvgsr-view PRIVATE mvgsr::options mvgsr::view PkgConfig::IMGUI glfw)
set_target_properties(mvgsr-view PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
