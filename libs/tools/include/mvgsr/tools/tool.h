#pragma once
/// What every stage tool gets from its `main`: argv for the manifest and the progress settings.

#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "mvgsr/core/progress.h"

namespace mvgsr::tools {

struct ToolContext {
  std::string tool;               ///< "mvgsr-import"
  std::vector<std::string> argv;  ///< recorded in the manifest
  ProgressOptions::Style progress_style = ProgressOptions::Style::kAuto;
};

/// Runs `body()` (returning a Result); when it fails and `root` did not exist before, removes
/// `root` again, so a failed tool leaves nothing behind — not even an empty run dir.
template <typename Body>
auto remove_new_dir_on_failure(const std::filesystem::path& root, Body&& body) {
  std::error_code ec;
  const bool created = !std::filesystem::exists(root, ec);
  auto r = body();
  if (!r && created) std::filesystem::remove_all(root, ec);
  return r;
}

}  // namespace mvgsr::tools
