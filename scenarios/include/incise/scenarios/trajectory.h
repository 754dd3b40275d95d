// Scripted instrument motion: keyframed blade poses, their interpolation in time, the surface
// the cutting edge sweeps between two times, and the region an instrument can reach.
//
// Blade frame. A keyframe gives the world position of the blade's reference point (`tip`), the
// unit heel-to-tip direction e1 and the blade-plane normal e3; e2 = e3 x e1 completes a
// right-handed frame. The cutting edge is a segment in the blade plane, given by two points
// (a, b) in blade-local millimetres: world = tip + a*e1 + b*e2. The default edge of a blade of
// length L runs from heel (-L, 0) to tip (0, 0), so the reference point is the blade's tip.
#pragma once

#include <array>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace incise::scenarios {

/// How poses between keyframes are found.
enum class Interpolation {
  Linear, ///< position: piecewise linear; orientation: slerp
  Smooth  ///< position: cubic Hermite with Catmull-Rom tangents limited so that no axis
          ///< overshoots its keyframes (see interpolateTrack); orientation: slerp
};

/// An axis-aligned box in world millimetres. Empty when any min > max.
struct Aabb {
  Eigen::Vector3d min{0, 0, 0}; ///< mm
  Eigen::Vector3d max{0, 0, 0}; ///< mm
  /// The box that holds nothing (min = +inf, max = -inf), the start of a union.
  static Aabb empty();
  bool isEmpty() const { return (min.array() > max.array()).any(); }
  /// Grows the box to hold @p p (mm).
  void extend(const Eigen::Vector3d& p);
  /// Grows the box to hold @p other.
  void extend(const Aabb& other);
  /// Moves every face outwards by @p margin (mm).
  Aabb inflated(double margin) const;
  /// True if @p p lies in the box, faces included, with a slack of @p eps mm.
  bool contains(const Eigen::Vector3d& p, double eps = 1e-9) const;
};

/// One scripted blade pose.
struct Keyframe {
  double t = 0.0;                          ///< time, s (strictly increasing along a trajectory)
  Eigen::Vector3d tip{0, 0, 0};            ///< world position of the blade reference point, mm
  Eigen::Vector3d direction{0, 0, -1};     ///< heel-to-tip unit direction e1 (normalised on construction)
  Eigen::Vector3d normal{0, 1, 0};         ///< blade-plane normal e3 (made orthogonal to e1 and unit)
};

/// The cutting edge in blade-local millimetres (a along e1, b along e2).
struct BladeEdge {
  Eigen::Vector2d heel{-20.0, 0.0}; ///< mm
  Eigen::Vector2d tip{0.0, 0.0};    ///< mm
  /// The edge of a straight blade of length @p lengthMm whose tip is the reference point.
  static BladeEdge fromLength(double lengthMm);
  double length() const { return (tip - heel).norm(); }
};

/// The blade's cutting edge in world space at one time.
struct BladePose {
  Eigen::Vector3d heel{0, 0, 0};   ///< mm
  Eigen::Vector3d tip{0, 0, 0};    ///< mm
  Eigen::Vector3d normal{0, 1, 0}; ///< unit blade-plane normal
};

/// The surface swept by the cutting edge over one time interval: a bilinear quad with corners
/// heel0, tip0, tip1, heel1 (in that order, so the boundary runs heel0 -> tip0 -> tip1 -> heel1).
struct EdgeQuad {
  std::array<Eigen::Vector3d, 4> corners; ///< mm: heel(t0), tip(t0), tip(t1), heel(t1)
  double t0 = 0.0;                        ///< s
  double t1 = 0.0;                        ///< s
};

