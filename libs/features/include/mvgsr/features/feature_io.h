#pragma once
/// FeatureMap files in the run directory: `<name>.npy` (float32, shape (height, width, channels),
/// C order — `np.load` reads it as is) plus `<name>.json` beside it with the grid metadata:
/// {"format": "mvgsr-features", "version": 1, "backend", "width", "height", "channels",
/// "stride_x", "stride_y"}. Both written atomically.

#include <filesystem>
#include <string>
#include <string_view>

#include "mvgsr/core/result.h"
#include "mvgsr/features/features.h"

namespace mvgsr::features {

/// The `.json` sidecar of a feature `.npy`.
[[nodiscard]] std::filesystem::path feature_metadata_path(const std::filesystem::path& npy);

/// Writes `npy` and its sidecar; `backend` is recorded (FeatureExtractor::name()).
[[nodiscard]] Result<void> write_feature_map(const std::filesystem::path& npy,
                                             const FeatureMap& map, std::string_view backend);

struct LoadedFeatureMap {
  FeatureMap map;
  std::string backend;
};
/// Reads both files. Errors name the file: kNotFound, kParse (bad JSON or npy, wrong format tag),
/// kInconsistent (array shape and metadata disagree).
[[nodiscard]] Result<LoadedFeatureMap> read_feature_map(const std::filesystem::path& npy);

}  // namespace mvgsr::features
