#pragma once
/// `mvgsr-convert`: format conversion between the files mvgsr reads and writes.
///   Gaussians: .ply (standard 3DGS) → .ply (re-written in the standard layout) or .splat
///   Meshes:    .ply → .glb or .ply

#include <filesystem>

#include "mvgsr/core/result.h"

namespace mvgsr::tools {

enum class ConvertKind { kAuto, kGaussians, kMesh };

struct ConvertOptions {
  std::filesystem::path input;
  std::filesystem::path output;
  ConvertKind kind =
      ConvertKind::kAuto;     ///< auto: .splat output → Gaussians, .glb → mesh, else by content
  bool strict_order = false;  ///< Gaussian PLY: require the standard property order
  [[nodiscard]] Result<void> validate() const;
};

struct ConvertSummary {
  ConvertKind kind = ConvertKind::kAuto;
  std::size_t elements = 0;  ///< Gaussians or mesh vertices
  std::size_t faces = 0;
};

[[nodiscard]] Result<ConvertSummary> run_convert(const ConvertOptions& options);

}  // namespace mvgsr::tools
