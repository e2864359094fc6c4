#include "mvgsr/io/mesh_io.h"

#include <fmt/core.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
// Debian ships tinygltf as a shared library (libtinygltf.so) that already contains the
// implementation, so TINYGLTF_IMPLEMENTATION must not be defined here.
#include <tiny_gltf.h>

#include "mvgsr/core/fs.h"
#include "mvgsr/io/ply.h"

namespace mvgsr {

namespace {

// ---------------------------------------------------------------------------------------------
// Shared validation.

Result<void> check_attributes(std::size_t n, std::size_t normals, std::size_t colors,
                              std::string_view what) {
  if (normals != 0 && normals != n)
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{} has {} normals for {} vertices", what, normals, n));
  if (colors != 0 && colors != n)
    return fail(ErrorCode::kInvalidArgument,
                fmt::format("{} has {} colours for {} vertices", what, colors, n));
  return ok();
}

Result<void> check_faces(const TriangleMesh& mesh) {
  const auto n = static_cast<long long>(mesh.vertices.size());
  for (std::size_t f = 0; f < mesh.faces.size(); ++f)
    for (int c = 0; c < 3; ++c)
      if (mesh.faces[f][c] < 0 || mesh.faces[f][c] >= n)
        return fail(ErrorCode::kInvalidArgument,
                    fmt::format("face {} references vertex {}, mesh has {} vertices", f,
                                mesh.faces[f][c], n));
  return ok();
}

// ---------------------------------------------------------------------------------------------
// PLY.

std::uint8_t to_u8(float c) {
  const float v = std::isnan(c) ? 0.0f : std::clamp(c, 0.0f, 1.0f);
  return static_cast<std::uint8_t>(std::lround(v * 255.0f));
}

/// Header and binary body of a vertex element (+ optional face element).
std::vector<std::uint8_t> encode_ply(const std::vector<Eigen::Vector3f>& points,
                                     const std::vector<Eigen::Vector3f>& normals,
                                     const std::vector<Eigen::Vector3f>& colors,
                                     const std::vector<Eigen::Vector3i>* faces) {
  ply::Header header;
  header.format = ply::Format::kBinaryLittleEndian;
  header.comments.emplace_back("written by mvgsr");
  ply::Element vertex{.name = "vertex", .count = points.size(), .properties = {}};
  for (const char* name : {"x", "y", "z"})
    vertex.properties.push_back({.name = name, .type = ply::Type::kFloat32});
  if (!normals.empty())
    for (const char* name : {"nx", "ny", "nz"})
      vertex.properties.push_back({.name = name, .type = ply::Type::kFloat32});
  if (!colors.empty())
    for (const char* name : {"red", "green", "blue"})
      vertex.properties.push_back({.name = name, .type = ply::Type::kUInt8});
  header.elements.push_back(std::move(vertex));
  if (faces != nullptr) {
    header.elements.push_back(ply::Element{.name = "face",
                                           .count = faces->size(),
                                           .properties = {{.name = "vertex_indices",
                                                           .type = ply::Type::kInt32,
                                                           .is_list = true,
                                                           .count_type = ply::Type::kUInt8}}});
  }
  const std::string text = ply::format_header(header);
  std::vector<std::uint8_t> out(text.begin(), text.end());
  const std::size_t row = 12 + (normals.empty() ? 0 : 12) + (colors.empty() ? 0 : 3);
  out.reserve(out.size() + points.size() * row + (faces ? faces->size() * 13 : 0));
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (int c = 0; c < 3; ++c) ply::append_le(out, points[i][c]);
    if (!normals.empty())
      for (int c = 0; c < 3; ++c) ply::append_le(out, normals[i][c]);
    if (!colors.empty())
      for (int c = 0; c < 3; ++c) out.push_back(to_u8(colors[i][c]));
  }
  if (faces != nullptr) {
    for (const auto& f : *faces) {
      out.push_back(3);
      for (int c = 0; c < 3; ++c) ply::append_le(out, static_cast<std::int32_t>(f[c]));
    }
  }
  return out;
}

struct PlyVertices {
  std::vector<Eigen::Vector3f> points, normals, colors;
};

/// Finds a property triple; none → nullopt, a partial triple → error.
Result<std::optional<std::array<std::size_t, 3>>> find_triple(
    const ply::Element& e, const std::array<const char*, 3>& names, const std::string& source) {
  std::array<std::optional<std::size_t>, 3> idx;
  int found = 0;
  for (int c = 0; c < 3; ++c) {
    idx[c] = e.find(names[c]);
    if (idx[c]) {
      ++found;
      if (e.properties[*idx[c]].is_list)
        return fail(ErrorCode::kParse,
                    fmt::format("{}: vertex property '{}' is a list", source, names[c]));
    }
  }
  if (found == 0) return std::optional<std::array<std::size_t, 3>>{};
  if (found < 3) {
    for (int c = 0; c < 3; ++c)
      if (!idx[c])
        return fail(ErrorCode::kParse, fmt::format("{}: vertex has '{}' but no '{}'", source,
                                                   names[idx[0] ? 0 : (idx[1] ? 1 : 2)], names[c]));
  }
  return std::optional<std::array<std::size_t, 3>>{
      std::array<std::size_t, 3>{*idx[0], *idx[1], *idx[2]}};
}

Result<PlyVertices> read_ply_vertices(const ply::PlyFile& file) {
  const std::string& src = file.source();
  const auto vi = file.find_element("vertex");
  if (!vi) return fail(ErrorCode::kParse, src + ": PLY has no 'vertex' element");
  const ply::Element& e = file.element(*vi);
  const auto pos = MVGSR_TRY(find_triple(e, {"x", "y", "z"}, src));
  if (!pos) return fail(ErrorCode::kParse, src + ": vertex element has no x y z properties");
  const auto nrm = MVGSR_TRY(find_triple(e, {"nx", "ny", "nz"}, src));
  std::optional<std::array<std::size_t, 3>> col;
  for (const auto& names :
       {std::array<const char*, 3>{"red", "green", "blue"},
        std::array<const char*, 3>{"diffuse_red", "diffuse_green", "diffuse_blue"},
        std::array<const char*, 3>{"r", "g", "b"}}) {
    col = MVGSR_TRY(find_triple(e, names, src));
    if (col) break;
  }
  float colour_scale = 1.0f;
  if (col) {
    const ply::Type t = e.properties[(*col)[0]].type;
    for (int c = 1; c < 3; ++c)
      if (e.properties[(*col)[c]].type != t)
        return fail(ErrorCode::kParse, src + ": vertex colour channels have different types");
    if (t == ply::Type::kUInt8)
      colour_scale = 1.0f / 255.0f;
    else if (t == ply::Type::kUInt16)
      colour_scale = 1.0f / 65535.0f;
    else if (!ply::is_float(t))
      return fail(ErrorCode::kUnsupported,
                  fmt::format("{}: vertex colours of type {} (expected uchar, ushort or float)",
                              src, ply::type_name(t)));
  }
  PlyVertices out;
  const std::size_t n = e.count;
  out.points.resize(n);
  if (nrm) out.normals.resize(n);
  if (col) out.colors.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) out.points[i][c] = file.get<float>(*vi, i, (*pos)[c]);
    if (nrm)
      for (int c = 0; c < 3; ++c) out.normals[i][c] = file.get<float>(*vi, i, (*nrm)[c]);
    if (col)
      for (int c = 0; c < 3; ++c)
        out.colors[i][c] = file.get<float>(*vi, i, (*col)[c]) * colour_scale;
  }
  return out;
}

