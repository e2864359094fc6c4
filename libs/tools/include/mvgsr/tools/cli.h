#pragma once
/// Shared CLI plumbing for the apps: common flags (--quiet, --verbose, --progress), logger
/// setup, and the mapping of a Result to the exit code (0 ok, 1 runtime error; CLI11's own code
/// for usage errors).

#include <CLI/CLI.hpp>
#include <functional>
#include <string>

#include "mvgsr/core/log.h"
#include "mvgsr/core/result.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

struct CommonFlags {
  bool quiet = false;
  bool verbose = false;
  std::string progress = "auto";  ///< auto | bar | lines | none
};

/// Adds --quiet/--verbose/--progress and --version to `app`.
void add_common_flags(CLI::App& app, CommonFlags& flags);

/// Adds -j/--threads (0: OMP_NUM_THREADS when set, else all cores) bound to `threads`.
CLI::Option* add_threads_option(CLI::App& app, int& threads, const std::string& what = "Threads");

/// Adds the flag pair --name / --no-name bound to `variable`; its help shows the variable's current
/// value as the default.
CLI::Option* add_on_off_flag(CLI::App& app, const std::string& name, bool& variable,
                             const std::string& help);

/// Parses argv, configures logging, then calls `body(ctx)`; prints "<tool>: error: <what>" and
/// returns 1 on failure.
int run_cli(CLI::App& app, int argc, char** argv, CommonFlags& flags,
            const std::function<Result<void>(const ToolContext&)>& body);

}  // namespace mvgsr::tools
