// Moving least squares over topological neighbours: per-particle deformation gradients,
// Green strain, and embedding of finer points (surface vertices) into the particles.
//
// For particle i with neighbours j (BodyDef::edges, so never across a cut: a cut removes
// the edges it crosses), with rest offsets u_ij = r_j - r_i and world offsets x_ij = x_j - x_i:
//   F_i (sum_j w_ij u_ij u_ij^T) = sum_j w_ij x_ij u_ij^T,
// solved with a pseudo-inverse that zeroes eigenvalues below clampRatio * the largest (a
// boundary or cut particle whose neighbours are coplanar has a rank-deficient moment). The
// directions the neighbours do not span are completed as a rotation (see
// deformationGradients), so a rigid motion gives F = R and no strain at every particle.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/body.h"
#include "incise/engine/row_slots.h"

namespace incise::engine {

/// Pseudo-inverse of a symmetric positive semi-definite 3x3 matrix: eigenvalues below
/// ratio * the largest are treated as zero.
/// @param[in]  a          the matrix
/// @param[in]  ratio      relative clamp threshold (e.g. 1e-4)
/// @param[out] outClamped number of eigenvalues clamped (0..3); may be null
/// @return the pseudo-inverse (zero when a is zero)
Eigen::Matrix3d pseudoInverseSymmetric(const Eigen::Matrix3d& a, double ratio, int* outClamped);

/// Options of the MLS model.
struct MlsOptions {
  /// Relative threshold below which moment-matrix eigenvalues are clamped to zero.
  double clampRatio = 1e-4;
  /// Kernel radius as a multiple of the particle's longest neighbour distance; the weight is
  /// the poly6 shape (1 - |u|^2/h^2)^3.
  double kernelScale = 2.0;
};

/// Per-particle MLS operator, precomputed from the rest shape and the edges.
class MlsModel {
public:
  MlsModel() = default;
  /// @param[in] body    the body (rest positions and edges are read)
  /// @param[in] options clamp and kernel settings
  explicit MlsModel(const BodyDef& body, const MlsOptions& options = MlsOptions{});

  /// Deformation gradient of every particle. A particle without neighbours gets identity.
  /// Where the neighbours span a plane only, the plane's normal maps to the unit normal of
  /// its image; where they span a line, the other directions turn with the line. So the
  /// strain of such a particle is exact within its neighbourhood's span and reads no
  /// stretch across it.
  /// @param[in]  positions world positions, mm, one per particle
  /// @param[out] outF      resized to the particle count
  void deformationGradients(const std::vector<Eigen::Vector3d>& positions,
                            std::vector<Eigen::Matrix3d>& outF) const;

  /// Green strain magnitude |E|_F, E = (F^T F - I)/2, of every particle (dimensionless).
  /// @param[in]  positions world positions, mm
  /// @param[out] outStrain resized to the particle count
  void greenStrain(const std::vector<Eigen::Vector3d>& positions,
                   std::vector<double>& outStrain) const;

  /// Number of particles whose moment matrix needed a clamp (rank deficient). Their clamped
  /// directions are completed as a rotation in F.
  std::size_t clampedParticles() const { return clamped_; }
  /// Whether particle p's moment matrix needed a clamp.
  bool clamped(std::size_t p) const { return clampedFlag_[p] != 0; }
  /// Directions particle p's neighbours span (3 unless clamped; 0 without neighbours).
  int rank(std::size_t p) const { return rank_[p]; }
  /// A rotation whose first rank(p) columns span particle p's neighbourhood (identity when
  /// rank(p) is 3).
  const Eigen::Matrix3d& frame(std::size_t p) const { return frame_[p]; }

  /// Recomputes the rows of some particles after a topology change edited the body in place
  /// (new particles appended): their neighbours (from body.edges), weights and moments,
  /// written in place where they fit; the other rows stay as they are. The result equals MlsModel(body, options) when @p particles holds
  /// every particle whose edges changed.
  /// @param[in] body      the updated body
  /// @param[in] particles sorted, unique particle ids (new particles included)
  void update(const BodyDef& body, const std::vector<std::uint32_t>& particles);
  /// Number of particles.
  std::size_t size() const { return invMoment_.size(); }

private:
  RowSlots rows_;                             // each particle's run in the two arrays below
  std::vector<std::uint32_t> neighbours_;     // neighbour ids, sorted per particle
  std::vector<Eigen::Vector3d> weightedU_;    // w_ij u_ij per neighbour
  std::vector<Eigen::Matrix3d> invMoment_;    // pseudo-inverse of sum w u u^T per particle
  std::vector<Eigen::Matrix3d> frame_;        // moment eigenframe, spanned directions first (clamped rows)
  std::vector<std::uint8_t> rank_;            // directions the neighbours span (0..3)
  std::vector<std::uint8_t> clampedFlag_;     // per particle: the moment needed a clamp
  std::size_t clamped_ = 0;
  MlsOptions options_;
  // Buffer reused by update() (whole-body sized: a fresh one would fault in new pages).
  std::vector<std::uint32_t> rowScratch_;
};

/// A point embedded into nearby particles: its world position is the linear combination
/// sum_k coefficients[k] * x[particles[k]] (an affine MLS fit evaluated at the point).
struct PointEmbedding {
  std::vector<std::uint32_t> particles; ///< the nearby particles used
  std::vector<double> coefficients;     ///< one per particle; they sum to 1
};

/// Embeds a point given its rest position and some nearby particles (e.g. those of the cell
/// containing it): fits x = xbar + F (r - rbar) by weighted least squares over the particles'
/// rest and world positions and evaluates it at the point; since the fit is linear in the
/// world positions the result is stored as coefficients. With fewer than 4 or coplanar
/// particles the pseudo-inverse keeps the fit in their span (barycentric-like).
/// @param[in] restPoint      the point, rest space, mm
/// @param[in] nearby         particle ids (non-empty)
/// @param[in] restPositions  rest positions of all particles, mm
/// @return the embedding
PointEmbedding embedPoint(const Eigen::Vector3d& restPoint,
                          const std::vector<std::uint32_t>& nearby,
                          const std::vector<Eigen::Vector3d>& restPositions);

/// World position of an embedded point.
/// @param[in] embedding  from embedPoint
/// @param[in] positions  world positions of all particles, mm
Eigen::Vector3d evaluateEmbedding(const PointEmbedding& embedding,
                                  const std::vector<Eigen::Vector3d>& positions);

} // namespace incise::engine
