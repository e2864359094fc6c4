#pragma once
/// nlohmann-json adapters: parse with errors as Result (never exceptions), Eigen conversions.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string_view>

#include "mvgsr/core/result.h"

namespace mvgsr {

using Json = nlohmann::json;

/// Parses JSON text; `source` names the file in the error.
[[nodiscard]] Result<Json> parse_json(std::string_view text, std::string_view source);
/// Reads and parses a JSON file.
[[nodiscard]] Result<Json> read_json(const std::filesystem::path& path);
/// Writes pretty JSON atomically.
[[nodiscard]] Result<void> write_json(const std::filesystem::path& path, const Json& json);

/// Typed field access with a clear error naming the key and the file.
template <typename T>
Result<T> json_get(const Json& j, std::string_view key, std::string_view source) {
  const auto it = j.find(key);
  if (it == j.end())
    return fail(ErrorCode::kParse,
                std::string(source) + ": missing key \"" + std::string(key) + "\"");
  try {
    return it->template get<T>();
  } catch (const std::exception& e) {
    return fail(ErrorCode::kParse, std::string(source) + ": key \"" + std::string(key) +
                                       "\" has the wrong type: " + e.what());
  }
}

}  // namespace mvgsr
