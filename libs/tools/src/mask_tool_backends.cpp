// run_mask() with the backends named in the options. Kept apart from mask_tool.cpp so that code
// linking the injected-backend overload (tests) does not pull in every feature backend.
#include "mvgsr/tools/mask_tool.h"

namespace mvgsr::tools {

Result<MaskSummary> run_mask(const MaskToolOptions& o, const ToolContext& ctx) {
  MVGSR_TRY_VOID(o.validate());
  features::FeatureOptions fo = o.features;
  if (fo.threads == 0) fo.threads = o.threads;
  auto extractor = MVGSR_TRY_CTX(features::make_extractor(fo), "feature backend");
  auto segmenter = MVGSR_TRY_CTX(make_segmenter(o.segmenter, o.grabcut), "segmenter");
  return run_mask(o, ctx, *extractor, *segmenter);
}

}  // namespace mvgsr::tools
