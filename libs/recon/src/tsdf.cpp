#include "mvgsr/recon/tsdf.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "marching_cubes.h"
#include "mvgsr/core/parallel.h"

namespace mvgsr::recon {

namespace {

constexpr int kB = kTsdfBlockSize;
constexpr int kV = kTsdfBlockVoxels;

// Block keys pack three 21-bit coordinates (offset by 2^20) into 64 bits: ±1M blocks per axis,
// e.g. ±16 km at voxel 0.002, far beyond any depth_trunc.
constexpr int kKeyBits = 21;
constexpr std::uint64_t kKeyMask = (std::uint64_t{1} << kKeyBits) - 1;
constexpr std::int64_t kKeyOffset = std::int64_t{1} << (kKeyBits - 1);
constexpr double kMaxBlockCoord = static_cast<double>(kKeyOffset - 2);

std::uint64_t pack_key(const Eigen::Vector3i& b) {
  const auto u = [](int v) { return static_cast<std::uint64_t>(v + kKeyOffset) & kKeyMask; };
  return u(b.x()) << (2 * kKeyBits) | u(b.y()) << kKeyBits | u(b.z());
}

Eigen::Vector3i unpack_key(std::uint64_t key) {
  const auto s = [](std::uint64_t v) {
    return static_cast<int>(static_cast<std::int64_t>(v & kKeyMask) - kKeyOffset);
  };
  return {s(key >> (2 * kKeyBits)), s(key >> kKeyBits), s(key)};
}

bool addressable(const Vec3& p_in_blocks) {
  return p_in_blocks.allFinite() && p_in_blocks.cwiseAbs().maxCoeff() < kMaxBlockCoord;
}

constexpr int voxel_index(int i, int j, int k) {
  return i + kB * (j + kB * k);
}

/// Appends the keys of the blocks that the segment a → b (in block units) passes through, in
/// order (a 3D DDA that steps only towards the last block, so it ends there despite rounding).
void blocks_on_segment(const Vec3& a, const Vec3& b, std::vector<std::uint64_t>& out) {
  Eigen::Vector3i cell(static_cast<int>(std::floor(a.x())), static_cast<int>(std::floor(a.y())),
                       static_cast<int>(std::floor(a.z())));
  const Eigen::Vector3i last(static_cast<int>(std::floor(b.x())),
                             static_cast<int>(std::floor(b.y())),
                             static_cast<int>(std::floor(b.z())));
  const Vec3 d = b - a;
  std::array<int, 3> step{};
  std::array<double, 3> t_max{}, t_delta{};
  for (int i = 0; i < 3; ++i) {
    const auto u = static_cast<std::size_t>(i);
    if (d[i] > 0) {
      step[u] = 1;
      t_max[u] = (cell[i] + 1 - a[i]) / d[i];
      t_delta[u] = 1 / d[i];
    } else if (d[i] < 0) {
      step[u] = -1;
      t_max[u] = (cell[i] - a[i]) / d[i];
      t_delta[u] = -1 / d[i];
    } else {
      t_max[u] = t_delta[u] = std::numeric_limits<double>::infinity();
    }
  }
  out.push_back(pack_key(cell));
  while (cell != last) {
    int axis = -1;
    for (int i = 0; i < 3; ++i)
      if (cell[i] != last[i] &&
          (axis < 0 || t_max[static_cast<std::size_t>(i)] < t_max[static_cast<std::size_t>(axis)]))
        axis = i;
    const auto u = static_cast<std::size_t>(axis);
    cell[axis] += cell[axis] < last[axis] ? 1 : -1;
    t_max[u] += t_delta[u];
    out.push_back(pack_key(cell));
  }
}

/// For each cube edge: the corner it starts from (the one with the smaller coordinate) and the
/// axis it runs along.
struct EdgeStart {
  int corner;
  int axis;
};
constexpr std::array<EdgeStart, 12> edge_starts() {
  std::array<EdgeStart, 12> out{};
  for (std::size_t e = 0; e < 12; ++e) {
    const auto& [a, b] = mc::kEdgeCorners[e];
    const auto& oa = mc::kCornerOffset[static_cast<std::size_t>(a)];
    const auto& ob = mc::kCornerOffset[static_cast<std::size_t>(b)];
    for (int axis = 0; axis < 3; ++axis) {
      const auto u = static_cast<std::size_t>(axis);
      if (oa[u] != ob[u]) out[e] = {oa[u] < ob[u] ? a : b, axis};
    }
  }
  return out;
}
constexpr std::array<EdgeStart, 12> kEdgeStart = edge_starts();

}  // namespace

Result<void> TsdfOptions::validate() const {
  if (!(voxel_size > 0) || !std::isfinite(voxel_size))
    return fail(ErrorCode::kInvalidArgument, "tsdf: voxel_size must be > 0");
  if (!(sdf_trunc >= 0) || !std::isfinite(sdf_trunc))
    return fail(ErrorCode::kInvalidArgument, "tsdf: sdf_trunc must be >= 0 (0 = 4 voxels)");
  if (!(depth_trunc > 0)) return fail(ErrorCode::kInvalidArgument, "tsdf: depth_trunc must be > 0");
  if (!(min_alpha >= 0 && min_alpha <= 1))
    return fail(ErrorCode::kInvalidArgument, "tsdf: min_alpha must be in [0, 1]");
  if (threads < 0) return fail(ErrorCode::kInvalidArgument, "tsdf: threads must be >= 0");
  return ok();
}

/// Voxel data per block: structure-of-arrays, one allocation per block and array kind, so adding
/// blocks never moves existing ones (no reallocation peak).
struct TsdfVolume::Storage {
  struct Geometry {
    std::array<float, kV> tsdf;
    std::array<float, kV> weight;
  };
  struct Color {
    std::array<float, 3 * kV> rgb;  ///< planar: channel c of voxel v at c * kV + v
  };
  std::vector<std::unique_ptr<Geometry>> geometry;
  std::vector<std::unique_ptr<Color>> color;  ///< empty without colours
  std::vector<std::uint32_t> stamp;           ///< last frame that touched each block
  std::uint32_t frame = 0;
};

TsdfVolume::TsdfVolume(const TsdfOptions& options)
    : options_(options), storage_(std::make_unique<Storage>()) {}
TsdfVolume::~TsdfVolume() = default;
TsdfVolume::TsdfVolume(TsdfVolume&&) noexcept = default;
TsdfVolume& TsdfVolume::operator=(TsdfVolume&&) noexcept = default;

Result<TsdfVolume> TsdfVolume::create(const TsdfOptions& options) {
  MVGSR_TRY_VOID(options.validate());
  return TsdfVolume(options);
}

std::int32_t TsdfVolume::find_block(std::uint64_t key) const {
  const auto it = index_.find(key);
  return it == index_.end() ? -1 : it->second;
}

std::size_t TsdfVolume::bytes_per_block() const {
  return sizeof(Storage::Geometry) + (options_.colors ? sizeof(Storage::Color) : 0);
}

std::size_t TsdfVolume::memory_bytes() const {
  // libstdc++'s unordered_map: one bucket pointer per bucket, one heap node (next pointer + key +
  // value, rounded by malloc to 32 bytes) per entry.
  const std::size_t map_bytes = index_.bucket_count() * sizeof(void*) + index_.size() * 32;
  const std::size_t per_block_index =
      sizeof(std::uint64_t) + sizeof(std::uint32_t) + sizeof(void*) * (options_.colors ? 2 : 1);
  return block_count() * (bytes_per_block() + per_block_index) + map_bytes;
}

std::pair<float, float> TsdfVolume::voxel(const Eigen::Vector3i& g) const {
  const auto floor_div = [](int a) { return a >= 0 ? a / kB : -((-a + kB - 1) / kB); };
  const Eigen::Vector3i b(floor_div(g.x()), floor_div(g.y()), floor_div(g.z()));
  // Outside the packable range a key would alias another block's (b and b − 2^21 share one).
  if (b.cwiseAbs().maxCoeff() > kMaxBlockCoord) return {0.f, 0.f};
  const std::int32_t idx = find_block(pack_key(b));
  if (idx < 0) return {0.f, 0.f};
  const Eigen::Vector3i l = g - kB * b;
  const int v = voxel_index(l.x(), l.y(), l.z());
  const auto& geo = *storage_->geometry[static_cast<std::size_t>(idx)];
  return {geo.tsdf[static_cast<std::size_t>(v)], geo.weight[static_cast<std::size_t>(v)]};
}

Result<TsdfFrameStats> TsdfVolume::integrate(const Camera& camera, const ImageF& depth,
                                             const ImageF& rgb, const ImageF* alpha,
                                             const ImageU8* mask) {
  MVGSR_TRY_VOID_CTX(camera.intrinsics.validate(), "tsdf integrate");
  const Intrinsics& K = camera.intrinsics;
  const int w = K.width, h = K.height;
  const auto check_size = [&](int iw, int ih, int channels, int want,
                              const char* what) -> Result<void> {
    if (iw != w || ih != h || channels != want)
      return fail(ErrorCode::kInvalidArgument,
                  std::string("tsdf integrate: ") + what + " is " + std::to_string(iw) + "x" +
                      std::to_string(ih) + "x" + std::to_string(channels) + ", expected " +
                      std::to_string(w) + "x" + std::to_string(h) + "x" + std::to_string(want));
    return ok();
  };
  MVGSR_TRY_VOID(check_size(depth.width(), depth.height(), depth.channels(), 1, "depth"));
  if (options_.colors)
    MVGSR_TRY_VOID(check_size(rgb.width(), rgb.height(), rgb.channels(), 3, "rgb"));
  if (alpha)
    MVGSR_TRY_VOID(check_size(alpha->width(), alpha->height(), alpha->channels(), 1, "alpha"));
  if (mask) MVGSR_TRY_VOID(check_size(mask->width(), mask->height(), mask->channels(), 1, "mask"));

  const double vs = options_.voxel_size, trunc = options_.truncation();
  const double block_len = vs * kB;
  const Mat3& R = camera.cam_from_world.R;
  const Vec3& t = camera.cam_from_world.t;
  const Mat3 Rt = R.transpose();
  const Vec3 centre = camera.center_in_world();
  const auto wz = static_cast<std::size_t>(w);

  // 1. Valid depth per pixel, and the blocks along each valid ray's truncation band.
  std::vector<float> valid(wz * static_cast<std::size_t>(h), 0.f);
  std::vector<std::vector<std::uint64_t>> row_keys(static_cast<std::size_t>(h));
  std::vector<std::size_t> row_valid(static_cast<std::size_t>(h), 0),
      row_skipped(static_cast<std::size_t>(h), 0);
  const auto depth_trunc = static_cast<float>(options_.depth_trunc);
  const auto min_alpha = static_cast<float>(options_.min_alpha);
  parallel_for(h, options_.threads, [&](std::int64_t y64) {
    const int y = static_cast<int>(y64);
    const auto yu = static_cast<std::size_t>(y);
    auto& keys = row_keys[yu];
    for (int x = 0; x < w; ++x) {
      const float d = depth.at(x, y);
      if (!(d > 0 && d <= depth_trunc)) continue;
      if (alpha && !(alpha->at(x, y) >= min_alpha)) continue;
      if (mask && mask->at(x, y) < 128) continue;
      ++row_valid[yu];
      const Vec3 dir_cam((x + 0.5 - K.cx) / K.fx, (y + 0.5 - K.cy) / K.fy, 1.0);
      const Vec3 dir = Rt * dir_cam;
      const Vec3 p = centre + static_cast<double>(d) * dir;
      const Vec3 u = dir.normalized();
      const Vec3 a = (p - trunc * u) / block_len, b = (p + trunc * u) / block_len;
      if (!addressable(a) || !addressable(b)) {
        ++row_skipped[yu];
        continue;
      }
      valid[yu * wz + static_cast<std::size_t>(x)] = d;
      blocks_on_segment(a, b, keys);
    }
    std::sort(keys.begin(), keys.end());
    keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  });

  // 2. Allocation (serial, in row order: block indices do not depend on the thread count).
  TsdfFrameStats stats;
  Storage& st = *storage_;
  const std::uint32_t frame = ++st.frame;
  std::vector<std::int32_t> touched;
  for (int y = 0; y < h; ++y) {
    const auto yu = static_cast<std::size_t>(y);
    stats.valid_pixels += row_valid[yu];
    stats.skipped_pixels += row_skipped[yu];
    for (const std::uint64_t key : row_keys[yu]) {
      auto [it, inserted] = index_.try_emplace(key, static_cast<std::int32_t>(keys_.size()));
      if (inserted) {
        keys_.push_back(key);
        st.geometry.push_back(std::make_unique<Storage::Geometry>());
        if (options_.colors) st.color.push_back(std::make_unique<Storage::Color>());
        st.stamp.push_back(0);
        ++stats.new_blocks;
      }
      auto& stamp = st.stamp[static_cast<std::size_t>(it->second)];
      if (stamp != frame) {
        stamp = frame;
        touched.push_back(it->second);
      }
    }
    row_keys[yu] = {};
  }
  stats.touched_blocks = touched.size();

  // 3. Projective update, in parallel over the touched blocks (each voxel has one writer).
  std::vector<float> ray_x(wz), ray_y(static_cast<std::size_t>(h));
  for (int x = 0; x < w; ++x)
    ray_x[static_cast<std::size_t>(x)] = static_cast<float>((x + 0.5 - K.cx) / K.fx);
  for (int y = 0; y < h; ++y)
    ray_y[static_cast<std::size_t>(y)] = static_cast<float>((y + 0.5 - K.cy) / K.fy);
  const auto fx = static_cast<float>(K.fx), fy = static_cast<float>(K.fy);
  const auto cx = static_cast<float>(K.cx), cy = static_cast<float>(K.cy);
  const auto wf = static_cast<float>(w), hf = static_cast<float>(h);
  const auto trunc_f = static_cast<float>(trunc), inv_trunc = static_cast<float>(1.0 / trunc);
  const Eigen::Vector3f step_i = (R.col(0) * vs).cast<float>();
  const bool colors = options_.colors;
  parallel_for(static_cast<std::int64_t>(touched.size()), options_.threads, [&](std::int64_t n) {
    const auto b = static_cast<std::size_t>(touched[static_cast<std::size_t>(n)]);
    Storage::Geometry& geo = *st.geometry[b];
    float* col = colors ? st.color[b]->rgb.data() : nullptr;
    const Eigen::Vector3i bc = unpack_key(keys_[b]);
    const Vec3 origin = (bc.cast<double>() * kB + Vec3::Constant(0.5)) * vs;  // voxel (0,0,0)
    const Vec3 origin_cam = R * origin + t;
    for (int k = 0; k < kB; ++k)
      for (int j = 0; j < kB; ++j) {
        Eigen::Vector3f p = (origin_cam + (R.col(1) * j + R.col(2) * k) * vs).cast<float>();
        const int row = voxel_index(0, j, k);
        for (int i = 0; i < kB; ++i, p += step_i) {
          if (p.z() <= 0) continue;
          const float inv_z = 1.f / p.z();
          const float u = fx * p.x() * inv_z + cx, v = fy * p.y() * inv_z + cy;
          if (!(u >= 0 && u < wf && v >= 0 && v < hf)) continue;
          const auto px = static_cast<std::size_t>(u), py = static_cast<std::size_t>(v);
          const float d = valid[py * wz + px];
          if (d <= 0) continue;
          const float rx = ray_x[px], ry = ray_y[py];
          const float sdf = (d - p.z()) * std::sqrt(1.f + rx * rx + ry * ry);
          if (sdf <= -trunc_f) continue;
          const float tsdf = std::min(1.f, sdf * inv_trunc);
          const auto vi = static_cast<std::size_t>(row + i);
          const float wt = geo.weight[vi], inv = 1.f / (wt + 1.f);
          geo.tsdf[vi] = (geo.tsdf[vi] * wt + tsdf) * inv;
          if (col)
            for (std::size_t c = 0; c < 3; ++c) {
              float& cv = col[c * kV + vi];
              cv = (cv * wt +
                    rgb.at(static_cast<int>(px), static_cast<int>(py), static_cast<int>(c))) *
                   inv;
            }
          geo.weight[vi] = wt + 1.f;
        }
      }
  });
  return stats;
}

TriangleMesh TsdfVolume::extract_mesh(const MeshExtractOptions& o) const {
  const std::size_t nb = keys_.size();
  const Storage& st = *storage_;
  const double vs = options_.voxel_size;
  const bool colors = options_.colors;

  // Neighbour blocks at offsets (dx, dy, dz) ∈ {0, 1}³, slot dx + 2·dy + 4·dz; −1 = none.
  std::vector<std::array<std::int32_t, 8>> nbr(nb);
  parallel_for(static_cast<std::int64_t>(nb), o.threads, [&](std::int64_t b) {
    const Eigen::Vector3i bc = unpack_key(keys_[static_cast<std::size_t>(b)]);
    auto& n = nbr[static_cast<std::size_t>(b)];
    for (int s = 0; s < 8; ++s)
      n[static_cast<std::size_t>(s)] =
          s == 0 ? static_cast<std::int32_t>(b)
                 : find_block(pack_key(bc + Eigen::Vector3i(s & 1, s >> 1 & 1, s >> 2 & 1)));
  });
  // A voxel at local coordinates that may lie one past the block: (block, voxel index) or block −1.
  const auto locate = [&](std::size_t b, int i, int j, int k) {
    const int slot = (i >= kB ? 1 : 0) | (j >= kB ? 2 : 0) | (k >= kB ? 4 : 0);
    return std::pair<std::int32_t, int>{nbr[b][static_cast<std::size_t>(slot)],
                                        voxel_index(i % kB, j % kB, k % kB)};
  };

  // Pass 1: one vertex per grid edge with a sign change between two observed voxels, owned by the
  // block of the edge's lower voxel; edge id = voxel index · 3 + axis (sorted by construction).
  struct BlockVertices {
    std::vector<std::uint16_t> edge;
    std::vector<Eigen::Vector3f> position, color;
  };
  std::vector<BlockVertices> verts(nb);
  parallel_for(static_cast<std::int64_t>(nb), o.threads, [&](std::int64_t b64) {
    const auto b = static_cast<std::size_t>(b64);
    const auto& geo = *st.geometry[b];
    const Eigen::Vector3i bc = unpack_key(keys_[b]);
    const Vec3 origin = (bc.cast<double>() * kB + Vec3::Constant(0.5)) * vs;
    auto& out = verts[b];
    for (int k = 0; k < kB; ++k)
      for (int j = 0; j < kB; ++j)
        for (int i = 0; i < kB; ++i) {
          const int v0 = voxel_index(i, j, k);
          const float w0 = geo.weight[static_cast<std::size_t>(v0)];
          if (w0 == 0) continue;
          const float f0 = geo.tsdf[static_cast<std::size_t>(v0)];
          for (int axis = 0; axis < 3; ++axis) {
            const auto [nb1, v1] = locate(b, i + (axis == 0), j + (axis == 1), k + (axis == 2));
            if (nb1 < 0) continue;
            const auto& geo1 = *st.geometry[static_cast<std::size_t>(nb1)];
            if (geo1.weight[static_cast<std::size_t>(v1)] == 0) continue;
            const float f1 = geo1.tsdf[static_cast<std::size_t>(v1)];
            if ((f0 < 0) == (f1 < 0)) continue;
            const double s = static_cast<double>(f0) / (static_cast<double>(f0) - f1);
            Vec3 p = origin + Vec3(i, j, k) * vs;
            p[axis] += s * vs;
            out.edge.push_back(static_cast<std::uint16_t>(v0 * 3 + axis));
            out.position.push_back(p.cast<float>());
            if (colors) {
              const float* c0 = st.color[b]->rgb.data();
              const float* c1 = st.color[static_cast<std::size_t>(nb1)]->rgb.data();
              Eigen::Vector3f c;
              for (int ch = 0; ch < 3; ++ch)
                c[ch] = static_cast<float>((1 - s) * c0[ch * kV + v0] + s * c1[ch * kV + v1]);
              out.color.push_back(c);
            }
          }
        }
  });
  std::vector<std::size_t> first_vertex(nb + 1, 0);
  for (std::size_t b = 0; b < nb; ++b) first_vertex[b + 1] = first_vertex[b] + verts[b].edge.size();

  // Pass 2: cubes whose 8 corners are all observed, corner 0 in this block.
  const auto& table = mc::case_table();
  std::vector<std::vector<Eigen::Vector3i>> faces(nb);
  parallel_for(static_cast<std::int64_t>(nb), o.threads, [&](std::int64_t b64) {
    const auto b = static_cast<std::size_t>(b64);
    auto& out = faces[b];
    for (int k = 0; k < kB; ++k)
      for (int j = 0; j < kB; ++j)
        for (int i = 0; i < kB; ++i) {
          int mask = 0;
          bool observed = true;
          for (std::size_t c = 0; c < 8 && observed; ++c) {
            const auto& off = mc::kCornerOffset[c];
            const auto [blk, v] = locate(b, i + off[0], j + off[1], k + off[2]);
            if (blk < 0) {
              observed = false;
              break;
            }
            const auto& geo = *st.geometry[static_cast<std::size_t>(blk)];
            if (geo.weight[static_cast<std::size_t>(v)] == 0) observed = false;
            if (geo.tsdf[static_cast<std::size_t>(v)] < 0) mask |= 1 << c;
          }
          if (!observed || mask == 0 || mask == 255) continue;
          const mc::Case& cs = table[static_cast<std::size_t>(mask)];
          for (int tri = 0; tri < cs.count; ++tri) {
            Eigen::Vector3i face;
            for (int m = 0; m < 3; ++m) {
              const auto& es = kEdgeStart[static_cast<std::size_t>(
                  cs.edges[static_cast<std::size_t>(3 * tri + m)])];
              const auto& off = mc::kCornerOffset[static_cast<std::size_t>(es.corner)];
              const auto [blk, v] = locate(b, i + off[0], j + off[1], k + off[2]);
              const auto& ev = verts[static_cast<std::size_t>(blk)].edge;
              const auto id = static_cast<std::uint16_t>(v * 3 + es.axis);
              const auto it = std::lower_bound(ev.begin(), ev.end(), id);
              MVGSR_CHECK(it != ev.end() && *it == id, "marching cubes: edge without a vertex");
              face[m] = static_cast<int>(first_vertex[static_cast<std::size_t>(blk)] +
                                         static_cast<std::size_t>(it - ev.begin()));
            }
            out.push_back(face);
          }
        }
  });

  TriangleMesh mesh;
  mesh.vertices.reserve(first_vertex[nb]);
  if (colors) mesh.colors.reserve(first_vertex[nb]);
  std::size_t face_count = 0;
  for (const auto& f : faces) face_count += f.size();
  mesh.faces.reserve(face_count);
  for (std::size_t b = 0; b < nb; ++b) {
    mesh.vertices.insert(mesh.vertices.end(), verts[b].position.begin(), verts[b].position.end());
    if (colors) mesh.colors.insert(mesh.colors.end(), verts[b].color.begin(), verts[b].color.end());
    verts[b] = {};
    mesh.faces.insert(mesh.faces.end(), faces[b].begin(), faces[b].end());
    faces[b] = {};
  }
  mesh = remove_unreferenced_vertices(mesh);
  if (o.normals) {
    mesh.normals.assign(mesh.vertices.size(), Eigen::Vector3f::Zero());
    for (const auto& f : mesh.faces) {
      const Eigen::Vector3f& a = mesh.vertices[static_cast<std::size_t>(f[0])];
      const Eigen::Vector3f n = (mesh.vertices[static_cast<std::size_t>(f[1])] - a)
                                    .cross(mesh.vertices[static_cast<std::size_t>(f[2])] - a);
      for (int m = 0; m < 3; ++m) mesh.normals[static_cast<std::size_t>(f[m])] += n;
    }
    for (auto& n : mesh.normals) {
      const float len = n.norm();
      n = len > 0 ? Eigen::Vector3f(n / len) : Eigen::Vector3f::UnitZ();
    }
  }
  return mesh;
}

namespace {

/// Union-find over vertex indices; the root of a set is its smallest index.
class DisjointSets {
 public:
  explicit DisjointSets(std::size_t n) : parent_(n) {
    std::iota(parent_.begin(), parent_.end(), std::size_t{0});
  }
  std::size_t find(std::size_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  void unite(std::size_t a, std::size_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (b < a) std::swap(a, b);
    parent_[b] = a;
  }

 private:
  std::vector<std::size_t> parent_;
};

/// Component id of every face, ids numbered by first appearance.
std::vector<std::size_t> face_components(const TriangleMesh& mesh, std::size_t& count) {
  DisjointSets sets(mesh.vertices.size());
  for (const auto& f : mesh.faces) {
    sets.unite(static_cast<std::size_t>(f[0]), static_cast<std::size_t>(f[1]));
    sets.unite(static_cast<std::size_t>(f[0]), static_cast<std::size_t>(f[2]));
  }
  std::vector<std::size_t> id_of_root(mesh.vertices.size(),
                                      std::numeric_limits<std::size_t>::max());
  std::vector<std::size_t> out(mesh.faces.size());
  count = 0;
  for (std::size_t i = 0; i < mesh.faces.size(); ++i) {
    auto& id = id_of_root[sets.find(static_cast<std::size_t>(mesh.faces[i][0]))];
    if (id == std::numeric_limits<std::size_t>::max()) id = count++;
    out[i] = id;
  }
  return out;
}

}  // namespace

std::size_t count_components(const TriangleMesh& mesh) {
  std::size_t count = 0;
  (void)face_components(mesh, count);
  return count;
}

TriangleMesh keep_largest_components(const TriangleMesh& mesh, std::size_t n) {
  if (n == 0) return remove_unreferenced_vertices(mesh);
  std::size_t count = 0;
  const auto comp = face_components(mesh, count);
  std::vector<std::size_t> faces_in(count, 0);
  for (const auto c : comp) ++faces_in[c];
  std::vector<std::size_t> order(count);
  std::iota(order.begin(), order.end(), std::size_t{0});
  // Ids follow first appearance, so a stable sort by size breaks ties by the first face.
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return faces_in[a] > faces_in[b]; });
  std::vector<char> keep(count, 0);
  for (std::size_t i = 0; i < std::min(n, count); ++i) keep[order[i]] = 1;
  TriangleMesh out;
  out.vertices = mesh.vertices;
  out.normals = mesh.normals;
  out.colors = mesh.colors;
  for (std::size_t i = 0; i < mesh.faces.size(); ++i)
    if (keep[comp[i]]) out.faces.push_back(mesh.faces[i]);
  return remove_unreferenced_vertices(out);
}

TriangleMesh remove_unreferenced_vertices(const TriangleMesh& mesh) {
  constexpr int kUnused = -1;
  std::vector<int> remap(mesh.vertices.size(), kUnused);
  for (const auto& f : mesh.faces)
    for (int m = 0; m < 3; ++m) remap[static_cast<std::size_t>(f[m])] = 0;
  TriangleMesh out;
  const bool normals = mesh.normals.size() == mesh.vertices.size() && !mesh.normals.empty();
  const bool colors = mesh.colors.size() == mesh.vertices.size() && !mesh.colors.empty();
  int next = 0;
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
    if (remap[i] == kUnused) continue;
    remap[i] = next++;
    out.vertices.push_back(mesh.vertices[i]);
    if (normals) out.normals.push_back(mesh.normals[i]);
    if (colors) out.colors.push_back(mesh.colors[i]);
  }
  out.faces.reserve(mesh.faces.size());
  for (const auto& f : mesh.faces)
    out.faces.emplace_back(remap[static_cast<std::size_t>(f[0])],
                           remap[static_cast<std::size_t>(f[1])],
                           remap[static_cast<std::size_t>(f[2])]);
  return out;
}

}  // namespace mvgsr::recon