Result<std::vector<Eigen::Vector3i>> read_ply_faces(const ply::PlyFile& file,
                                                    std::size_t vertex_count) {
  const std::string& src = file.source();
  std::vector<Eigen::Vector3i> faces;
  const auto fi = file.find_element("face");
  if (!fi) return faces;
  const ply::Element& e = file.element(*fi);
  auto prop = e.find("vertex_indices");
  if (!prop) prop = e.find("vertex_index");
  if (!prop)
    return fail(ErrorCode::kParse,
                src + ": face element has no vertex_indices / vertex_index list");
  const ply::Property& p = e.properties[*prop];
  if (!p.is_list || ply::is_float(p.type))
    return fail(ErrorCode::kParse,
                fmt::format("{}: face property '{}' must be a list of integers", src, p.name));
  faces.reserve(e.count);
  for (std::size_t f = 0; f < e.count; ++f) {
    const auto idx = file.list(*fi, f, *prop);
    if (idx.size() < 3)
      return fail(ErrorCode::kParse,
                  fmt::format("{}: face {} has {} corners (need at least 3)", src, f, idx.size()));
    for (const double v : idx)
      if (v < 0 || v >= static_cast<double>(vertex_count))
        return fail(ErrorCode::kParse,
                    fmt::format("{}: face {} references vertex {}, file has {} vertices", src, f,
                                static_cast<long long>(v), vertex_count));
    // Fan triangulation keeps the polygon's winding.
    for (std::size_t k = 1; k + 1 < idx.size(); ++k)
      faces.emplace_back(static_cast<int>(idx[0]), static_cast<int>(idx[k]),
                         static_cast<int>(idx[k + 1]));
  }
  return faces;
}

