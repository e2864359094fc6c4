#pragma once
// Marching-cubes case table, generated at first use from a rule instead of typed in.
//
// Cube corners and edges are numbered as in Lorensen & Cline / Paul Bourke's tables (corner c has
// offset kCornerOffset[c]; edge e joins kEdgeCorners[e]), so the code reads like every other
// marching-cubes implementation. The triangulation differs from the classic table in the
// ambiguous cases: it is derived face by face, and a face whose diagonal corners are both negative
// always separates them. The rule depends only on the face's four signs, which both cubes sharing
// the face see, so the surface is closed across cubes.

#include <array>
#include <cstdint>

namespace mvgsr::recon::mc {

/// Offsets (x, y, z) of the 8 cube corners.
inline constexpr std::array<std::array<int, 3>, 8> kCornerOffset = {
    {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}}};

/// The two corners of each of the 12 edges.
inline constexpr std::array<std::array<int, 2>, 12> kEdgeCorners = {{{0, 1},
                                                                     {1, 2},
                                                                     {2, 3},
                                                                     {3, 0},
                                                                     {4, 5},
                                                                     {5, 6},
                                                                     {6, 7},
                                                                     {7, 4},
                                                                     {0, 4},
                                                                     {1, 5},
                                                                     {2, 6},
                                                                     {3, 7}}};

/// Triangles of one case: `count` triangles, edge indices in `edges[3t .. 3t+2]`, wound
/// counter-clockwise seen from the positive side.
struct Case {
  std::uint8_t count = 0;
  std::array<std::int8_t, 36> edges{};
};

/// Case table indexed by the corner mask (bit c set = corner c is negative).
const std::array<Case, 256>& case_table();

}  // namespace mvgsr::recon::mc
