#include "mvgsr/core/run_dir.h"

#include <ctime>

namespace mvgsr {

#ifndef MVGSR_VERSION_STRING
#define MVGSR_VERSION_STRING "0.0.0"
#endif

std::string_view mvgsr_version() {
  return MVGSR_VERSION_STRING;
}

std::filesystem::path SceneLayout::masks_dir(MaskKind kind) const {
  switch (kind) {
    case MaskKind::kObject:
      return dir_ / "masks" / "object";
    case MaskKind::kIgnoreUser:
      return dir_ / "masks" / "ignore";
    case MaskKind::kDistractorGt:
      return dir_ / "masks" / "distractor_gt";
  }
  return dir_ / "masks";
}

Json Manifest::to_json() const {
  std::time_t now = std::time(nullptr);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  return Json{{"layout_version", kRunDirLayoutVersion},
              {"stage", stage},
              {"tool", tool},
              {"version", std::string(mvgsr_version())},
              {"argv", argv},
              {"inputs", inputs},
              {"outputs", outputs},
              {"options", options},
              {"summary", summary},
              {"elapsed_s", elapsed_s},
              {"finished_utc", stamp}};
}

Result<Manifest> Manifest::from_json(const Json& j, std::string_view source) {
  return json_guard(source, [&]() -> Result<Manifest> {
    Manifest m;
    m.stage = MVGSR_TRY(json_get<std::string>(j, "stage", source));
    m.tool = MVGSR_TRY(json_get<std::string>(j, "tool", source));
    m.argv = MVGSR_TRY(json_get<std::vector<std::string>>(j, "argv", source));
    m.inputs = MVGSR_TRY(json_get<std::vector<std::string>>(j, "inputs", source));
    m.outputs = MVGSR_TRY(json_get<std::vector<std::string>>(j, "outputs", source));
    m.options = j.value("options", Json::object());
    m.summary = j.value("summary", Json::object());
    m.elapsed_s = j.value("elapsed_s", 0.0);
    return m;
  });
}

Result<void> write_manifest(const std::filesystem::path& stage_dir, const Manifest& manifest) {
  return write_json(manifest_in(stage_dir), manifest.to_json());
}

Result<Manifest> read_manifest(const RunDir& run, std::string_view stage) {
  const auto path = run.manifest(stage);
  const auto j = MVGSR_TRY(read_json(path));
  return Manifest::from_json(j, path.string());
}

}  // namespace mvgsr
