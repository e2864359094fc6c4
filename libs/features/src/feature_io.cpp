#include "mvgsr/features/feature_io.h"

#include <array>

#include "mvgsr/core/fs.h"
#include "mvgsr/core/json.h"
#include "mvgsr/io/npz.h"

namespace mvgsr::features {

namespace {
constexpr const char* kFormat = "mvgsr-features";
constexpr int kVersion = 1;
}  // namespace

std::filesystem::path feature_metadata_path(const std::filesystem::path& npy) {
  auto p = npy;
  p.replace_extension(".json");
  return p;
}

Result<void> write_feature_map(const std::filesystem::path& npy, const FeatureMap& map,
                               std::string_view backend) {
  if (map.data.size() != static_cast<std::size_t>(map.width) * map.height * map.channels)
    return fail(ErrorCode::kInvalidArgument,
                npy.string() + ": feature map data does not match its width × height × channels");
  const std::array<std::size_t, 3> shape = {static_cast<std::size_t>(map.height),
                                            static_cast<std::size_t>(map.width),
                                            static_cast<std::size_t>(map.channels)};
  MVGSR_TRY_VOID(write_file_atomic(npy, encode_npy_f32(map.data, shape)));
  const Json meta = {{"format", kFormat},        {"version", kVersion},
                     {"backend", backend},       {"width", map.width},
                     {"height", map.height},     {"channels", map.channels},
                     {"stride_x", map.stride_x}, {"stride_y", map.stride_y}};
  return write_json(feature_metadata_path(npy), meta);
}

Result<LoadedFeatureMap> read_feature_map(const std::filesystem::path& npy) {
  const auto meta_path = feature_metadata_path(npy);
  const std::string src = meta_path.string();
  const Json meta = MVGSR_TRY(read_json(meta_path));
  if (MVGSR_TRY(json_get<std::string>(meta, "format", src)) != kFormat)
    return fail(ErrorCode::kParse, src + ": not an mvgsr feature map (format tag)");
  LoadedFeatureMap out;
  out.backend = MVGSR_TRY(json_get<std::string>(meta, "backend", src));
  FeatureMap& m = out.map;
  m.width = MVGSR_TRY(json_get<int>(meta, "width", src));
  m.height = MVGSR_TRY(json_get<int>(meta, "height", src));
  m.channels = MVGSR_TRY(json_get<int>(meta, "channels", src));
  m.stride_x = MVGSR_TRY(json_get<double>(meta, "stride_x", src));
  m.stride_y = MVGSR_TRY(json_get<double>(meta, "stride_y", src));
  const NpyArray a = MVGSR_TRY(read_npy(npy));
  const std::vector<std::size_t> expected = {static_cast<std::size_t>(m.height),
                                             static_cast<std::size_t>(m.width),
                                             static_cast<std::size_t>(m.channels)};
  if (a.shape != expected)
    return fail(ErrorCode::kInconsistent,
                npy.string() + ": array shape disagrees with " + meta_path.filename().string());
  m.data.assign(a.data.begin(), a.data.end());
  return out;
}

}  // namespace mvgsr::features
