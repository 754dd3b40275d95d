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

/// Material of one tissue, in physical units. The engine works in mm, s and g, so a stress
/// in Pa is g / (mm s^2) and a density in g/mm^3 (1 kg/m^3 = 1e-6 g/mm^3).
struct Material {
  std::string name = "tissue";
  double density = 1.05e-3;     ///< g/mm^3, > 0
  double youngsModulus = 30e3;  ///< Young's modulus E, Pa (= g/(mm s^2)), > 0
  double poissonRatio = 0.3;    ///< Poisson ratio nu, [0, 0.49]
  /// Kelvin-Voigt shear viscosity eta, Pa s, >= 0: the viscous stress 2 eta (rate of strain)
  /// beside the elastic 2 mu (strain); it damps deformation and never rigid motion.
  double viscosity = 5.0;
  double edgeStiffness = 1.0;   ///< spring stiffness per mm of edge, N/mm (for the edge embedding)
  /// Rest-shape shrink fraction per world axis (x, y, z), each in [0, 0.5): tissue under
  /// tension along the axes whose entry is above 0 (skin along the skin, not through it).
  Eigen::Vector3d prestrain = Eigen::Vector3d::Zero();
  /// Rest-shape shrink fraction in the plane of the tissue's outer surface, [0, 0.5) together
  /// with each axis of prestrain: skin under tension along the skin wherever it faces, none
  /// through it. Needs the cells' surface normals (SolverOptions::cellSurfaceNormals).
  double prestrainAlongSurface = 0.0;
  double yield = 0.0;           ///< plastic yield strain, >= 0 (0 with creep 0: elastic)
  /// Plastic flow rate, 1/s, >= 0: the fraction of the strain beyond the yield that turns
  /// plastic per second (per substep of length h: creep * h, at most all of it), so the flow
  /// over a given time does not depend on the substeps.
  double creep = 0.0;
  double hardening = 0.0;       ///< hardening K, >= 0: the yield grows by K times the plastic strain
  double maxPlastic = 0.5;      ///< bound on the plastic strain |Fp - I|, >= 0
  double reclusterCondition = 2.0; ///< cond(Fp) above which a cluster of this tissue is replaced, > 1
  bool plastic() const { return creep > 0.0; }
  /// Lame parameters, Pa.
  double shearModulus() const { return youngsModulus / (2.0 * (1.0 + poissonRatio)); }
  double lameLambda() const {
    return youngsModulus * poissonRatio / ((1.0 + poissonRatio) * (1.0 - 2.0 * poissonRatio));
  }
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
