// Marching cubes as polyhedra: for one lattice cube and one configuration (which corners are
// inside, and how each ambiguous face is decided), the inside part of the cube as one or
// more closed polyhedral cells, each a list of polygons with their dart layout.
//
// Local vertex references: 0..7 are the cube corners, corner b at (b&1, (b>>1)&1, (b>>2)&1);
// 8 + e is the point on cube edge e, where e = 4*axis + j and the edge runs from its low
// corner along +axis (j packs the two other coordinates, lower axis first).
// Faces: f = 2*axis + side (side 1 is the face at coordinate 1).
//
// The marching-cubes caps are triangulated here, once per configuration, with no diagonal
// between two points of a shared lower (side 0) face: the cube on the other side of that face
// owns such diagonals, so neighbouring caps never share one. Where no such triangulation
// exists (a few configurations with several joined ambiguous faces) the cap is fanned around
// an extra vertex at its centre (reference 20 + i).
//
// Every polygon is oriented counter-clockwise seen from outside its cell, so the cells are
// consistently oriented. A polygon with n vertices owns 2n darts: dart 2k sits at vertex k of
// edge (k, k+1) and dart 2k+1 at vertex k+1 of the same edge (alpha0 pairs them; alpha1 pairs
// 2k+1 with 2(k+1)). alpha2 pairs are listed per template, computed by matching edges.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace incise::engine::mc {

constexpr int kCornerCount = 8;
constexpr int kEdgeCount = 12;
constexpr int kCapCentreRef = 20; ///< 20 + i: a vertex at the centre of cap i (rare)
constexpr int kRefCount = 24;

/// Corner b of cube edge e's two ends: low end, high end.
std::array<int, 2> edgeCorners(int e);
/// The four corners of face f, counter-clockwise seen from outside the cube.
std::array<int, 4> faceCorners(int f);
/// Edge index joining two adjacent corners (-1 if not adjacent).
int edgeBetween(int cornerA, int cornerB);

/// One polygon of a cell.
struct Polygon {
  std::int8_t face = -1;                 ///< cube face it lies on, -1 for an iso-surface triangle
  std::uint8_t apex = 0;                 ///< vertex to fan a triangulation from (a corner on faces)
  std::uint8_t count = 0;                ///< number of vertices
  std::array<std::uint8_t, 12> refs{};   ///< local vertex references, in order
  std::uint16_t firstDart = 0;           ///< index of its dart 0 in the template
};

/// One closed cell: a contiguous range of polygons.
struct Cell {
  std::uint16_t firstPolygon = 0, polygonCount = 0;
  std::uint16_t firstDart = 0, dartCount = 0;
  std::uint8_t cornerMask = 0; ///< inside corners belonging to this cell
};

/// The inside of one cube configuration.
struct CubeTemplate {
  std::vector<Polygon> polygons;
  std::vector<Cell> cells;
  std::vector<std::uint8_t> dartRef;      ///< local vertex reference of each dart
  std::vector<std::uint16_t> alpha2;      ///< alpha2 partner of each dart (within its cell)
  std::uint16_t dartCount = 0;
  /// For each cap-centre reference 20 + i used: the crossing points it averages.
  std::vector<std::vector<std::uint8_t>> capCentres;
};

/// Bit f set when local reference @p ref lies on cube face f.
int faceMaskOf(int ref);

/// Faces of corner mask @p mask that are ambiguous (two diagonal corners inside, two out).
std::uint8_t ambiguousFaces(std::uint8_t mask);

/// Builds the template of configuration @p mask (bit b set = corner b inside) where bit f of
/// @p joined says that ambiguous face f joins its two inside corners (saddle inside).
/// Bits of non-ambiguous faces are ignored. Throws std::logic_error on an internal
/// inconsistency (an edge not shared by exactly two polygons).
CubeTemplate buildTemplate(std::uint8_t mask, std::uint8_t joined);

/// All templates, built once: index mask * 64 + (joined & ambiguousFaces(mask)).
const CubeTemplate& cubeTemplate(std::uint8_t mask, std::uint8_t joined);

} // namespace incise::engine::mc
