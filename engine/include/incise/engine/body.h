// The physical body as flat arrays: what the mesher hands to the solver, and what a cut
// updates. Indices are dense and stable between topology changes: particle p is the G-map
// vertex orbit with id p, cell c the 3-cell with id c.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace incise::engine {

/// Material of one tissue. Units: mm, s, g.
struct Material {
  std::string name = "tissue";
  double density = 1.05e-3;   ///< g/mm^3, > 0
  double stiffness = 0.5;     ///< shape-matching stiffness alpha, in (0, 1]
  double damping = 0.1;       ///< velocity damping towards the cluster's rigid motion, [0, 1]
  double edgeStiffness = 1.0; ///< spring stiffness per mm of edge, N/mm (for the edge embedding)
  double prestrain = 0.0;     ///< rest-shape shrink fraction in [0, 0.5): skin under tension
  double yield = 0.0;         ///< plastic yield, >= 0 (0 with creep 0: elastic)
  /// Plastic flow rate, 1/s, >= 0: the fraction of the strain beyond the yield that turns
  /// plastic per second (per substep of length h: creep * h, at most all of it), so the flow
  /// over a given time does not depend on the substeps.
  double creep = 0.0;
  double hardening = 0.0;     ///< hardening K, >= 0
  double maxPlastic = 0.5;    ///< bound on |Fp - I|, >= 0
  double reclusterCondition = 2.0; ///< cond(Fp) above which a cluster of this tissue is replaced, > 1
  bool plastic() const { return creep > 0.0; }
};

/// Particles, cells and edges of a body. Cells are stored as CSR lists of particle ids:
/// the particles of cell c are cellParticles[cellOffsets[c] .. cellOffsets[c+1]).
struct BodyDef {
  std::vector<Eigen::Vector3d> restPositions; ///< mm, per particle
  std::vector<double> masses;                 ///< g, per particle (> 0)
  std::vector<std::uint32_t> cellOffsets{0};  ///< size cells + 1
  std::vector<std::uint32_t> cellParticles;   ///< particle ids
  std::vector<double> cellVolumes;            ///< mm^3, per cell
  std::vector<std::uint8_t> cellTissue;       ///< index into materials, per cell
  std::vector<std::array<std::uint32_t, 2>> edges; ///< topological edges (particle pairs), for MLS
  std::vector<double> edgeStiffness;          ///< N/mm, per edge
  std::vector<Material> materials;            ///< per tissue index

  std::size_t particleCount() const { return restPositions.size(); }
  std::size_t cellCount() const { return cellOffsets.size() - 1; }
};

} // namespace incise::engine
