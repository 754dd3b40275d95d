// Writers for boundary meshes: VTK XML PolyData (.vtp), PLY (.ply, binary) and OBJ (.obj).
// Each file is written under a temporary name and renamed into place.
#pragma once

#include <string>
#include <vector>

#include "incise/engine/tissue_map.h"

namespace incise::engine {

/// Extra per-vertex data to store with the mesh (VTP point data only).
struct PointScalars {
  std::string name;
  std::vector<float> values; ///< one per vertex of the mesh
};

/// Writes @p mesh to @p path; the format follows the extension (.vtp, .ply, .obj).
/// VTP and PLY carry per-triangle "tissue" and "face_tag" (0 surface, 1 cut wall, 2 the other
/// side of a cut wall) and the
/// per-vertex "particle" id. Throws InputError for an unknown extension or an unwritable path.
/// @param[in] mesh     triangles over a compact vertex list (positions in mm)
/// @param[in] path     output file
/// @param[in] scalars  optional per-vertex arrays (VTP only)
void writeSurfaceMesh(const SurfaceMesh& mesh, const std::string& path,
                      const std::vector<PointScalars>& scalars = {});

} // namespace incise::engine
