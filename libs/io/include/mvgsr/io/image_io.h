#pragma once
/// Image and mask files through OpenCV (PNG/JPG/TIFF, 8 or 16 bit, gray/RGB/RGBA).

#include <filesystem>
#include <optional>

#include "mvgsr/core/image.h"
#include "mvgsr/core/result.h"

namespace mvgsr {

struct LoadedImage {
  ImageF rgb;                    ///< 3 channels, 0..1 (8-bit /255, 16-bit /65535)
  std::optional<ImageU8> alpha;  ///< present for RGBA files: 255 where alpha >= 0.5
  int bit_depth = 8;
};

/// Reads a colour image. Errors: kNotFound, kParse ("cannot decode") naming the file.
[[nodiscard]] Result<LoadedImage> read_image(const std::filesystem::path& path);
/// Reads a mask: any channel count/bit depth; a pixel is set (255) where its value >= half range.
/// For RGBA files the alpha channel is the mask. Errors name the file.
[[nodiscard]] Result<ImageU8> read_mask(const std::filesystem::path& path);

/// Writes an 8-bit PNG/JPG (from extension) atomically; float input is clamped to 0..1.
[[nodiscard]] Result<void> write_image(const std::filesystem::path& path, const ImageF& rgb);
[[nodiscard]] Result<void> write_mask(const std::filesystem::path& path, const ImageU8& mask);
/// Writes a 16-bit PNG of a float image (0..1 → 0..65535), lossless enough for GT maps.
[[nodiscard]] Result<void> write_image16(const std::filesystem::path& path, const ImageF& img);

/// Writes a one-channel float image losslessly as a 32-bit float TIFF (depth maps), atomically.
/// Errors: kIo naming the file when OpenCV cannot encode or write it (no temp file is left).
[[nodiscard]] Result<void> write_float_tiff(const std::filesystem::path& path, const ImageF& img);

/// Resizes with area averaging (downscale) — the DTU preprocessing convention.
[[nodiscard]] ImageF resize_area(const ImageF& img, int width, int height);
/// Nearest-neighbour resize for masks.
[[nodiscard]] ImageU8 resize_nearest(const ImageU8& mask, int width, int height);

/// Finds `<stem>.<ext>` for the usual image extensions in `dir` (png, jpg, jpeg, JPG, PNG, tif).
[[nodiscard]] std::optional<std::filesystem::path> find_image_file(const std::filesystem::path& dir,
                                                                   const std::string& stem);

}  // namespace mvgsr