// ---------------------------------------------------------------------------------------------
// glTF.

/// OpenCV world (y down, z forward) ↔ glTF (y up): a 180° rotation about x, its own inverse.
Eigen::Vector3f flip_yz(const Eigen::Vector3f& v) {
  return {v.x(), -v.y(), -v.z()};
}

class GlbBuilder {
 public:
  GlbBuilder() { model_.buffers.emplace_back(); }

  /// Appends raw data as a new buffer view (4-byte aligned) and returns its index.
  int add_view(const void* data, std::size_t bytes, int target) {
    auto& buf = model_.buffers[0].data;
    while (buf.size() % 4 != 0) buf.push_back(0);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = buf.size();
    view.byteLength = bytes;
    view.target = target;
    const auto* p = static_cast<const unsigned char*>(data);
    buf.insert(buf.end(), p, p + bytes);
    model_.bufferViews.push_back(std::move(view));
    return static_cast<int>(model_.bufferViews.size() - 1);
  }

  int add_vec3(const std::vector<Eigen::Vector3f>& values, bool with_bounds) {
    static_assert(sizeof(Eigen::Vector3f) == 12, "Vector3f must be tightly packed");
    const int view = add_view(values.data(), values.size() * sizeof(Eigen::Vector3f),
                              TINYGLTF_TARGET_ARRAY_BUFFER);
    tinygltf::Accessor acc;
    acc.bufferView = view;
    acc.byteOffset = 0;
    acc.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    acc.count = values.size();
    acc.type = TINYGLTF_TYPE_VEC3;
    if (with_bounds) {
      Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
      Eigen::Vector3f hi = -lo;
      for (const auto& v : values) {
        lo = lo.cwiseMin(v);
        hi = hi.cwiseMax(v);
      }
      acc.minValues = {lo.x(), lo.y(), lo.z()};
      acc.maxValues = {hi.x(), hi.y(), hi.z()};
    }
    model_.accessors.push_back(std::move(acc));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  int add_indices(const std::vector<Eigen::Vector3i>& faces) {
    std::vector<std::uint32_t> idx;
    idx.reserve(faces.size() * 3);
    for (const auto& f : faces)
      for (int c = 0; c < 3; ++c) idx.push_back(static_cast<std::uint32_t>(f[c]));
    const int view = add_view(idx.data(), idx.size() * sizeof(std::uint32_t),
                              TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    tinygltf::Accessor acc;
    acc.bufferView = view;
    acc.byteOffset = 0;
    acc.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    acc.count = idx.size();
    acc.type = TINYGLTF_TYPE_SCALAR;
    model_.accessors.push_back(std::move(acc));
    return static_cast<int>(model_.accessors.size() - 1);
  }

  tinygltf::Model& model() { return model_; }

 private:
  tinygltf::Model model_;
};

/// The values of an accessor as doubles (exact for every glTF component type), normalised integer
/// components mapped to 0..1 / -1..1 as the spec says.
Result<std::vector<double>> read_accessor(const tinygltf::Model& model, int index,
                                          const std::string& src, const char* what,
                                          int& components) {
  auto bad = [&](const std::string& why) {
    return fail(ErrorCode::kParse, fmt::format("{}: {} accessor: {}", src, what, why));
  };
  if (index < 0 || static_cast<std::size_t>(index) >= model.accessors.size())
    return bad("index out of range");
  const tinygltf::Accessor& acc = model.accessors[static_cast<std::size_t>(index)];
  if (acc.sparse.isSparse) return bad("sparse accessors are not supported");
  if (acc.bufferView < 0 || static_cast<std::size_t>(acc.bufferView) >= model.bufferViews.size())
    return bad("no buffer view");
  const tinygltf::BufferView& view = model.bufferViews[static_cast<std::size_t>(acc.bufferView)];
  if (view.buffer < 0 || static_cast<std::size_t>(view.buffer) >= model.buffers.size())
    return bad("no buffer");
  const auto& buf = model.buffers[static_cast<std::size_t>(view.buffer)].data;
  components = tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(acc.type));
  const int comp_size =
      tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(acc.componentType));
  const int stride = acc.ByteStride(view);
  if (components <= 0 || comp_size <= 0 || stride <= 0)
    return bad("invalid type, component type or stride");
  const std::size_t elem_size =
      static_cast<std::size_t>(components) * static_cast<std::size_t>(comp_size);
  // Every bound in subtractions: the offsets and the count come from the file, and sums or
  // products of them may wrap.
  if (view.byteOffset > buf.size() || view.byteLength > buf.size() - view.byteOffset)
    return bad("its buffer view runs past the buffer");
  const std::size_t avail = view.byteOffset + view.byteLength;
  if (acc.byteOffset > avail - view.byteOffset) return bad("its offset lies past its buffer view");
  const std::size_t start = view.byteOffset + acc.byteOffset;
  if (acc.count > 0 &&
      (elem_size > avail - start ||
       acc.count - 1 > (avail - start - elem_size) / static_cast<std::size_t>(stride)))
    return bad("data runs past its buffer");
  std::vector<double> out(acc.count * static_cast<std::size_t>(components));
  for (std::size_t i = 0; i < acc.count; ++i) {
    const unsigned char* p = buf.data() + start + i * static_cast<std::size_t>(stride);
    for (int c = 0; c < components; ++c) {
      const unsigned char* q = p + c * comp_size;
      auto load = [q]<typename S>(S) {
        S v;
        std::memcpy(&v, q, sizeof(S));
        return v;
      };
      double v = 0;
      switch (acc.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT:
          v = load(float{});
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          v = load(std::uint8_t{}) / (acc.normalized ? 255.0 : 1.0);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
          v = load(std::uint16_t{}) / (acc.normalized ? 65535.0 : 1.0);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
          v = load(std::uint32_t{});
          break;
        case TINYGLTF_COMPONENT_TYPE_BYTE:
          v = acc.normalized ? std::max(load(std::int8_t{}) / 127.0, -1.0) : load(std::int8_t{});
          break;
        case TINYGLTF_COMPONENT_TYPE_SHORT:
          v = acc.normalized ? std::max(load(std::int16_t{}) / 32767.0, -1.0)
                             : load(std::int16_t{});
          break;
        default:
          return bad(fmt::format("unsupported component type {}", acc.componentType));
      }
      out[i * static_cast<std::size_t>(components) + static_cast<std::size_t>(c)] = v;
    }
  }
  return out;
}

