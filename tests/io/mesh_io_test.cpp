#include "mvgsr/io/mesh_io.h"

#include <doctest/doctest.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "mvgsr/core/fs.h"
#include "test_util.h"

using namespace mvgsr;

namespace {

/// An octahedron: 6 vertices, 8 outward-facing triangles, optional normals and 8-bit colours.
TriangleMesh octahedron(bool normals, bool colors) {
  TriangleMesh m;
  m.vertices = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  for (auto& v : m.vertices) v = v * 0.75f + Eigen::Vector3f(0.125f, -2.5f, 3.0f);
  m.faces = {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
             {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  if (normals) m.normals = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  if (colors)
    for (int i = 0; i < 6; ++i)
      m.colors.emplace_back(static_cast<float>(40 * i) / 255.0f,
                            static_cast<float>(255 - 30 * i) / 255.0f,
                            static_cast<float>(i % 2) * 1.0f);
  return m;
}

void check_same(const TriangleMesh& a, const TriangleMesh& b, float tol) {
  REQUIRE(a.vertices.size() == b.vertices.size());
  REQUIRE(a.normals.size() == b.normals.size());
  REQUIRE(a.colors.size() == b.colors.size());
  CHECK(a.faces == b.faces);
  for (std::size_t i = 0; i < a.vertices.size(); ++i) {
    CHECK((a.vertices[i] - b.vertices[i]).cwiseAbs().maxCoeff() <= tol);
    if (!a.normals.empty()) CHECK((a.normals[i] - b.normals[i]).cwiseAbs().maxCoeff() <= tol);
    if (!a.colors.empty()) CHECK((a.colors[i] - b.colors[i]).cwiseAbs().maxCoeff() <= 1e-6f);
  }
}

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream f(p, std::ios::binary);
  f.write(s.data(), static_cast<std::streamsize>(s.size()));
}

std::string read_all(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

template <typename T>
void put_be(std::string& out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  if constexpr (std::endian::native == std::endian::little) std::reverse(b, b + sizeof(T));
  out.append(b, sizeof(T));
}

}  // namespace

TEST_CASE("io/mesh_io: mesh PLY round trip with and without normals and colours") {
  test::ScratchDir dir("mesh-ply");
  for (const bool normals : {false, true})
    for (const bool colors : {false, true}) {
      CAPTURE(normals);
      CAPTURE(colors);
      const TriangleMesh m = octahedron(normals, colors);
      const auto path = dir / "mesh.ply";
      REQUIRE(write_mesh_ply(path, m));
      const auto r = read_mesh_ply(path);
      REQUIRE_MESSAGE(r, r.error().what());
      check_same(m, *r, 0.0f);
      const std::string bytes = read_all(path);
      const std::size_t end = bytes.find("end_header\n") + 11;
      const std::string header = bytes.substr(0, end);
      CHECK(header.rfind("ply\nformat binary_little_endian 1.0\n", 0) == 0);
      CHECK(
          header.find("element vertex 6\nproperty float x\nproperty float y\nproperty float z\n") !=
          std::string::npos);
      CHECK((header.find("property float nx\nproperty float ny\nproperty float nz\n") !=
             std::string::npos) == normals);
      CHECK((header.find("property uchar red\nproperty uchar green\nproperty uchar blue\n") !=
             std::string::npos) == colors);
      CHECK(header.find("element face 8\nproperty list uchar int vertex_indices\nend_header\n") !=
            std::string::npos);
      const std::size_t row = 12 + (normals ? 12 : 0) + (colors ? 3 : 0);
      CHECK(bytes.size() == end + 6 * row + 8 * 13);
    }
  // Colours are rounded to 8 bits, not truncated.
  TriangleMesh m = octahedron(false, true);
  m.colors[0] = {0.5f, 1.7f, -0.2f};
  REQUIRE(write_mesh_ply(dir / "round.ply", m));
  const auto r = read_mesh_ply(dir / "round.ply");
  REQUIRE(r);
  CHECK(r->colors[0].x() == doctest::Approx(128.0 / 255.0));
  CHECK(r->colors[0].y() == 1.0f);
  CHECK(r->colors[0].z() == 0.0f);
}

TEST_CASE("io/mesh_io: ascii and big-endian meshes from other tools") {
  test::ScratchDir dir("mesh-foreign");
  // MeshLab-style ascii with CRLF, alpha, a quad and uint indices named vertex_index.
  write_text(dir / "ascii.ply",
             "ply\r\nformat ascii 1.0\r\ncomment VCGLIB generated\r\nelement vertex 5\r\n"
             "property float x\r\nproperty float y\r\nproperty float z\r\n"
             "property uchar red\r\nproperty uchar green\r\nproperty uchar blue\r\nproperty uchar "
             "alpha\r\n"
             "element face 2\r\nproperty list uchar uint vertex_index\r\nend_header\r\n"
             "0 0 0 255 0 0 255\r\n1 0 0 0 255 0 255\r\n1 1 0 0 0 255 255\r\n0 1 0 10 20 30 255\r\n"
             "0.5 0.5 1e-1 0 0 0 128\r\n"
             "3 0 1 4\r\n4 0 1 2 3\r\n");
  const auto a = read_mesh_ply(dir / "ascii.ply");
  REQUIRE_MESSAGE(a, a.error().what());
  CHECK(a->vertices.size() == 5);
  CHECK(a->vertices[4] == Eigen::Vector3f(0.5f, 0.5f, 0.1f));
  CHECK(a->normals.empty());
  REQUIRE(a->colors.size() == 5);
  CHECK(a->colors[3].y() == doctest::Approx(20.0 / 255.0));
  // The quad becomes a fan of two triangles with the same winding.
  CHECK(a->faces == std::vector<Eigen::Vector3i>{{0, 1, 4}, {0, 1, 2}, {0, 2, 3}});

  // Big-endian with double coordinates, float colours, normals and int-counted int indices.
  std::string be =
      "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty double x\nproperty double y\n"
      "property double z\nproperty float nx\nproperty float ny\nproperty float nz\n"
      "property float red\nproperty float green\nproperty float blue\n"
      "element face 1\nproperty list int int vertex_indices\nend_header\n";
  for (int i = 0; i < 3; ++i) {
    put_be(be, 1.5 * i), put_be(be, -0.25 * i), put_be(be, 2.0);
    put_be(be, 0.0f), put_be(be, 0.0f), put_be(be, 1.0f);
    put_be(be, 0.1f * static_cast<float>(i)), put_be(be, 0.5f), put_be(be, 1.0f);
  }
  put_be(be, 3), put_be(be, 2), put_be(be, 1), put_be(be, 0);
  write_text(dir / "be.ply", be);
  const auto b = read_mesh_ply(dir / "be.ply");
  REQUIRE_MESSAGE(b, b.error().what());
  CHECK(b->vertices[2] == Eigen::Vector3f(3.0f, -0.5f, 2.0f));
  CHECK(b->normals[1] == Eigen::Vector3f(0, 0, 1));
  CHECK(b->colors[2] == Eigen::Vector3f(0.2f, 0.5f, 1.0f));
  CHECK(b->faces == std::vector<Eigen::Vector3i>{{2, 1, 0}});

  // Errors name the file and the problem.
  write_text(
      dir / "range.ply",
      "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 3\n");
  const auto bad = read_mesh_ply(dir / "range.ply");
  REQUIRE_FALSE(bad);
  CHECK(bad.error().code() == ErrorCode::kParse);
  CHECK(bad.error().what() ==
        (dir / "range.ply").string() + ": face 1 references vertex 3, file has 3 vertices");
  write_text(dir / "partial.ply",
             "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
             "property float z\nproperty float nx\nend_header\n0 0 0 1\n");
  const auto partial = read_mesh_ply(dir / "partial.ply");
  REQUIRE_FALSE(partial);
  CHECK(partial.error().what().find("vertex has 'nx' but no 'ny'") != std::string::npos);
  write_text(dir / "short.ply",
             "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n0 0 0\n1 0\n");
  const auto cut = read_mesh_ply(dir / "short.ply");
  REQUIRE_FALSE(cut);
  CHECK(cut.error().what().find("truncated: ascii vertex data ends in row 1 of 2 (property z)") !=
        std::string::npos);

  TriangleMesh broken = octahedron(true, false);
  broken.faces.push_back({0, 1, 6});
  const auto w = write_mesh_ply(dir / "broken.ply", broken);
  REQUIRE_FALSE(w);
  CHECK(w.error().code() == ErrorCode::kInvalidArgument);
  CHECK(w.error().what().find("face 8 references vertex 6") != std::string::npos);
  broken = octahedron(true, false);
  broken.normals.pop_back();
  CHECK_FALSE(write_mesh_ply(dir / "broken.ply", broken));
  CHECK_FALSE(fs::exists(dir / "broken.ply"));
}

TEST_CASE("io/mesh_io: point cloud round trip and faces of a mesh file are ignored") {
  test::ScratchDir dir("cloud");
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-5.0f, 5.0f);
  PointCloud pc;
  for (int i = 0; i < 100; ++i) {
    pc.points.emplace_back(u(rng), u(rng), u(rng));
    pc.normals.push_back(Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized());
    pc.colors.emplace_back(static_cast<float>(i) / 255.0f, 1.0f, 0.0f);
  }
  REQUIRE(write_point_cloud_ply(dir / "pc.ply", pc));
  const std::string bytes = read_all(dir / "pc.ply");
  CHECK(bytes.find("element face") == std::string::npos);
  const auto r = read_point_cloud_ply(dir / "pc.ply");
  REQUIRE_MESSAGE(r, r.error().what());
  CHECK(r->points == pc.points);
  CHECK(r->normals == pc.normals);
  REQUIRE(r->colors.size() == pc.colors.size());
  for (std::size_t i = 0; i < pc.colors.size(); ++i)
    CHECK((r->colors[i] - pc.colors[i]).norm() < 1e-6f);
  PointCloud bare{.points = pc.points, .normals = {}, .colors = {}};
  REQUIRE(write_point_cloud_ply(dir / "bare.ply", bare));
  const auto rb = read_point_cloud_ply(dir / "bare.ply");
  REQUIRE(rb);
  CHECK(rb->points == pc.points);
  CHECK(rb->normals.empty());
  CHECK(rb->colors.empty());

  REQUIRE(write_mesh_ply(dir / "mesh.ply", octahedron(true, true)));
  const auto from_mesh = read_point_cloud_ply(dir / "mesh.ply");
  REQUIRE(from_mesh);
  CHECK(from_mesh->points == octahedron(false, false).vertices);
  const auto as_mesh = read_mesh_ply(dir / "pc.ply");
  REQUIRE(as_mesh);
  CHECK(as_mesh->faces.empty());
}

TEST_CASE("io/mesh_io: glb export reads back with tinygltf and is flipped to the glTF y-up axes") {
  test::ScratchDir dir("glb");
  const TriangleMesh m = octahedron(true, true);
  const auto path = dir / "mesh.glb";
  REQUIRE(write_mesh_glb(path, m));

  // Container: "glTF", version 2, total length, then a JSON chunk.
  const std::string bytes = read_all(path);
  REQUIRE(bytes.size() >= 20);
  std::uint32_t version = 0, length = 0;
  std::memcpy(&version, bytes.data() + 4, 4);
  std::memcpy(&length, bytes.data() + 8, 4);
  CHECK(bytes.substr(0, 4) == "glTF");
  CHECK(version == 2);
  CHECK(length == bytes.size());

  // Raw tinygltf load: the stored data are in glTF axes (x, -y, -z).
  tinygltf::Model model;
  std::string err, warn;
  tinygltf::TinyGLTF loader;
  REQUIRE_MESSAGE(loader.LoadBinaryFromFile(&model, &err, &warn, path.string()), err);
  REQUIRE(model.buffers.size() == 1);
  REQUIRE(model.meshes.size() == 1);
  REQUIRE(model.nodes.size() == 1);
  REQUIRE(model.scenes.size() == 1);
  const auto& prim = model.meshes[0].primitives.at(0);
  CHECK(prim.mode == TINYGLTF_MODE_TRIANGLES);
  const auto& pos = model.accessors.at(static_cast<std::size_t>(prim.attributes.at("POSITION")));
  CHECK(pos.count == 6);
  CHECK(pos.componentType == TINYGLTF_COMPONENT_TYPE_FLOAT);
  REQUIRE(pos.minValues.size() == 3);
  CHECK(pos.minValues[0] == doctest::Approx(0.125 - 0.75));
  CHECK(pos.maxValues[1] == doctest::Approx(2.5 + 0.75));  // y negated
  CHECK(pos.minValues[2] == doctest::Approx(-3.0 - 0.75));
  const auto& view = model.bufferViews.at(static_cast<std::size_t>(pos.bufferView));
  float first[3];
  std::memcpy(first, model.buffers[0].data.data() + view.byteOffset + pos.byteOffset,
              sizeof(first));
  CHECK(first[0] == m.vertices[0].x());
  CHECK(first[1] == -m.vertices[0].y());
  CHECK(first[2] == -m.vertices[0].z());
  const auto& idx = model.accessors.at(static_cast<std::size_t>(prim.indices));
  CHECK(idx.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
  CHECK(idx.count == 24);
  CHECK(prim.attributes.count("NORMAL") == 1);
  CHECK(prim.attributes.count("COLOR_0") == 1);

  // Our reader undoes the flip.
  const auto r = read_mesh_glb(path);
  REQUIRE_MESSAGE(r, r.error().what());
  check_same(m, *r, 1e-6f);
  const auto via_dispatch = read_mesh(path);
  REQUIRE(via_dispatch);
  CHECK(via_dispatch->faces == m.faces);

  // A mesh without faces is stored as points; without attributes it still loads.
  TriangleMesh points;
  points.vertices = m.vertices;
  REQUIRE(write_mesh(dir / "points.GLB", points));
  const auto rp = read_mesh_glb(dir / "points.GLB");
  REQUIRE_MESSAGE(rp, rp.error().what());
  check_same(points, *rp, 1e-6f);
  CHECK_FALSE(write_mesh_glb(dir / "empty.glb", TriangleMesh{}));
  CHECK(write_mesh(dir / "mesh.obj", m).error().code() == ErrorCode::kUnsupported);
  write_text(dir / "junk.glb", "this is not a glb file");
  const auto junk = read_mesh_glb(dir / "junk.glb");
  REQUIRE_FALSE(junk);
  CHECK(junk.error().what().find("junk.glb: not a valid glb") != std::string::npos);
}

TEST_CASE("io/mesh_io: glb accessors whose count or offsets wrap are refused, not read") {
  test::ScratchDir dir("glb-bad");
  const auto good = dir / "mesh.glb";
  REQUIRE(write_mesh_glb(good, octahedron(true, true)));
  // Each case edits one field of the POSITION accessor or its view and rewrites the file with
  // tinygltf's own writer (which checks nothing of the kind; offsets and lengths it cannot store
  // past 2^63, so those stay in range here and only the count wraps).
  const auto crafted = [&](const char* name, auto&& edit) {
    tinygltf::Model model;
    std::string err, warn;
    tinygltf::TinyGLTF io;
    REQUIRE_MESSAGE(io.LoadBinaryFromFile(&model, &err, &warn, good.string()), err);
    const auto& prim = model.meshes.at(0).primitives.at(0);
    auto& acc = model.accessors.at(static_cast<std::size_t>(prim.attributes.at("POSITION")));
    edit(acc, model.bufferViews.at(static_cast<std::size_t>(acc.bufferView)));
    const auto path = dir / name;
    REQUIRE(io.WriteGltfSceneToFile(&model, path.string(), false, true, false, true));
    return read_mesh_glb(path);
  };
  // (2^64 + 2) / 3 VEC3 floats: 12·(count − 1) + 12 wraps to 8 bytes past the start, and
  // count · 3 to 2 values.
  const auto wrap = crafted("wrap.glb", [](tinygltf::Accessor& a, tinygltf::BufferView&) {
    a.count = 6148914691236517206ull;
  });
  REQUIRE_FALSE(wrap);
  CHECK(wrap.error().what().find("wrap.glb: POSITION") != std::string::npos);
  CHECK(wrap.error().what().find("runs past its buffer") != std::string::npos);
  const auto long_count =
      crafted("count.glb", [](tinygltf::Accessor& a, tinygltf::BufferView&) { a.count = 1000; });
  REQUIRE_FALSE(long_count);
  CHECK(long_count.error().what().find("runs past its buffer") != std::string::npos);
  const auto offset = crafted("offset.glb", [](tinygltf::Accessor& a, tinygltf::BufferView&) {
    a.byteOffset = std::size_t{1} << 20;
  });
  REQUIRE_FALSE(offset);
  CHECK(offset.error().what().find("offset.glb: POSITION") != std::string::npos);
  const auto view = crafted("view.glb", [](tinygltf::Accessor&, tinygltf::BufferView& v) {
    v.byteLength = std::size_t{1} << 20;
  });
  REQUIRE_FALSE(view);
  CHECK(view.error().what().find("view.glb: POSITION") != std::string::npos);
}

TEST_CASE("io/mesh_io: glb JSON chunk checked by an independent reader") {
  if (!test::have_command("/usr/bin/python3")) {
    MESSAGE("skipped: /usr/bin/python3 not available");
    return;
  }
  test::ScratchDir dir("glb-py");
  const auto path = dir / "mesh.glb";
  REQUIRE(write_mesh_glb(path, octahedron(true, true)));
  // Only the standard library: parse the GLB container and its JSON by hand.
  const auto script = dir / "check.py";
  write_text(script, R"(import json, struct, sys
data = open(sys.argv[1], 'rb').read()
magic, version, length = struct.unpack_from('<4sII', data, 0)
assert magic == b'glTF' and version == 2 and length == len(data)
jlen, jtype = struct.unpack_from('<II', data, 12)
assert jtype == 0x4E4F534A
gltf = json.loads(data[20:20 + jlen])
blen, btype = struct.unpack_from('<II', data, 20 + jlen)
assert btype == 0x004E4942
binary = data[28 + jlen:28 + jlen + blen]
prim = gltf['meshes'][0]['primitives'][0]
acc = gltf['accessors'][prim['attributes']['POSITION']]
view = gltf['bufferViews'][acc['bufferView']]
assert acc['componentType'] == 5126 and acc['type'] == 'VEC3'
xyz = struct.unpack_from('<%df' % (3 * acc['count']), binary, view.get('byteOffset', 0) + acc.get('byteOffset', 0))
for k in range(3):
    vals = xyz[k::3]
    assert abs(min(vals) - acc['min'][k]) < 1e-6 and abs(max(vals) - acc['max'][k]) < 1e-6
assert gltf['accessors'][prim['indices']]['componentType'] == 5125
assert gltf['scenes'][gltf.get('scene', 0)]['nodes'] == [0]
print(acc['count'], '%.6f' % xyz[1])
)");
  const auto out = dir / "out.txt";
  REQUIRE(test::run_command("/usr/bin/python3 " + script.string() + " " + path.string() + " > " +
                            out.string()) == 0);
  // Vertex 0 is (0.875, -2.5, 3.0) in OpenCV axes, so y is stored as 2.5.
  CHECK(read_all(out) == "6 2.500000\n");
  const bool trimesh =
      test::run_command("/usr/bin/python3 -c 'import trimesh' >/dev/null 2>&1") == 0;
  if (trimesh) {
    const std::string cmd =
        "/usr/bin/python3 -c \"import trimesh,sys; m=trimesh.load(sys.argv[1], force='mesh'); "
        "sys.exit(0 if len(m.vertices)==6 and len(m.faces)==8 else 1)\" " +
        path.string();
    CHECK(test::run_command(cmd) == 0);
  } else {
    MESSAGE("trimesh not installed: only the standard-library reader was used");
  }
}

TEST_CASE("io/mesh_io: Open3D reads our mesh PLY and we read Open3D's (binary and ascii)") {
  if (!test::have_command("/usr/bin/python3") ||
      test::run_command("/usr/bin/python3 -c 'import open3d' >/dev/null 2>&1") != 0) {
    MESSAGE("skipped: open3d is not importable by /usr/bin/python3");
    return;
  }
  test::ScratchDir dir("mesh-open3d");
  // "read IN OUT": Open3D reads IN and dumps it to OUT. "write DIR": Open3D builds a sphere with
  // normals and colours, writes DIR/o3d_{bin,ascii}.ply and dumps what it reads back from each.
  // Dump: "nv nt nn nc", then vertex, normal and colour rows (%.9g), then triangle rows.
  const auto script = dir / "o3d.py";
  write_text(script, R"(import sys
import numpy as np
import open3d as o3d

def dump(mesh, path):
    v = np.asarray(mesh.vertices)
    t = np.asarray(mesh.triangles)
    n = np.asarray(mesh.vertex_normals) if mesh.has_vertex_normals() else np.zeros((0, 3))
    c = np.asarray(mesh.vertex_colors) if mesh.has_vertex_colors() else np.zeros((0, 3))
    with open(path, 'w') as f:
        f.write('%d %d %d %d\n' % (len(v), len(t), len(n), len(c)))
        for rows in (v, n, c):
            for r in rows:
                f.write('%.9g %.9g %.9g\n' % tuple(r))
        for r in t:
            f.write('%d %d %d\n' % tuple(r))

if sys.argv[1] == 'read':
    dump(o3d.io.read_triangle_mesh(sys.argv[2]), sys.argv[3])
else:
    m = o3d.geometry.TriangleMesh.create_sphere(radius=1.5, resolution=12)
    m.translate((0.25, -1.0, 4.0))
    m.compute_vertex_normals()
    v = np.asarray(m.vertices)
    m.vertex_colors = o3d.utility.Vector3dVector(
        np.clip(np.stack([0.5 + 0.3 * v[:, 0], 0.2 + 0.1 * (v[:, 1] + 2.5),
                          (v[:, 2] - 2.5) / 3.0], axis=1), 0.0, 1.0))
    for name, ascii in (('o3d_bin', False), ('o3d_ascii', True)):
        path = sys.argv[2] + '/' + name + '.ply'
        assert o3d.io.write_triangle_mesh(path, m, write_ascii=ascii)
        dump(o3d.io.read_triangle_mesh(path), sys.argv[2] + '/' + name + '.txt')
)");
  const auto python = "/usr/bin/python3 " + script.string() + " ";
  const auto load_dump = [](const fs::path& p) {
    std::ifstream f(p);
    std::size_t nv = 0, nt = 0, nn = 0, nc = 0;
    f >> nv >> nt >> nn >> nc;
    TriangleMesh m;
    const auto read_rows = [&f](std::vector<Eigen::Vector3f>& rows, std::size_t count) {
      for (std::size_t i = 0; i < count; ++i) {
        double x = 0, y = 0, z = 0;
        f >> x >> y >> z;
        rows.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
      }
    };
    read_rows(m.vertices, nv);
    read_rows(m.normals, nn);
    read_rows(m.colors, nc);
    for (std::size_t i = 0; i < nt; ++i) {
      int a = 0, b = 0, c = 0;
      f >> a >> b >> c;
      m.faces.emplace_back(a, b, c);
    }
    REQUIRE_MESSAGE(!f.fail(), "cannot parse Open3D dump " << p.string());
    return m;
  };
  const auto check_close = [](const TriangleMesh& ref, const TriangleMesh& got, float col_tol) {
    REQUIRE(got.vertices.size() == ref.vertices.size());
    REQUIRE(got.normals.size() == ref.normals.size());
    REQUIRE(got.colors.size() == ref.colors.size());
    CHECK(got.faces == ref.faces);
    float pos = 0, nrm = 0, col = 0;
    for (std::size_t i = 0; i < ref.vertices.size(); ++i) {
      pos = std::max(pos, (got.vertices[i] - ref.vertices[i]).cwiseAbs().maxCoeff());
      nrm = std::max(nrm, (got.normals[i] - ref.normals[i]).cwiseAbs().maxCoeff());
      col = std::max(col, (got.colors[i] - ref.colors[i]).cwiseAbs().maxCoeff());
    }
    CHECK(pos <= 1e-6f);
    CHECK(nrm <= 1e-6f);
    CHECK(col <= col_tol);
  };

  // (1) Our writer, Open3D's reader: a wavy 20 × 16 grid with normals and unquantised colours.
  TriangleMesh grid;
  constexpr int kW = 20, kH = 16;
  for (int j = 0; j < kH; ++j)
    for (int i = 0; i < kW; ++i) {
      const float x = -1.3f + 0.137f * static_cast<float>(i);
      const float y = 0.7f - 0.093f * static_cast<float>(j);
      const float z = 3.0f + 0.2f * std::sin(2.0f * x) * std::cos(3.0f * y);
      grid.vertices.emplace_back(x, y, z);
      const Eigen::Vector3f dz(-0.4f * std::cos(2.0f * x) * std::cos(3.0f * y),
                               0.6f * std::sin(2.0f * x) * std::sin(3.0f * y), 1.0f);
      grid.normals.push_back(dz.normalized());
      grid.colors.emplace_back(static_cast<float>(i) / (kW - 1), static_cast<float>(j) / (kH - 1),
                               0.5f + 0.5f * std::sin(x * y));
    }
  for (int j = 0; j + 1 < kH; ++j)
    for (int i = 0; i + 1 < kW; ++i) {
      const int a = j * kW + i;
      grid.faces.emplace_back(a, a + 1, a + kW + 1);
      grid.faces.emplace_back(a, a + kW + 1, a + kW);
    }
  REQUIRE(write_mesh_ply(dir / "ours.ply", grid));
  REQUIRE(test::run_command(python + "read " + (dir / "ours.ply").string() + " " +
                            (dir / "ours.txt").string()) == 0);
  const TriangleMesh seen = load_dump(dir / "ours.txt");
  CHECK(seen.faces.size() == std::size_t{2 * (kW - 1) * (kH - 1)});
  check_close(grid, seen, 1.0f / 255.0f);

  // (2) Open3D's writer, our reader, in both encodings, against what Open3D reads back.
  REQUIRE(test::run_command(python + "write " + dir.path().string()) == 0);
  for (const std::string name : {"o3d_bin", "o3d_ascii"}) {
    CAPTURE(name);
    const std::string header = read_all(dir / (name + ".ply")).substr(0, 40);
    CHECK(header.rfind(name == "o3d_bin" ? "ply\nformat binary_little_endian 1.0\n"
                                         : "ply\nformat ascii 1.0\n",
                       0) == 0);
    const TriangleMesh ref = load_dump(dir / (name + ".txt"));
    CHECK(ref.vertices.size() > 200);
    const auto r = read_mesh_ply(dir / (name + ".ply"));
    REQUIRE_MESSAGE(r, r.error().what());
    check_close(ref, *r, 1e-6f);
  }
}
