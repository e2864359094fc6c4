#pragma once
/// What every stage tool gets from its `main`: argv for the manifest and the progress settings.

#include <filesystem>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "mvgsr/core/progress.h"
#include "mvgsr/core/result.h"
#include "mvgsr/core/run_dir.h"

namespace mvgsr::tools {

struct ToolContext {
  std::string tool;               ///< "mvgsr-import"
  std::vector<std::string> argv;  ///< recorded in the manifest
  ProgressOptions::Style progress_style = ProgressOptions::Style::kAuto;
};

/// Runs `body()` (returning a Result); when it fails and `root` did not exist before, removes
/// `root` again, so a failed tool leaves nothing behind — not even an empty run dir — unless
/// `keep()` says its contents are worth keeping (mvgsr run's finished stages).
template <typename Body, typename Keep>
auto remove_new_dir_on_failure(const std::filesystem::path& root, Body&& body, Keep&& keep) {
  std::error_code ec;
  const bool created = !std::filesystem::exists(root, ec);
  auto r = body();
  if (!r && created && !keep()) std::filesystem::remove_all(root, ec);
  return r;
}
template <typename Body>
auto remove_new_dir_on_failure(const std::filesystem::path& root, Body&& body) {
  return remove_new_dir_on_failure(root, std::forward<Body>(body), [] { return false; });
}

/// The model a stage reads: `model` when given, else `<run>/<model_stage>/point_cloud.ply`.
inline std::filesystem::path model_path(const RunDir& run, const std::filesystem::path& model,
                                        const std::string& model_stage) {
  return model.empty() ? run.stage_dir(model_stage) / "point_cloud.ply" : model;
}

/// Checks the folders of a stage that reads a model and writes `out_stage`: a run dir is given,
/// the output is one plain folder name inside it (not absolute, no '/', not '.' or '..'), not
/// scene/, does not replace the model's folder, holds no model of its own (train/, coarse/:
/// <out_stage>/point_cloud.ply) and no other tool's outputs (a manifest whose "tool" is not
/// `tool`: the folder is replaced as a whole, so `mvgsr-mesh --stage masks` would delete the
/// masks). `what` names the output in the error ("the mesh"), `flag` the option that sets
/// `out_stage`.
inline Result<void> validate_stage_folders(const std::filesystem::path& run_dir,
                                           const std::string& out_stage,
                                           const std::string& model_stage,
                                           const std::filesystem::path& model,
                                           const std::string& what, const std::string& tool,
                                           const std::string& flag = "--stage") {
  if (run_dir.empty()) return fail(ErrorCode::kInvalidArgument, "no run directory given");
  if (out_stage.empty() || out_stage == "scene")
    return fail(ErrorCode::kInvalidArgument, flag + " must not be empty or 'scene'");
  if (out_stage == "." || out_stage == ".." || out_stage.find('/') != std::string::npos)
    return fail(ErrorCode::kInvalidArgument,
                flag + " '" + out_stage +
                    "' must be a folder name inside the run dir (no '/', not '.' or '..')");
  if (model.empty() && out_stage == model_stage)
    return fail(ErrorCode::kInvalidArgument,
                flag + " must differ from --model-stage (" + what + " would replace the model)");
  std::error_code ec;
  const std::filesystem::path model_there = run_dir / out_stage / "point_cloud.ply";
  if (std::filesystem::exists(model_there, ec))
    return fail(ErrorCode::kInvalidArgument, model_there.string() + ": " + flag +
                                                 " names a model's folder (" + what +
                                                 " must not go there); give another folder name");
  // Only another mvgsr tool's manifest counts (library callers may name themselves otherwise).
  if (const auto m = read_manifest(RunDir(run_dir), out_stage);
      m && m->tool != tool && m->tool.starts_with("mvgsr-"))
    return fail(ErrorCode::kInvalidArgument,
                (run_dir / out_stage).string() + ": " + flag + " names a folder of " + m->tool +
                    "'s outputs (" + what + " would replace them); give another folder name");
  return ok();
}

}  // namespace mvgsr::tools