Result<std::vector<Eigen::Vector3f>> read_vec3_attribute(const tinygltf::Model& model, int index,
                                                         std::size_t count, const std::string& src,
                                                         const char* what, bool flip) {
  int comps = 0;
  const auto v = MVGSR_TRY(read_accessor(model, index, src, what, comps));
  if (comps < 3)
    return fail(ErrorCode::kParse,
                fmt::format("{}: {} has {} components, expected 3 or 4", src, what, comps));
  const std::size_t n = v.size() / static_cast<std::size_t>(comps);
  if (count != static_cast<std::size_t>(-1) && n != count)
    return fail(ErrorCode::kParse,
                fmt::format("{}: {} has {} values for {} vertices", src, what, n, count));
  std::vector<Eigen::Vector3f> out(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double* p = &v[i * static_cast<std::size_t>(comps)];
    out[i] = Eigen::Vector3f(static_cast<float>(p[0]), static_cast<float>(p[1]),
                             static_cast<float>(p[2]));
    if (flip) out[i] = flip_yz(out[i]);
  }
  return out;
}

}  // namespace

Result<void> write_mesh_ply(const std::filesystem::path& path, const TriangleMesh& mesh) {
  const std::string ctx = "writing " + path.string();
  MVGSR_TRY_VOID_CTX(
      check_attributes(mesh.vertices.size(), mesh.normals.size(), mesh.colors.size(), "mesh"), ctx);
  MVGSR_TRY_VOID_CTX(check_faces(mesh), ctx);
  return write_file_atomic(path, encode_ply(mesh.vertices, mesh.normals, mesh.colors, &mesh.faces));
}

