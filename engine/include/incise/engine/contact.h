// Contact between tissue and rigid instruments: oriented boxes that push, never cut.
//
// After the solver's step, every candidate particle is tested against each obstacle in the
// obstacle's own frame, where the obstacle stands still: the particle's path from its place
// at the step's start (in the start pose's frame) to its place at the end (in the end pose's
// frame) is a segment. A segment that enters the box, or passes through it, puts the
// particle back on the face it came in by; one that starts inside (tissue placed in an
// instrument) leaves by the nearest face. With the tissue's outward normals given, only
// particles whose surface faces the box touch it: the far side of a layer that a box swept
// past in one step is held off by the layer, not put onto the same face. This is continuous for the vertex-against-box
// case, so an instrument much faster than the tissue's thickness per step does not tunnel
// through it. The particle's velocity then takes the obstacle's velocity along the face
// normal (an inelastic contact: no energy is gained) and loses tangential speed to Coulomb
// friction. What the obstacle gave the tissue is summed as an impulse, whose rate is the
// force the instrument applies.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace incise::engine {

/// Where an obstacle is: its centre and its axes (columns, orthonormal, right-handed).
struct ObstaclePose {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero(); ///< mm
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
};

/// A rigid box over one step.
struct Obstacle {
  Eigen::Vector3d halfExtents = Eigen::Vector3d::Constant(1.0); ///< mm, along the pose's axes, > 0
  ObstaclePose start, end;                                       ///< at the step's start and end
  double friction = 0.3;                                         ///< Coulomb coefficient, >= 0
};

/// What the contacts of one step did.
struct ContactResult {
  std::size_t contacts = 0;         ///< particle-obstacle pairs resolved
  std::size_t crossings = 0;        ///< of those, paths that ended beyond the box (would have tunnelled)
  std::size_t startedInside = 0;    ///< of those, particles already inside at the step's start
  std::size_t edgeContacts = 0;     ///< tissue edges pushed off a box
  std::size_t triangleContacts = 0; ///< boundary triangles pushed off a box's corner or edge
  double maxPenetrationMm = 0;      ///< deepest end position inside a box before it was resolved
  /// Impulse each obstacle gave the tissue over the step, g mm/s (per obstacle); divided by
  /// the step, the force in uN (g mm/s^2 = 1e-6 N).
  std::vector<Eigen::Vector3d> impulse;
  std::vector<std::uint32_t> touched; ///< the particles resolved, in the order met
};

/// Resolves the contacts of the particles @p candidates (ids, increasing) with @p obstacles.
/// @param[in,out] x        positions at the step's end, mm; moved onto the boxes' faces
/// @param[in,out] v        velocities at the step's end, mm/s
/// @param[in]     xStart   positions at the step's start, mm
/// @param[in]     masses   g per particle; particles of mass 0 and @p fixed ones are skipped
/// @param[in]     fixed    per particle, non-zero for particles held on a path (pins)
/// @param[in]     dt       the step, s (> 0)
/// @param[in]     normals  optional: the outward surface normal of each particle (unit or 0)
ContactResult resolveContacts(std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>& v,
                              const std::vector<Eigen::Vector3d>& xStart, const std::vector<double>& masses,
                              const std::vector<std::uint8_t>& fixed, const std::vector<std::uint32_t>& candidates,
                              const std::vector<Obstacle>& obstacles, double dt,
                              const std::vector<Eigen::Vector3d>* normals = nullptr);

/// Pushes tissue edges and triangles out of the obstacles at the step's end, for what the
/// particles alone miss: a box's corner or edge through an edge or a triangle whose ends are
/// all outside. Each edge (any cell edge, so a box cannot pass between the tissue's
/// particles inside it either) and each boundary triangle that overlaps a box moves along
/// the normal of a box face whose outer side its centre was on (at @p xStart, in the start
/// pose), the one that needs the least push, just far enough to clear it, so nothing is
/// pushed through to the other side; its velocity along that normal, relative to the box,
/// stops approaching. Four passes. Adds to @p result's edgeContacts and triangleContacts.
void resolveShapeContacts(std::vector<Eigen::Vector3d>& x, std::vector<Eigen::Vector3d>& v,
                          const std::vector<Eigen::Vector3d>& xStart, const std::vector<double>& masses,
                          const std::vector<std::uint8_t>& fixed,
                          const std::vector<std::array<std::uint32_t, 2>>& edges,
                          const std::vector<std::array<std::uint32_t, 3>>& triangles,
                          const std::vector<Obstacle>& obstacles, double dt, ContactResult& result);

/// How far triangle @p tri (world mm) overlaps the box of @p pose and @p halfExtents along the
/// separating axis of least overlap (0 when they are apart); @p push, when given, receives
/// the translation of the triangle that separates them.
double triangleBoxOverlap(const std::array<Eigen::Vector3d, 3>& tri, const ObstaclePose& pose,
                          const Eigen::Vector3d& halfExtents, Eigen::Vector3d* push = nullptr);
/// The same for segment a-b.
double segmentBoxOverlap(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const ObstaclePose& pose,
                         const Eigen::Vector3d& halfExtents, Eigen::Vector3d* push = nullptr);

/// Signed distance from @p p to the box of @p pose and @p halfExtents, mm (negative inside).
double boxSignedDistance(const Eigen::Vector3d& p, const ObstaclePose& pose, const Eigen::Vector3d& halfExtents);

} // namespace incise::engine
