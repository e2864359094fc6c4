#pragma once
/// What every stage tool gets from its `main`: argv for the manifest and the progress settings.

#include <string>
#include <vector>

#include "mvgsr/core/progress.h"

namespace mvgsr::tools {

struct ToolContext {
  std::string tool;               ///< "mvgsr-import"
  std::vector<std::string> argv;  ///< recorded in the manifest
  ProgressOptions::Style progress_style = ProgressOptions::Style::kAuto;
};

}  // namespace mvgsr::tools
