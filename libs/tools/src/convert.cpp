#include "mvgsr/tools/convert.h"

#include <fstream>
#include <vector>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/gaussian_ply.h"
#include "mvgsr/io/mesh_io.h"
#include "mvgsr/io/ply.h"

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
/// A PLY holds Gaussians when its vertex element has the 3DGS colour property f_dc_0 (of any
/// type the reader takes: float, float32, double). Reads the header only (the first 64 KiB, far
/// more than any header), parsed by the PLY reader; a .glb input is a mesh.
Result<bool> looks_like_gaussians(const std::filesystem::path& path) {
  if (lower_extension(path) == ".glb") return false;
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(ErrorCode::kNotFound, path.string() + ": cannot open");
  std::vector<std::uint8_t> head(65536);
  in.read(reinterpret_cast<char*>(head.data()), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<std::size_t>(in.gcount()));
  const auto parsed = MVGSR_TRY(ply::parse_header(head, path.string()));
  const auto vertex = parsed.header.find("vertex");
  return vertex && parsed.header.elements[*vertex].find("f_dc_0").has_value();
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
