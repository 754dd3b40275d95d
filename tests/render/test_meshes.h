// Small meshes shared by the render tests.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "incise/render/renderer.h"

namespace incise::render::test {

/// An indexed triangle mesh owning its arrays.
struct TestMesh {
  std::vector<float> positions;
  std::vector<std::uint32_t> triangles;
  std::vector<std::uint8_t> colorIds;
  std::vector<float> scalar;
  MeshView view() const;
};

/// Axis-aligned cube of side @p side (mm) centred at the origin, 8 shared vertices,
/// 12 outward-facing triangles. Faces are ordered -x, +x, -y, +y, -z, +z (two triangles
/// each); the +z face gets colour id 1, the others 0.
TestMesh cube(float side);

/// Subdivided icosahedron of radius @p radius (mm) centred at the origin; 20 * 4^levels
/// triangles, shared vertices, outward orientation. scalar = z / radius.
TestMesh icosphere(float radius, int levels);

/// INCISE_TEST_TMP + "/" + @p name, creating INCISE_TEST_TMP if needed.
std::string tmpPath(const std::string& name);

/// Removes triangle @p t (and its colour id) from @p mesh.
void removeTriangle(TestMesh& mesh, std::size_t t);

} // namespace incise::render::test
