// Anatomical boundary conditions: which particles the body beyond the scene would hold.
//
// A crop box through tissue leaves faces that are no surface of the body: the tissue goes on
// beyond them, so their particles are held where they are. Rigid tissue (bone) is held and
// holds the soft tissue attached to it (the particles the two share). A support plane (table,
// headrest) holds what rests on it. Where bone is not meshed (a skull darker than every
// tissue's range), the surfaces that face tissue again across a narrow gap are held as the
// bone in the gap would hold them.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "incise/engine/body.h"
#include "incise/engine/tissue_map.h"
#include "incise/volumes/field.h"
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
  std::vector<std::uint32_t> cropFaces, rigid, boneGap, support;
  std::map<std::string, std::size_t> perFace; ///< "x-", "x+", ... (lattice axes): particles
};

/// What the bone-gap hold looks at: the body's rest surface and the classified field.
struct GapProbe {
  const engine::SurfaceMesh& surface; ///< the boundary at rest (before any cut)
  const volumes::SampledField& field; ///< with labels (tissue per sample, 255 = none)
};

/// The surface particles whose outward normal, leaving the tissue, meets tissue again within
/// @p gapMm (the first sample past the gap that some tissue's range holds), leaving out those
/// in @p taken. Samples are the field's, nearest to points half a cell apart along the normal.
std::vector<std::uint32_t> boneGapParticles(const GapProbe& probe, double gapMm, const std::vector<std::uint8_t>& taken);

/// The anatomical holds of @p body for @p scenario, leaving out particles already in
/// @p taken (per particle, non-zero when a scenario pin holds it); marks the ones it takes.
/// @p probe is needed only when the scenario sets a bone gap.
AnatomicalHolds anatomicalHolds(const Scenario& scenario, const engine::BodyDef& body,
                                const LatticePlacement& lattice, std::vector<std::uint8_t>& taken,
                                const GapProbe* probe = nullptr);

} // namespace incise::scenarios
