// Lattice bodies: boxes of hexahedral cells for tests and benchmarks, and a face-snapping
// plane cut that produces the same BodyDef + TopologyChange pair the real cutter hands to
// the solver. The mesher builds the same BodyDef from the G-map with polyhedral cells.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/body.h"
#include "incise/engine/solver.h"

namespace incise::engine {

/// Particle id of lattice corner (i, j, k) in a body of `cells` = {nx, ny, nz} cells:
/// i + (nx+1) * (j + (ny+1) * k).
std::uint32_t latticeParticleId(const std::array<int, 3>& cells, int i, int j, int k);

/// Cell id of lattice cube (i, j, k): i + nx * (j + ny * k).
std::uint32_t latticeCellId(const std::array<int, 3>& cells, int i, int j, int k);

/// Builds a box of nx*ny*nz cubes of edge `spacing`, one tissue.
/// Particles are the (nx+1)(ny+1)(nz+1) corners (shared between cells), laid out as in
/// latticeParticleId; each cell lists its 8 corners in the order (000,100,010,110,001,101,011,111).
/// Masses: density * cell volume / 8 from each cell touching the corner. Edges: the 12 cube
/// edges, each once, with the material's edgeStiffness.
/// @param[in] cells    number of cells along x, y, z (each >= 1)
/// @param[in] spacing  cube edge length, mm (> 0)
/// @param[in] material the tissue of every cell
/// @param[in] origin   rest position of corner (0, 0, 0), mm
/// @return the body definition (materials = {material})
BodyDef makeLatticeBody(const std::array<int, 3>& cells, double spacing,
                        const Material& material = Material{},
                        const Eigen::Vector3d& origin = Eigen::Vector3d::Zero());

/// As above with several tissues: `tissueOf(i, j, k)` gives the index into `materials` of cell
/// (i, j, k). Corner masses sum the contributions of each cell with its own density.
BodyDef makeLatticeBody(const std::array<int, 3>& cells, double spacing,
                        const std::vector<Material>& materials,
                        const std::function<std::uint8_t(int, int, int)>& tissueOf,
                        const Eigen::Vector3d& origin = Eigen::Vector3d::Zero());

/// Recomputes every particle mass as the sum over its cells of
/// density * cellVolume / (particles of the cell). Particles in no cell keep their mass.
/// @param[in,out] body the body to update
void recomputeMasses(BodyDef& body);

/// Cuts `body` along the plane through `point` with normal `normal` by dissociating the
/// faces between cells whose centroids lie on opposite sides (a "snap" cut: no cell is
/// split). Every particle used by cells on both sides is duplicated: the original stays with
/// the negative side, the copy (appended at the end) goes with the positive side. Edges are
/// rebuilt per side; masses are recomputed with recomputeMasses.
/// @param[in]  body      the body before the cut
/// @param[in]  point     a point on the cut plane, mm
/// @param[in]  normal    the plane's normal (need not be unit)
/// @param[out] outChange what changed, in the form Solver::applyTopologyChange expects
///                       (cell ids are kept; changed cells are the positive-side cells that
///                       now use a copied particle)
/// @return the body after the cut
BodyDef cutBodyAlongPlane(const BodyDef& body, const Eigen::Vector3d& point,
                          const Eigen::Vector3d& normal, TopologyChange* outChange);

} // namespace incise::engine
