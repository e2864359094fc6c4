#pragma once
/// safetensors files (the Hugging Face weight format): an 8-byte little-endian header length N,
/// N bytes of JSON `{"name": {"dtype": "F32", "shape": [..], "data_offsets": [begin, end]}, ...,
/// "__metadata__": {"key": "value"}}`, then the raw little-endian tensor bytes; offsets count from
/// the first byte after the header. Tensors are read on demand (one seek + read each), so a large
/// checkpoint is never held twice; F32, F16, BF16 and F64 are converted to float32.

#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mvgsr/core/json.h"
#include "mvgsr/core/result.h"

namespace mvgsr::features {

/// Element types this reader converts to float32 (others can be listed but not read).
enum class TensorDtype { kF32, kF16, kBF16, kF64 };
[[nodiscard]] std::string_view to_string(TensorDtype dtype);

/// A dense float32 tensor in C (row-major) order.
struct Tensor {
  std::vector<std::int64_t> shape;
  std::vector<float> data;
  [[nodiscard]] std::int64_t numel() const;
};

/// "(1, 1370, 384)".
[[nodiscard]] std::string shape_string(std::span<const std::int64_t> shape);

/// One header entry.
struct TensorInfo {
  std::string dtype;  ///< as written in the file ("F32", "BF16", "I64", ...)
  std::vector<std::int64_t> shape;
  std::uint64_t begin = 0, end = 0;  ///< byte range within the data section
};

/// Header entries by tensor name (heterogeneous lookup with string_view).
using TensorIndex = std::map<std::string, TensorInfo, std::less<>>;

/// An opened safetensors file: the parsed header; tensor data stays on disk until read.
class SafetensorsFile {
 public:
  /// Reads and validates the header: JSON syntax, every entry's dtype/shape/offsets, byte counts
  /// matching the shape, and the file being long enough for every entry (a truncated download is
  /// reported here, not on first use). Errors: kNotFound, kIo, kParse — each naming the file.
  [[nodiscard]] static Result<SafetensorsFile> open(const std::filesystem::path& path);

  [[nodiscard]] const std::filesystem::path& path() const { return path_; }
  [[nodiscard]] const TensorIndex& entries() const { return entries_; }
  /// The `__metadata__` object (string → string), or an empty object.
  [[nodiscard]] const Json& metadata() const { return metadata_; }
  [[nodiscard]] bool contains(std::string_view name) const;

  /// Reads one tensor as float32. Errors (naming the tensor and the file): kNotFound (no such
  /// tensor), kUnsupported (a dtype other than F32/F16/BF16/F64), kIo.
  [[nodiscard]] Result<Tensor> read(std::string_view name) const;
  /// Same, and the shape must equal `shape`: kInconsistent naming both shapes otherwise.
  [[nodiscard]] Result<Tensor> read(std::string_view name,
                                    std::span<const std::int64_t> shape) const;

 private:
  SafetensorsFile() = default;
  std::filesystem::path path_;
  std::uint64_t data_start_ = 0;  ///< 8 + header length
  TensorIndex entries_;
  Json metadata_ = Json::object();
};

/// Writes tensors (any order; written sorted by name) as safetensors with `dtype` (float32 data
/// rounded to nearest-even for F16/BF16), the header padded with spaces to a multiple of 8 bytes
/// as the reference writer does. `metadata` must be an object of strings (or empty). Atomic.
[[nodiscard]] Result<void> write_safetensors(const std::filesystem::path& path,
                                             const std::map<std::string, Tensor>& tensors,
                                             TensorDtype dtype = TensorDtype::kF32,
                                             const Json& metadata = Json::object());

/// IEEE half and bfloat16 conversions (round to nearest even; NaN and Inf kept).
[[nodiscard]] float half_to_float(std::uint16_t h);
[[nodiscard]] std::uint16_t float_to_half(float f);
[[nodiscard]] float bf16_to_float(std::uint16_t b);
[[nodiscard]] std::uint16_t float_to_bf16(float f);

}  // namespace mvgsr::features
