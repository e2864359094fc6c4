#include "mvgsr/features/features.h"

#include <cmath>

#include "mvgsr/features/builtin.h"
#include "mvgsr/features/dinov2.h"

namespace mvgsr::features {

FeatureExtractor::~FeatureExtractor() = default;

bool FeatureMap::sample(double u, double v, float* out) const {
  // Cell-centre frame: cell j's centre is at u = (j + 0.5)·stride_x.
  const double fx = u / stride_x - 0.5, fy = v / stride_y - 0.5;
  if (!(fx >= 0 && fy >= 0 && fx <= width - 1 && fy <= height - 1)) return false;
  const int x0 = std::min(static_cast<int>(fx), width - 2 < 0 ? 0 : width - 2);
  const int y0 = std::min(static_cast<int>(fy), height - 2 < 0 ? 0 : height - 2);
  const int x1 = std::min(x0 + 1, width - 1), y1 = std::min(y0 + 1, height - 1);
  const float ax = static_cast<float>(fx - x0), ay = static_cast<float>(fy - y0);
  const float w00 = (1 - ax) * (1 - ay), w10 = ax * (1 - ay), w01 = (1 - ax) * ay, w11 = ax * ay;
  const float *c00 = cell(x0, y0), *c10 = cell(x1, y0), *c01 = cell(x0, y1), *c11 = cell(x1, y1);
  double norm = 0;
  for (int c = 0; c < channels; ++c) {
    out[c] = w00 * c00[c] + w10 * c10[c] + w01 * c01[c] + w11 * c11[c];
    norm += static_cast<double>(out[c]) * out[c];
  }
  if (norm > 0) {
    const float inv = static_cast<float>(1 / std::sqrt(norm));
    for (int c = 0; c < channels; ++c) out[c] *= inv;
  }
  return true;
}

Result<void> FeatureOptions::validate() const {
  if (backend != "builtin" && backend != "dinov2")
    return fail(ErrorCode::kInvalidArgument,
                "unknown feature backend '" + backend + "' (builtin | dinov2)");
  if (backend == "dinov2" && weights.empty())
    return fail(ErrorCode::kInvalidArgument,
                "the dinov2 backend needs a weights file (model.safetensors of facebook/dinov2-*)");
  if (long_side < 0) return fail(ErrorCode::kInvalidArgument, "long side must be >= 0");
  return ok();
}

Result<std::unique_ptr<FeatureExtractor>> make_extractor(const FeatureOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  if (o.backend == "dinov2") return make_dinov2_extractor(o);
  return make_builtin_extractor(o);
}

}  // namespace mvgsr::features