Result<TriangleMesh> read_mesh_ply(const std::filesystem::path& path) {
  const ply::PlyFile file = MVGSR_TRY(ply::PlyFile::read(path));
  auto v = MVGSR_TRY(read_ply_vertices(file));
  TriangleMesh mesh;
  mesh.faces = MVGSR_TRY(read_ply_faces(file, v.points.size()));
  mesh.vertices = std::move(v.points);
  mesh.normals = std::move(v.normals);
  mesh.colors = std::move(v.colors);
  return mesh;
}

Result<void> write_point_cloud_ply(const std::filesystem::path& path, const PointCloud& cloud) {
  MVGSR_TRY_VOID_CTX(check_attributes(cloud.points.size(), cloud.normals.size(),
                                      cloud.colors.size(), "point cloud"),
                     "writing " + path.string());
  return write_file_atomic(path, encode_ply(cloud.points, cloud.normals, cloud.colors, nullptr));
}

Result<PointCloud> read_point_cloud_ply(const std::filesystem::path& path) {
  const ply::PlyFile file = MVGSR_TRY(ply::PlyFile::read(path));
  auto v = MVGSR_TRY(read_ply_vertices(file));
  return PointCloud{.points = std::move(v.points),
                    .normals = std::move(v.normals),
                    .colors = std::move(v.colors)};
}

Result<void> write_mesh_glb(const std::filesystem::path& path, const TriangleMesh& mesh) {
  const std::string ctx = "writing " + path.string();
  if (mesh.vertices.empty())
    return fail(Error(ErrorCode::kInvalidArgument,
                      "mesh has no vertices (glTF cannot store an empty primitive)")
                    .with_context(ctx));
  MVGSR_TRY_VOID_CTX(
      check_attributes(mesh.vertices.size(), mesh.normals.size(), mesh.colors.size(), "mesh"), ctx);
  MVGSR_TRY_VOID_CTX(check_faces(mesh), ctx);

  GlbBuilder b;
  tinygltf::Model& model = b.model();
  model.asset.version = "2.0";
  model.asset.generator = "mvgsr";

  std::vector<Eigen::Vector3f> flipped(mesh.vertices.size());
  std::transform(mesh.vertices.begin(), mesh.vertices.end(), flipped.begin(), flip_yz);
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = b.add_vec3(flipped, true);
  if (!mesh.normals.empty()) {
    std::transform(mesh.normals.begin(), mesh.normals.end(), flipped.begin(), flip_yz);
    prim.attributes["NORMAL"] = b.add_vec3(flipped, false);
  }
  if (!mesh.colors.empty()) {
    // glTF requires COLOR_0 in 0..1.
    std::vector<Eigen::Vector3f> clamped(mesh.colors.size());
    std::transform(
        mesh.colors.begin(), mesh.colors.end(), clamped.begin(),
        [](const Eigen::Vector3f& c) { return Eigen::Vector3f(c.cwiseMax(0.0f).cwiseMin(1.0f)); });
    prim.attributes["COLOR_0"] = b.add_vec3(clamped, false);
  }
  if (!mesh.faces.empty()) {
    prim.indices = b.add_indices(mesh.faces);
    prim.mode = TINYGLTF_MODE_TRIANGLES;
  } else {
    prim.mode = TINYGLTF_MODE_POINTS;
  }
  tinygltf::Material material;
  material.name = "mvgsr_vertex_colour";
  material.pbrMetallicRoughness.metallicFactor = 0.0;
  material.pbrMetallicRoughness.roughnessFactor = 1.0;
  material.doubleSided = true;
  model.materials.push_back(std::move(material));
  prim.material = 0;

  tinygltf::Mesh gmesh;
  gmesh.name = "mesh";
  gmesh.primitives.push_back(std::move(prim));
  model.meshes.push_back(std::move(gmesh));
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(std::move(node));
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(std::move(scene));
  model.defaultScene = 0;

  std::ostringstream stream;
  try {
    tinygltf::TinyGLTF writer;
    if (!writer.WriteGltfSceneToStream(&model, stream, /*prettyPrint=*/false, /*writeBinary=*/true))
      return fail(ErrorCode::kInternal, path.string() + ": tinygltf failed to serialise the mesh");
  } catch (const std::exception& e) {
    return fail(ErrorCode::kInternal,
                path.string() + ": tinygltf failed to serialise the mesh: " + e.what());
  }
  return write_file_atomic(path, std::string_view(stream.view()));
}

