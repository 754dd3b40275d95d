// Self-contact of cut walls: the two walls of a cut coincide at rest and must never pass
// into each other when the wound is pressed shut.
//
// Each opposite pair of wall triangles (one tagged CutWall, the other CutWallBack) that the
// boundary's hierarchy finds within reach gives six vertex-triangle contacts. A vertex behind
// the other wall's triangle (its signed distance along the triangle's outward normal below
// zero, no deeper than the reach, its projection inside the triangle) is a penetration; it is
// resolved by a position projection shared by inverse mass between the vertex and the
// triangle's corners (momentum is kept), in a few Gauss-Seidel passes over the contacts in
// a fixed order, and the pair's approach along the normal is then taken out of the
// velocities (an inelastic contact: no energy is gained). The simulation projects them inside
// the solver's iterations too (holding what they moved, like an obstacle's contacts), so the
// walls' elastic answer does not carry them back in at the next step.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/surface_bvh.h"

namespace incise::engine {

/// What one step's self-contact did.
struct SelfContactResult {
  std::size_t pairs = 0;       ///< opposite wall triangle pairs within reach
  std::size_t contacts = 0;    ///< vertex-triangle penetrations found (most in one projection)
  double maxPenetrationMm = 0; ///< the deepest of them, mm
};

/// A vertex against a triangle of the other wall of its cut.
struct WallContact {
  std::uint32_t p = 0;
  std::array<std::uint32_t, 3> tri{};
  /// The vertex's signed distance to the triangle's plane where the pairs were found, mm: a
  /// vertex in front of it then and behind it now has crossed the wall, however deep.
  double startSide = 0;
  /// The outward normal of the vertex's own wall where the pairs were found (its wall
  /// triangles', area-weighted): only a triangle that still faces it (normals more than 90
  /// degrees apart) can hold the vertex back, not a sliver of the other wall that folded over.
  Eigen::Vector3d facing = Eigen::Vector3d::Zero();
  bool operator<(const WallContact& o) const { return p != o.p ? p < o.p : tri < o.tri; }
  bool operator==(const WallContact& o) const { return p == o.p && tri == o.tri; }
};

/// The vertex-triangle pairs of opposite cut walls whose triangles' boxes, grown by
/// @p reachMm, overlap at @p x (sorted, each once); @p pairs, when given, counts the
/// triangle pairs.
std::vector<WallContact> cutWallContacts(const SurfaceBvh& bvh, const std::vector<Eigen::Vector3d>& x,
                                         double reachMm, std::size_t* pairs = nullptr);

/// Pushes the penetrating vertices of @p contacts back onto the other wall (see the file
/// comment): at most @p passes Gauss-Seidel passes, fewer once the deepest vertex left is
/// within 1e-3 @p depthMm of its wall. A vertex behind a triangle that faces it penetrates
/// when it is at most @p depthMm behind it, or at most twice that if it was in front of it at
/// the start (it crossed in one step).
/// The particles moved are appended to @p held when it is given (repeats included). Adds to @p result.
void projectWallContacts(const std::vector<WallContact>& contacts, std::vector<Eigen::Vector3d>& x,
                         const std::vector<double>& masses, const std::vector<std::uint8_t>& fixed, double depthMm,
                         int passes, SelfContactResult& result, std::vector<std::uint32_t>* held = nullptr);

/// Takes the approach along the normal out of the velocities of the contacts whose vertex
/// lies on or behind its triangle (penetrating as above).
void settleWallContacts(const std::vector<WallContact>& contacts, const std::vector<Eigen::Vector3d>& x,
                        std::vector<Eigen::Vector3d>& v, const std::vector<double>& masses,
                        const std::vector<std::uint8_t>& fixed, double depthMm);

} // namespace incise::engine
