// mvgsr-convert: Gaussian .ply → .splat / standard .ply; mesh .ply ↔ .glb.
#include "mvgsr/core/log.h"
#include "mvgsr/tools/cli.h"
#include "mvgsr/tools/convert.h"

int main(int argc, char** argv) {
  using namespace mvgsr;
  using namespace mvgsr::tools;
  CLI::App app{"Convert Gaussian-splat and mesh files (.ply, .splat, .glb)", "mvgsr-convert"};
  CommonFlags flags;
  add_common_flags(app, flags);
  ConvertOptions o;
  std::string kind = "auto";
  app.add_option("input", o.input, "Input .ply (Gaussians or mesh) or .glb (mesh)")->required();
  app.add_option("output", o.output, "Output .ply, .splat or .glb")->required();
  app.add_option("--kind", kind, "auto | gaussians | mesh")
      ->check(CLI::IsMember({"auto", "gaussians", "mesh"}));
  app.add_flag("--strict-order", o.strict_order,
               "Reject Gaussian PLYs whose properties are not in the standard order");
  return run_cli(app, argc, argv, flags, [&](const ToolContext&) -> Result<void> {
    o.kind = kind == "gaussians" ? ConvertKind::kGaussians
             : kind == "mesh"    ? ConvertKind::kMesh
                                 : ConvertKind::kAuto;
    const auto s = MVGSR_TRY(run_convert(o));
    if (s.kind == ConvertKind::kGaussians)
      log::info("wrote {} Gaussians to {}", s.elements, o.output.string());
    else
      log::info("wrote a mesh with {} vertices and {} faces to {}", s.elements, s.faces,
                o.output.string());
    return ok();
  });
}
