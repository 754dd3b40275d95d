// From where the tissue is to where it was: maps points of the deformed tissue back to rest
// coordinates, so that an instrument cuts the tissue it actually meets.
//
// The displacement field u (current minus rest position) is interpolated at a rest point X
// from the particles near it by moving least squares: a linear fit with weights
// (1 - d^2 / R^2)^2 within R = 2 cells, which reproduces any affine motion exactly. Near the
// surface and in the air (a sparse or flat neighbourhood within R) the same fit over 4 R
// supplies the slope and, further out, the value, so the field stays continuous into the air
// and still reproduces an affine motion up to R beyond the tissue; from R to 2 R out it blends
// into that neighbourhood's mean displacement (a slope extrapolated far would throw points in
// the air about), and out of every particle's reach into the body's mean displacement. A world point x maps to the rest point X with X + u(X) = x,
// found by Newton's method with the fit's slope as the gradient (I + slope is the deformation
// gradient, invertible wherever the tissue is not inverted).
//
// Across a cut the two walls' particles share rest positions and differ in displacement: the
// fit blends them over about R, so a point in the gap between two open walls maps to the cut's
// own rest position, between them.
#pragma once

#include <cstdint>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

namespace incise::engine {

class RestMapper {
public:
  /// @param[in] cellSize the lattice's cell size, mm (> 0): sets the interpolation radius
  explicit RestMapper(double cellSize);

  /// Takes a step's state: indexes the rest positions of particles not seen before (rest
  /// positions never move; a cut only appends particles) and the body's mean displacement at
  /// @p current (for points out of every particle's reach). Call it whenever the particles
  /// moved or were added, before mapping.
  void update(const std::vector<Eigen::Vector3d>& rest, const std::vector<Eigen::Vector3d>& current,
              const std::vector<double>& masses);

  /// The rest point that sits at world point @p x when the particles are at @p current
  /// (as given to the last update). Particles of zero mass in @p masses (removed by an
  /// excision) take no part. mm.
  Eigen::Vector3d toRest(const Eigen::Vector3d& x, const std::vector<Eigen::Vector3d>& current,
                         const std::vector<double>& masses);

  /// The interpolated displacement's gradient at rest point @p rest.
  Eigen::Matrix3d gradientAt(const Eigen::Vector3d& rest, const std::vector<Eigen::Vector3d>& current,
                             const std::vector<double>& masses) const {
    return field(rest, current, masses).slope;
  }

  /// Points whose Newton iteration had not settled after its last iteration.
  std::size_t unsettled() const { return unsettled_; }

private:
  struct Fit {
    Eigen::Vector3d value = Eigen::Vector3d::Zero();  ///< displacement at the point, mm
    Eigen::Matrix3d slope = Eigen::Matrix3d::Zero();  ///< its gradient
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();   ///< the weighted mean displacement, mm
    double weight = 0.0;  ///< sum of the weights
    double spread = 0.0;  ///< smallest variance of the neighbours' offsets, in radius^2
    double nearest = 0.0; ///< distance to the nearest particle (the radius when none), mm
  };
  /// The grid key of bucket (i, j, k).
  static std::int64_t keyOf(std::int64_t i, std::int64_t j, std::int64_t k);
  /// Calls visit(d, |d|^2 / radius^2, displacement) for every live particle within @p radius of
  /// @p rest, d its rest offset from @p rest.
  template <class Visit>
  void forEachWithin(const Eigen::Vector3d& rest, double radius, const std::vector<Eigen::Vector3d>& current,
                     const std::vector<double>& masses, Visit&& visit) const;
  /// The moving-least-squares linear fit of the displacement at @p rest over @p radius, its
  /// undetermined slope taken from @p priorSlope (zero when null).
  Fit linearFit(const Eigen::Vector3d& rest, double radius, const std::vector<Eigen::Vector3d>& current,
                const std::vector<double>& masses, const Eigen::Matrix3d* priorSlope) const;
  /// The displacement and its gradient at @p rest.
  Fit field(const Eigen::Vector3d& rest, const std::vector<Eigen::Vector3d>& current,
            const std::vector<double>& masses) const;

  double radius_;
  double bucket_;
  std::vector<Eigen::Vector3d> rest_;
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> grid_;
  std::size_t unsettled_ = 0;
  Eigen::Vector3d meanDisplacement_ = Eigen::Vector3d::Zero();
};

} // namespace incise::engine
