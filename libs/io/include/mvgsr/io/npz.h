#pragma once
/// NumPy `.npy` arrays and `.npz` archives (zip; stored or deflate-compressed entries, zip64
/// extra fields as numpy writes them). Read into C-order doubles; write float32/float64/uint8.

#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"

namespace mvgsr {

struct NpyArray {
  std::vector<std::size_t> shape;
  std::vector<double> data;  ///< C (row-major) order, converted from the stored dtype
  std::string dtype;         ///< numpy descr of the source, e.g. "<f4"

  [[nodiscard]] std::size_t size() const { return data.size(); }
};

/// Parses the bytes of one `.npy` file. `source` names it in errors.
[[nodiscard]] Result<NpyArray> parse_npy(std::span<const std::uint8_t> bytes,
                                         std::string_view source);
[[nodiscard]] Result<NpyArray> read_npy(const std::filesystem::path& path);

/// All arrays of an `.npz`, keyed by entry name without ".npy".
[[nodiscard]] Result<std::map<std::string, NpyArray>> read_npz(const std::filesystem::path& path);

enum class NpyDtype { kFloat32, kFloat64, kUint8 };

/// Serialises one array (C order) as `.npy` (version 1.0) bytes.
[[nodiscard]] std::vector<std::uint8_t> encode_npy(std::span<const double> data,
                                                   std::span<const std::size_t> shape,
                                                   NpyDtype dtype);
[[nodiscard]] std::vector<std::uint8_t> encode_npy_f32(std::span<const float> data,
                                                       std::span<const std::size_t> shape);

/// An image as float32 `.npy`: shape (H, W) for one channel, (H, W, C) otherwise.
[[nodiscard]] std::vector<std::uint8_t> encode_npy_image(const ImageF& image);

struct NpzEntry {
  std::string name;               ///< without ".npy"
  std::vector<std::uint8_t> npy;  ///< from encode_npy
};
/// Writes an `.npz` atomically; `compress` = deflate (np.savez_compressed) else stored (np.savez).
[[nodiscard]] Result<void> write_npz(const std::filesystem::path& path,
                                     std::span<const NpzEntry> entries, bool compress);

}  // namespace mvgsr