Result<TriangleMesh> read_mesh_glb(const std::filesystem::path& path) {
  const auto bytes = MVGSR_TRY(read_file_bytes(path));
  const std::string src = path.string();
  if (bytes.size() > std::numeric_limits<unsigned int>::max())
    return fail(ErrorCode::kUnsupported, src + ": glb files over 4 GiB are not supported");
  tinygltf::Model model;
  std::string err, warn;
  bool loaded = false;
  try {
    tinygltf::TinyGLTF loader;
    loaded = loader.LoadBinaryFromMemory(&model, &err, &warn, bytes.data(),
                                         static_cast<unsigned int>(bytes.size()),
                                         path.parent_path().string());
  } catch (const std::exception& e) {
    err = e.what();
  }
  if (!loaded)
    return fail(ErrorCode::kParse,
                src + ": not a valid glb: " + (err.empty() ? "unknown error" : err));
  if (model.meshes.empty() || model.meshes[0].primitives.empty())
    return fail(ErrorCode::kParse, src + ": glb has no mesh primitive");
  const tinygltf::Primitive& prim = model.meshes[0].primitives[0];
  const int mode = prim.mode < 0 ? TINYGLTF_MODE_TRIANGLES : prim.mode;
  if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_POINTS)
    return fail(ErrorCode::kUnsupported,
                fmt::format("{}: primitive mode {} (only triangles and points)", src, mode));
  const auto pos = prim.attributes.find("POSITION");
  if (pos == prim.attributes.end())
    return fail(ErrorCode::kParse, src + ": primitive has no POSITION");

  TriangleMesh mesh;
  mesh.vertices = MVGSR_TRY(
      read_vec3_attribute(model, pos->second, static_cast<std::size_t>(-1), src, "POSITION", true));
  const std::size_t n = mesh.vertices.size();
  if (const auto it = prim.attributes.find("NORMAL"); it != prim.attributes.end())
    mesh.normals = MVGSR_TRY(read_vec3_attribute(model, it->second, n, src, "NORMAL", true));
  if (const auto it = prim.attributes.find("COLOR_0"); it != prim.attributes.end())
    mesh.colors = MVGSR_TRY(read_vec3_attribute(model, it->second, n, src, "COLOR_0", false));
  if (mode == TINYGLTF_MODE_TRIANGLES) {
    std::vector<double> idx;
    if (prim.indices >= 0) {
      int comps = 0;
      idx = MVGSR_TRY(read_accessor(model, prim.indices, src, "indices", comps));
      if (comps != 1) return fail(ErrorCode::kParse, src + ": indices accessor is not scalar");
    } else {
      idx.resize(n);
      for (std::size_t i = 0; i < n; ++i) idx[i] = static_cast<double>(i);
    }
    if (idx.size() % 3 != 0)
      return fail(ErrorCode::kParse,
                  fmt::format("{}: {} triangle indices is not a multiple of 3", src, idx.size()));
    mesh.faces.resize(idx.size() / 3);
    for (std::size_t i = 0; i < idx.size(); ++i) {
      if (idx[i] < 0 || idx[i] >= static_cast<double>(n))
        return fail(ErrorCode::kParse,
                    fmt::format("{}: index {} out of range for {} vertices", src, idx[i], n));
      mesh.faces[i / 3][static_cast<int>(i % 3)] = static_cast<int>(idx[i]);
    }
  }
  return mesh;
}

Result<void> write_mesh(const std::filesystem::path& path, const TriangleMesh& mesh) {
  const std::string ext = lower_extension(path);
  if (ext == ".ply") return write_mesh_ply(path, mesh);
  if (ext == ".glb") return write_mesh_glb(path, mesh);
  return fail(ErrorCode::kUnsupported,
              path.string() + ": unknown mesh extension (use .ply or .glb)");
}

Result<TriangleMesh> read_mesh(const std::filesystem::path& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".ply") return read_mesh_ply(path);
  if (ext == ".glb") return read_mesh_glb(path);
  return fail(ErrorCode::kUnsupported,
              path.string() + ": unknown mesh extension (use .ply or .glb)");
}

}  // namespace mvgsr
