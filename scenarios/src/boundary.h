// Anatomical boundary conditions: which particles the body beyond the scene would hold.
//
// A crop box through tissue leaves faces that are no surface of the body: the tissue goes on
// beyond them, so their particles are held where they are. Rigid tissue (bone) is held and
// holds the soft tissue attached to it (the particles the two share). A support plane (table,
// headrest) holds what rests on it.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "incise/engine/body.h"
#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

/// Where the simulation lattice lies in the volume.
struct LatticePlacement {
  std::array<double, 12> indexToWorld{}; ///< row-major 3x4 affine, lattice index -> world mm
  std::array<int, 3> dims{0, 0, 0};      ///< lattice samples (with the one-sample border)
  std::array<double, 6> volumeBounds{};  ///< the volume's voxel centres, x0 y0 z0 x1 y1 z1 mm
  double cellSizeMm = 1.0;
};

/// The particles each anatomical condition holds; a particle is in at most one list.
struct AnatomicalHolds {
  std::vector<std::uint32_t> cropFaces, rigid, support;
  std::map<std::string, std::size_t> perFace; ///< "x-", "x+", ... (lattice axes): particles
};

/// The anatomical holds of @p body for @p scenario, leaving out particles already in
/// @p taken (per particle, non-zero when a scenario pin holds it); marks the ones it takes.
AnatomicalHolds anatomicalHolds(const Scenario& scenario, const engine::BodyDef& body,
                                const LatticePlacement& lattice, std::vector<std::uint8_t>& taken);

} // namespace incise::scenarios
