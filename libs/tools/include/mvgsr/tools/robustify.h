#pragma once
/// `mvgsr-robustify`: the DTU-Robust protocol on any imported scene — random squares, circles and
/// triangles of random colour, size and position drawn on a fraction `rate` of the training images
/// (test views untouched) — or TnT-Robust-style textured sprites with alpha pasted instead. Writes
/// a new run dir whose scene has the distractor images and GT distractor masks.

#include <cstdint>
#include <filesystem>

#include "mvgsr/core/result.h"
#include "mvgsr/tools/tool.h"

namespace mvgsr::tools {

enum class DistractorMode { kShapes, kSprites };

struct RobustifyOptions {
  std::filesystem::path input_run;   ///< run dir with an imported scene/
  std::filesystem::path output_run;  ///< new run dir (its scene/ is replaced)
  double rate = 0.3;                 ///< fraction of training images that get distractors, (0, 1]
  std::uint64_t seed = 0;
  DistractorMode mode = DistractorMode::kShapes;
  /// Shapes per affected image, inclusive range.
  int min_shapes = 2, max_shapes = 4;
  /// Shape size (circle radius, half the square side, triangle circumradius) as a fraction of
  /// min(width, height). Defaults calibrated so that rate 1.0 covers ≈ 28 % of DTU scan24's object
  /// pixels (DTU-Robust: 28.3 %; 9.5 % at rate 0.3).
  double min_size = 0.13, max_size = 0.32;
  /// Sprites mode: folder of RGBA images (alpha = matte), or with `image/` and `mask/` subfolders
  /// (masks as mattes, e.g. another DTU scene's object masks).
  std::filesystem::path sprites;
  int min_sprites = 1, max_sprites = 2;
  /// Sprite height as a fraction of the image height.
  double min_sprite_height = 0.3, max_sprite_height = 0.6;
  int threads = 0;

  [[nodiscard]] Result<void> validate() const;
};

struct RobustifySummary {
  std::size_t train_views = 0, affected_views = 0;
  double image_coverage = 0;    ///< share of all training-image pixels covered by distractors
  double object_coverage = -1;  ///< share of object pixels covered (−1 without object masks)
};

[[nodiscard]] Result<RobustifySummary> run_robustify(const RobustifyOptions& options,
                                                     const ToolContext& ctx);

}  // namespace mvgsr::tools
