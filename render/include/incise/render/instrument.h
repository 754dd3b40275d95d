// Instrument meshes (the scalpel) read from OBJ files and placed in the scene.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "incise/render/renderer.h"

namespace incise::render {

/// A triangle mesh that owns its arrays; view() lends them to the Renderer.
struct OwnedMesh {
  std::vector<float> positions;              ///< 3 floats per vertex
  std::vector<std::uint32_t> triangles;      ///< 3 indices per triangle
  std::vector<std::uint8_t> triangleColorId; ///< one per triangle
  /// A MeshView on the arrays (valid while this object lives and is not changed).
  MeshView view() const;
};

/// Reads a Wavefront OBJ with "v" and "f" records (polygons are fanned into triangles,
/// "v/vt/vn" forms accepted, negative indices allowed). "usemtl NAME" sets the colour id of
/// the faces that follow: NAME's trailing number if it ends in digits, else 0.
/// Throws incise::InputError naming the file and line on a malformed record.
OwnedMesh readObj(const std::string& path);

/// Places a blade-model mesh (heel at the origin, tip at x = 1, cutting edge along z = 0,
/// blade plane x-z, thickness along y) in the world: the model is scaled uniformly by the
/// blade length |tip - heel| (mm), its +x axis goes to tip - heel and its +z axis (away from
/// the cutting edge, towards the spine) to the part of @p spineDir normal to the edge.
/// Throws incise::InputError if heel == tip or spineDir is parallel to the edge.
/// @param[in] model    mesh in blade units
/// @param[in] heel     heel of the cutting edge (world mm)
/// @param[in] tip      tip of the cutting edge (world mm)
/// @param[in] spineDir direction from the cutting edge towards the blade's spine (world)
OwnedMesh placeBlade(const OwnedMesh& model, const std::array<float, 3>& heel,
                     const std::array<float, 3>& tip, const std::array<float, 3>& spineDir);

/// Path of the built-in scalpel model (assets/instruments/scalpel.obj) under @p assetsDir.
std::string scalpelModelPath(const std::string& assetsDir);

} // namespace incise::render
