#include "mvgsr/tools/cli.h"

#include "mvgsr/core/run_dir.h"

namespace mvgsr::tools {

void add_common_flags(CLI::App& app, CommonFlags& flags) {
  app.set_version_flag("--version", std::string(mvgsr_version()));
  app.add_flag("-q,--quiet", flags.quiet, "Only print errors");
  app.add_flag("-v,--verbose", flags.verbose, "Print debug messages");
  app.add_option("--progress", flags.progress,
                 "Progress display: auto (bar on a TTY), bar, lines, none")
      ->check(CLI::IsMember({"auto", "bar", "lines", "none"}));
  app.set_config("--config", "", "Read options from a TOML/INI file");
}

CLI::Option* add_threads_option(CLI::App& app, int& threads, const std::string& what) {
  return app
      .add_option("-j,--threads", threads, what + " (0: OMP_NUM_THREADS when set, else all cores)")
      ->check(CLI::NonNegativeNumber);
}

CLI::Option* add_on_off_flag(CLI::App& app, const std::string& name, bool& variable,
                             const std::string& help) {
  return app.add_flag("--" + name + ",!--no-" + name, variable, help)
      ->default_str(variable ? "true" : "false");
}

int run_cli(CLI::App& app, int argc, char** argv, CommonFlags& flags,
            const std::function<Result<void>(const ToolContext&)>& body) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  log::set_level(flags.quiet     ? log::Level::kError
                 : flags.verbose ? log::Level::kDebug
                                 : log::Level::kInfo);
  ToolContext ctx;
  ctx.tool = app.get_name();
  ctx.argv.assign(argv, argv + argc);
  using Style = ProgressOptions::Style;
  ctx.progress_style = flags.progress == "bar"     ? Style::kBar
                       : flags.progress == "lines" ? Style::kLines
                       : flags.progress == "none"  ? Style::kSilent
                                                   : Style::kAuto;
  Result<void> r = fail(ErrorCode::kInternal, "not run");
  try {
    r = body(ctx);
  } catch (const std::exception& e) {  // a dependency threw past its adapter: still exit cleanly
    r = fail(ErrorCode::kInternal, std::string("unexpected exception: ") + e.what());
  }
  if (!r) {
    std::fprintf(stderr, "%s: error: %s\n", ctx.tool.c_str(), r.error().what().c_str());
    return 1;
  }
  return 0;
}

}  // namespace mvgsr::tools