/// Interpolates a track of points in time (positions or offsets), clamped to the first and last
/// point outside [times.front(), times.back()].
/// @param[in] times  strictly increasing, s; same size as @p points, not empty
/// @param[in] points mm
/// @param[in] mode   Linear, or Smooth: cubic Hermite through the points with Catmull-Rom
///                   tangents (p[k+1] - p[k-1]) / (t[k+1] - t[k-1]) (one-sided differences at
///                   the ends, so a two-point track is linear either way), limited per axis by
///                   Hyman's monotonicity filter: a tangent component is zero where the track
///                   turns back along that axis and at most 3x the smaller neighbouring slope.
///                   Along each axis the curve then stays between consecutive points, so a
///                   blade never cuts deeper than its deepest keyframe.
/// @param[in] t      s
Eigen::Vector3d interpolateTrack(const std::vector<double>& times,
                                 const std::vector<Eigen::Vector3d>& points, Interpolation mode,
                                 double t);

/// A blade trajectory: keyframes, interpolation and cutting edge. Immutable once built.
class Trajectory {
public:
  /// A blade at rest at the origin (one keyframe at t = 0, default edge).
  Trajectory();
  /// Builds a trajectory. Directions are normalised and normals made orthogonal to them and unit.
  /// Throws std::invalid_argument for no keyframes, times not strictly increasing, a zero
  /// direction, a normal parallel to its direction or a zero-length edge (the scenario parser
  /// reports these as input errors before it gets here).
  Trajectory(std::vector<Keyframe> keyframes, Interpolation mode, BladeEdge edge);

  /// The blade's pose at @p t (s); before the first keyframe the first pose, after the last the
  /// last.
  BladePose poseAt(double t) const;
  /// The blade's frame at time t: the reference point (mm) and the axes as columns (the
  /// blade's direction, across it in its plane, its normal), blade-local (a, b, c) mm being
  /// ref + a col(0) + b col(1) + c col(2).
  std::pair<Eigen::Vector3d, Eigen::Matrix3d> frameAt(double t) const;

  /// The swept surface of the cutting edge over [t0, t1] (s, t0 <= t1; clamped like poseAt).
  /// The interval is split at every keyframe inside it, then each piece into equal steps so
  /// that neither end of the edge moves more than @p maxLengthMm along its path within one
  /// step, then any step whose heel or tip chord is still longer than @p maxLengthMm is halved
  /// until it is not. Quads come in time order; t0 == t1 gives none.
  /// Throws std::invalid_argument for t1 < t0 or maxLengthMm <= 0, std::length_error beyond
  /// 10 million quads.
  std::vector<EdgeQuad> sweep(double t0, double t1, double maxLengthMm) const;

  /// The box (mm) that holds the cutting edge over the whole trajectory (sampled every
  /// 0.25 mm of edge travel and grown by that step).
  Aabb reachBox() const;

  double startTime() const { return keyframes_.front().t; } ///< s
  double endTime() const { return keyframes_.back().t; }    ///< s
  Interpolation interpolation() const { return mode_; }
  const BladeEdge& edge() const { return edge_; }
  /// The keyframes as normalised on construction.
  const std::vector<Keyframe>& keyframes() const { return keyframes_; }

private:
  Eigen::Quaterniond orientationAt(double t) const;
  // Equal steps over [a, b] so neither edge end travels more than maxLength; halves on chord.
  void sweepPiece(double a, double b, double maxLength, std::vector<EdgeQuad>& out) const;

  std::vector<Keyframe> keyframes_;
  std::vector<double> times_;                 // keyframe times, s
  std::vector<Eigen::Vector3d> tips_;         // keyframe reference points, mm
  std::vector<Eigen::Quaterniond> rotations_; // blade frame (e1, e2, e3) per keyframe
  Interpolation mode_ = Interpolation::Linear;
  BladeEdge edge_;
};

/// The blade frame of a keyframe given as rotation angles instead of direction and normal:
/// R = Rz(rz) * Ry(ry) * Rx(rx) (rotate about world x, then y, then z) applied to the rest blade,
/// which points straight down (direction (0, 0, -1)) with its plane normal along +y.
/// @param[in]  anglesDeg  rx, ry, rz in degrees
/// @param[out] direction  unit heel-to-tip direction
/// @param[out] normal     unit blade-plane normal
void rotationToBlade(const Eigen::Vector3d& anglesDeg, Eigen::Vector3d& direction,
                     Eigen::Vector3d& normal);

} // namespace incise::scenarios
