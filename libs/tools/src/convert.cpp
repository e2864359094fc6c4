#include "mvgsr/tools/convert.h"

#include "mvgsr/core/fs.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/mesh_io.h"

namespace mvgsr::tools {

Result<void> ConvertOptions::validate() const {
  if (input.empty() || output.empty())
    return fail(ErrorCode::kInvalidArgument, "need an input and an output file");
  const auto ext = output.extension();
  if (ext != ".ply" && ext != ".splat" && ext != ".glb")
    return fail(ErrorCode::kInvalidArgument,
                output.string() + ": output must end in .ply, .splat or .glb");
  return ok();
}

namespace {
/// A PLY holds Gaussians when its header names the 3DGS properties.
Result<bool> looks_like_gaussians(const std::filesystem::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  const std::string_view text(reinterpret_cast<const char*>(bytes.data()),
                              std::min<std::size_t>(bytes.size(), 16384));
  const auto end = text.find("end_header");
  if (!text.starts_with("ply") || end == std::string_view::npos)
    return fail(ErrorCode::kParse, path.string() + ": not a PLY file");
  return text.substr(0, end).find("property float f_dc_0") != std::string_view::npos;
}
}  // namespace

Result<ConvertSummary> run_convert(const ConvertOptions& o) {
  MVGSR_TRY_VOID(o.validate());
  ConvertKind kind = o.kind;
  if (kind == ConvertKind::kAuto) {
    if (o.output.extension() == ".splat")
      kind = ConvertKind::kGaussians;
    else if (o.output.extension() == ".glb")
      kind = ConvertKind::kMesh;
    else
      kind =
          MVGSR_TRY(looks_like_gaussians(o.input)) ? ConvertKind::kGaussians : ConvertKind::kMesh;
  }
  ConvertSummary s;
  s.kind = kind;
  if (kind == ConvertKind::kGaussians) {
    if (o.output.extension() == ".glb")
      return fail(ErrorCode::kInvalidArgument, "Gaussians cannot be written as .glb");
    const auto g = MVGSR_TRY(read_gaussian_ply(o.input, {.strict_order = o.strict_order}));
    s.elements = g.size();
    if (o.output.extension() == ".splat")
      MVGSR_TRY_VOID(write_splat(o.output, g));
    else
      MVGSR_TRY_VOID(write_gaussian_ply(o.output, g));
  } else {
    if (o.output.extension() == ".splat")
      return fail(ErrorCode::kInvalidArgument, "a mesh cannot be written as .splat");
    const auto m = MVGSR_TRY(read_mesh(o.input));
    s.elements = m.vertices.size();
    s.faces = m.faces.size();
    MVGSR_TRY_VOID(write_mesh(o.output, m));
  }
  return s;
}

}  // namespace mvgsr::tools
