// Per-corner normals with creases: vertices are split where the surface is not smooth.
//
// The split is topology (decided once, from the positions at hand), the normals are geometry
// (recomputed whenever positions move). Keeping them apart lets a deforming mesh update its
// normals in one linear pass without re-deciding which edges are creases every frame.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace incise::render {

/// How the corners of a triangle mesh are grouped into render vertices.
/// Corner c is corner (c % 3) of triangle (c / 3). Render vertex r is a copy of source vertex
/// renderToSource[r]; triangles of the render mesh are renderTriangles (3 per triangle).
struct CreaseSplit {
  std::vector<std::uint32_t> renderToSource;  ///< one entry per render vertex
  std::vector<std::uint32_t> renderTriangles; ///< 3 render-vertex indices per triangle
};

/// Groups the corners around each vertex: two triangles sharing an edge share render
/// vertices at that edge's ends when their normals differ by at most @p creaseAngleDeg and,
/// if @p triangleColorId is given, they have the same colour id (so colour can be a vertex
/// attribute). Edges with one or more than two triangles, and edges between triangles of
/// opposite orientation, are creases.
/// @param[in] positions       3 floats per vertex (any unit)
/// @param[in] vertexCount     number of vertices
/// @param[in] triangles       3 vertex indices per triangle
/// @param[in] triangleCount   number of triangles
/// @param[in] triangleColorId one id per triangle, or nullptr (no colour split)
/// @param[in] creaseAngleDeg  dihedral angle (degrees) above which an edge is a crease
/// @return the split; render vertices are ordered by first corner, so the result is
///         deterministic
CreaseSplit computeCreaseSplit(const float* positions, std::size_t vertexCount,
                               const std::uint32_t* triangles, std::size_t triangleCount,
                               const std::uint8_t* triangleColorId, float creaseAngleDeg);

/// Computes one unit normal per render vertex: the area-weighted sum of the normals of the
/// triangles that use it. Degenerate groups get (0, 0, 1).
/// @param[in]  positions     3 floats per source vertex
/// @param[in]  split         from computeCreaseSplit on the same topology
/// @param[out] outNormals    3 floats per render vertex (resized)
void computeSplitNormals(const float* positions, const CreaseSplit& split,
                         std::vector<float>& outNormals);

} // namespace incise::render
