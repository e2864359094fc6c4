#include "mvgsr/core/json.h"

#include "mvgsr/core/fs.h"

namespace mvgsr {

Result<Json> parse_json(std::string_view text, std::string_view source) {
  Json j = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return fail(ErrorCode::kParse, std::string(source) + ": not valid JSON");
  return j;
}

Result<Json> read_json(const std::filesystem::path& path) {
  const auto text = MVGSR_TRY(read_file_text(path));
  return parse_json(text, path.string());
}

Result<void> write_json(const std::filesystem::path& path, const Json& json) {
  return write_file_atomic(path, json.dump(2) + "\n");
}

}  // namespace mvgsr
