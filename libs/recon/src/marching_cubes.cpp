#include "marching_cubes.h"

#include "mvgsr/core/check.h"

namespace mvgsr::recon::mc {

namespace {

/// The 6 faces, corners listed counter-clockwise seen from outside the cube
/// (−z, +z, −y, +y, −x, +x).
constexpr std::array<std::array<int, 4>, 6> kFaceCorners = {
    {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4}, {3, 7, 6, 2}, {0, 4, 7, 3}, {1, 2, 6, 5}}};

int edge_between(int a, int b) {
  for (int e = 0; e < 12; ++e) {
    const auto& c = kEdgeCorners[static_cast<std::size_t>(e)];
    if ((c[0] == a && c[1] == b) || (c[0] == b && c[1] == a)) return e;
  }
  MVGSR_CHECK(false, "corners are not joined by an edge");
  return -1;
}

/// Why the face rule orients the surface correctly: walk a face counter-clockwise seen from
/// outside; a segment that goes from a + → − crossing to the next crossing has the positive side
/// on its left. The isosurface patch lies inside the cube, so traversing its boundary with the
/// positive side on the left, seen from outside each face, is counter-clockwise seen from the
/// positive side: fan triangles of each loop then face the positive side.
Case make_case(int mask) {
  const auto negative = [&](int corner) { return (mask >> corner & 1) != 0; };
  std::array<int, 12> next;
  next.fill(-1);
  for (const auto& face : kFaceCorners) {
    // Crossings in counter-clockwise order: (edge, starts a negative run).
    std::array<std::pair<int, bool>, 4> crossings{};
    int n = 0;
    for (int k = 0; k < 4; ++k) {
      const int a = face[static_cast<std::size_t>(k)];
      const int b = face[static_cast<std::size_t>((k + 1) % 4)];
      if (negative(a) != negative(b))
        crossings[static_cast<std::size_t>(n++)] = {edge_between(a, b), negative(b)};
    }
    // Each + → − crossing joins the crossing after it: on an ambiguous face (4 crossings) this
    // cuts off each negative corner on its own.
    for (int k = 0; k < n; ++k) {
      const auto& [edge, starts] = crossings[static_cast<std::size_t>(k)];
      if (!starts) continue;
      const int to = crossings[static_cast<std::size_t>((k + 1) % n)].first;
      MVGSR_CHECK(next[static_cast<std::size_t>(edge)] == -1, "edge starts two segments");
      next[static_cast<std::size_t>(edge)] = to;
    }
  }
  Case out;
  std::array<bool, 12> used{};
  for (int start = 0; start < 12; ++start) {
    if (next[static_cast<std::size_t>(start)] < 0 || used[static_cast<std::size_t>(start)])
      continue;
    std::array<int, 12> loop{};
    int len = 0;
    int e = start;
    do {
      MVGSR_CHECK(e >= 0 && !used[static_cast<std::size_t>(e)], "open marching-cubes loop");
      used[static_cast<std::size_t>(e)] = true;
      loop[static_cast<std::size_t>(len++)] = e;
      e = next[static_cast<std::size_t>(e)];
    } while (e != start);
    MVGSR_CHECK(len >= 3, "degenerate marching-cubes loop");
    for (int i = 1; i + 1 < len; ++i) {
      MVGSR_CHECK(out.count < 12, "too many triangles in a cube");
      const std::size_t t = 3u * out.count++;
      out.edges[t] = static_cast<std::int8_t>(loop[0]);
      out.edges[t + 1] = static_cast<std::int8_t>(loop[static_cast<std::size_t>(i)]);
      out.edges[t + 2] = static_cast<std::int8_t>(loop[static_cast<std::size_t>(i + 1)]);
    }
  }
  return out;
}

}  // namespace

const std::array<Case, 256>& case_table() {
  static const std::array<Case, 256> table = [] {
    std::array<Case, 256> t{};
    for (int mask = 0; mask < 256; ++mask) t[static_cast<std::size_t>(mask)] = make_case(mask);
    return t;
  }();
  return table;
}

}  // namespace mvgsr::recon::mc
