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

/// The value at `key` when `j` is an object holding one of type T there, else `fallback`: for
/// the files the tools keep for themselves (progress logs, run records), where a hand-edited or
/// foreign field must not throw (nlohmann's `value()` does, on a wrong type).
template <typename T>
T json_value_or(const Json& j, std::string_view key, T fallback) {
  if (!j.is_object()) return fallback;
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return fallback;
  try {
    return it->template get<T>();
  } catch (const Json::exception&) {
    return fallback;
  }
}
inline std::string json_value_or(const Json& j, std::string_view key, const char* fallback) {
  return json_value_or<std::string>(j, key, std::string(fallback));
}

/// Runs `parse` (which returns a Result) and turns a JSON type or range error thrown inside it
/// by nlohmann's accessors into a kParse error naming `source`.
template <typename F>
auto json_guard(std::string_view source, F&& parse) -> decltype(parse()) {
  try {
    return parse();
  } catch (const Json::exception& e) {
    return fail(ErrorCode::kParse, std::string(source) + ": " + e.what());
  }
}

}  // namespace mvgsr
