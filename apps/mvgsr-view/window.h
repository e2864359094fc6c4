#pragma once
// The interactive window of mvgsr-view (GLFW + Dear ImGui over libs/view).
#include <filesystem>
#include <string>

#include "mvgsr/core/result.h"

namespace mvgsr::view {

struct WindowOptions {
  std::filesystem::path target;
  std::filesystem::path scene_run;
  int width = 1280, height = 720;
  std::string path = "auto";  ///< auto | gl | cpu
  std::string mode = "rgb";
  bool watch = false;                ///< follow the run: reload models, plot progress.jsonl
  int frames = 0;                    ///< > 0: exit after this many frames (smoke tests)
  std::filesystem::path screenshot;  ///< with frames: the last frame (with the HUD) as PNG
  int view = -1;                     ///< start at this training view
  int threads = 0;
};

[[nodiscard]] Result<void> run_window(const WindowOptions& options);

}  // namespace mvgsr::view
