#include "incise/engine/mls.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "csr_patch.h"

namespace incise::engine {

Eigen::Matrix3d pseudoInverseSymmetric(const Eigen::Matrix3d& a, double ratio, int* outClamped) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(a);
  const Eigen::Vector3d ev = es.eigenvalues();
  const double top = std::max(std::abs(ev[0]), std::abs(ev[2]));
  int clamped = 0;
  Eigen::Vector3d inv = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) {
    if (top > 0.0 && ev[k] > ratio * top) inv[k] = 1.0 / ev[k];
    else ++clamped;
  }
  if (outClamped) *outClamped = clamped;
  if (clamped == 3) return Eigen::Matrix3d::Zero();
  return es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
}

namespace {

/// One particle's MLS row: sorts its neighbours (so sums run in a fixed order whatever the
/// edge order), then the weighted offsets, the moment's pseudo-inverse and its eigenframe.
/// @param[out] outFrame  a rotation whose first @p outRank columns span the neighbourhood
/// @param[out] outRank   eigenvalues kept by the clamp (3: full rank)
/// @return whether the moment needed a clamp
bool computeRow(const BodyDef& body, const MlsOptions& options, std::size_t i, std::uint32_t* nb,
                std::uint32_t* nbEnd, Eigen::Vector3d* outWeightedU, Eigen::Matrix3d& outInv,
                Eigen::Matrix3d& outFrame, std::uint8_t& outRank) {
  std::sort(nb, nbEnd);
  outInv.setZero();
  outFrame.setIdentity();
  outRank = 0;
  double hmax = 0.0;
  for (const std::uint32_t* t = nb; t != nbEnd; ++t)
    hmax = std::max(hmax, (body.restPositions[*t] - body.restPositions[i]).norm());
  const double h2 = std::pow(options.kernelScale * hmax, 2);
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  for (const std::uint32_t* t = nb; t != nbEnd; ++t) {
    const Eigen::Vector3d u = body.restPositions[*t] - body.restPositions[i];
    const double s = h2 > 0.0 ? 1.0 - u.squaredNorm() / h2 : 0.0;
    const double w = s > 0.0 ? s * s * s : 0.0;
    outWeightedU[t - nb] = w * u;
    a += w * u * u.transpose();
  }
  if (nb == nbEnd) return false;
  int clamped = 0;
  outInv = pseudoInverseSymmetric(a, options.clampRatio, &clamped);
  outRank = static_cast<std::uint8_t>(3 - clamped);
  if (clamped > 0) {
    // Eigenvectors by decreasing eigenvalue: the kept (spanned) directions come first.
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(a);
    for (int k = 0; k < 3; ++k) outFrame.col(k) = es.eigenvectors().col(2 - k);
    if (outFrame.determinant() < 0.0) outFrame.col(2) *= -1.0;
  }
  return clamped > 0;
}

/// F of a particle whose neighbours span only @p rank directions (the first columns of
/// @p frame): @p spanned maps those directions and is zero on the others. The unseen directions
/// are completed so that a rigid motion gives a rotation: across a plane, the unit normal of
/// the mapped plane; across a line, the rotation that takes the line to its image.
Eigen::Matrix3d completeGradient(const Eigen::Matrix3d& spanned, const Eigen::Matrix3d& frame, int rank) {
  if (rank >= 3) return spanned;
  if (rank == 0) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d a = spanned * frame.col(0);
  if (rank == 2) {
    const Eigen::Vector3d c = a.cross(spanned * frame.col(1));
    const double len = c.norm();
    const Eigen::Vector3d image = len > 0.0 ? Eigen::Vector3d(c / len) : Eigen::Vector3d(frame.col(2));
    return spanned + image * frame.col(2).transpose();
  }
  const double len = a.norm();
  const Eigen::Matrix3d r =
      len > 0.0 ? Eigen::Quaterniond::FromTwoVectors(frame.col(0), a / len).toRotationMatrix()
                : Eigen::Matrix3d::Identity();
  return spanned + r * (Eigen::Matrix3d::Identity() - frame.col(0) * frame.col(0).transpose());
}

} // namespace

MlsModel::MlsModel(const BodyDef& body, const MlsOptions& options) : options_(options) {
  const std::size_t np = body.particleCount();
  std::vector<std::uint32_t> offsets(np + 1, 0);
  for (const auto& e : body.edges) {
    ++offsets[e[0] + 1];
    ++offsets[e[1] + 1];
  }
  for (std::size_t p = 0; p < np; ++p) offsets[p + 1] += offsets[p];
  neighbours_.assign(offsets.back(), 0);
  std::vector<std::uint32_t> fill(offsets.begin(), offsets.end() - 1);
  for (const auto& e : body.edges) {
    neighbours_[fill[e[0]]++] = e[1];
    neighbours_[fill[e[1]]++] = e[0];
  }
  rows_.assignCompact(offsets);
  weightedU_.assign(neighbours_.size(), Eigen::Vector3d::Zero());
  // Room for the particles cuts will add (update() appends rows).
  const std::size_t room = np + np / 4 + 64;
  invMoment_.reserve(room);
  frame_.reserve(room);
  rank_.reserve(room);
  rows_.reserve(room);
  invMoment_.assign(np, Eigen::Matrix3d::Zero());
  frame_.assign(np, Eigen::Matrix3d::Identity());
  rank_.assign(np, 0);
  clampedFlag_.assign(np, 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 512), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i)
      clampedFlag_[i] = computeRow(body, options_, i, neighbours_.data() + rows_.begin(i),
                                   neighbours_.data() + rows_.end(i), weightedU_.data() + rows_.begin(i),
                                   invMoment_[i], frame_[i], rank_[i]);
  });
  for (std::uint8_t f : clampedFlag_) clamped_ += f;
  detail::prewarm(rowScratch_, room);
  detail::reserveRoom(neighbours_);
  detail::reserveRoom(weightedU_);
}

void MlsModel::update(const BodyDef& body, const std::vector<std::uint32_t>& particles) {
  const std::size_t np = body.particleCount();
  // The touched rows' neighbours, from one scan of the edge list (edge order, as the full
  // build; each row is sorted afterwards anyway).
  constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();
  std::vector<std::uint32_t>& rowOf = rowScratch_;
  rowOf.assign(np, kNone);
  for (std::size_t k = 0; k < particles.size(); ++k) rowOf[particles[k]] = static_cast<std::uint32_t>(k);
  std::vector<std::vector<std::uint32_t>> rows(particles.size());
  for (const auto& e : body.edges) {
    if (rowOf[e[0]] != kNone) rows[rowOf[e[0]]].push_back(e[1]);
    if (rowOf[e[1]] != kNone) rows[rowOf[e[1]]].push_back(e[0]);
  }
  invMoment_.resize(np, Eigen::Matrix3d::Zero());
  frame_.resize(np, Eigen::Matrix3d::Identity());
  rank_.resize(np, 0);
  clampedFlag_.resize(np, 0);
  rows_.growRows(np);
  for (std::size_t k = 0; k < particles.size(); ++k)
    rows_.place(particles[k], static_cast<std::uint32_t>(rows[k].size()));
  neighbours_.resize(rows_.extent(), 0);
  weightedU_.resize(rows_.extent(), Eigen::Vector3d::Zero());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, particles.size(), 64), [&](const auto& range) {
    for (std::size_t k = range.begin(); k != range.end(); ++k) {
      const std::uint32_t i = particles[k];
      std::uint32_t* nb = neighbours_.data() + rows_.begin(i);
      std::copy(rows[k].begin(), rows[k].end(), nb);
      clampedFlag_[i] = computeRow(body, options_, i, nb, nb + rows[k].size(), weightedU_.data() + rows_.begin(i),
                                   invMoment_[i], frame_[i], rank_[i]);
    }
  });
  if (rows_.wasteful()) {
    std::vector<std::uint32_t> spareN;
    std::vector<Eigen::Vector3d> spareU;
    detail::compactArray(rows_, neighbours_, spareN);
    detail::compactArray(rows_, weightedU_, spareU);
    rows_.assignCompact(detail::compactOffsets(rows_));
    detail::reserveRoom(neighbours_);
    detail::reserveRoom(weightedU_);
  }
  clamped_ = 0;
  for (std::uint8_t f : clampedFlag_) clamped_ += f;
}

void MlsModel::deformationGradients(const std::vector<Eigen::Vector3d>& positions,
                                    std::vector<Eigen::Matrix3d>& outF) const {
  const std::size_t np = invMoment_.size();
  outF.resize(np);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      if (rows_.size(i) == 0) {
        outF[i] = Eigen::Matrix3d::Identity();
        continue;
      }
      Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
      for (std::uint32_t t = rows_.begin(i); t < rows_.end(i); ++t)
        b += (positions[neighbours_[t]] - positions[i]) * weightedU_[t].transpose();
      // A rank-deficient moment leaves F without its missing directions; they are completed
      // as a rotation, so a particle with coplanar neighbours does not read as crushed flat
      // and a rigid motion reads as no strain.
      outF[i] = completeGradient(b * invMoment_[i], frame_[i], rank_[i]);
    }
  });
}

void MlsModel::greenStrain(const std::vector<Eigen::Vector3d>& positions,
                           std::vector<double>& outStrain) const {
  std::vector<Eigen::Matrix3d> f;
  deformationGradients(positions, f);
  outStrain.resize(f.size());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, f.size(), 2048), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      const Eigen::Matrix3d e = 0.5 * (f[i].transpose() * f[i] - Eigen::Matrix3d::Identity());
      outStrain[i] = e.norm();
    }
  });
}

PointEmbedding embedPoint(const Eigen::Vector3d& restPoint,
                          const std::vector<std::uint32_t>& nearby,
                          const std::vector<Eigen::Vector3d>& restPositions) {
  PointEmbedding out;
  out.particles = nearby;
  out.coefficients.assign(nearby.size(), 0.0);
  if (nearby.empty()) return out;
  double hmax = 0.0;
  for (std::uint32_t p : nearby) hmax = std::max(hmax, (restPositions[p] - restPoint).norm());
  const double h2 = std::pow(1.5 * hmax, 2);
  std::vector<double> w(nearby.size(), 1.0);
  double wsum = 0.0;
  Eigen::Vector3d rbar = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < nearby.size(); ++k) {
    if (h2 > 0.0) {
      const double s = 1.0 - (restPositions[nearby[k]] - restPoint).squaredNorm() / h2;
      w[k] = s * s * s;
    }
    wsum += w[k];
    rbar += w[k] * restPositions[nearby[k]];
  }
  rbar /= wsum;
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  for (std::size_t k = 0; k < nearby.size(); ++k) {
    const Eigen::Vector3d d = restPositions[nearby[k]] - rbar;
    m += w[k] * d * d.transpose();
  }
  const Eigen::Matrix3d minv = pseudoInverseSymmetric(m, 1e-8, nullptr);
  // x(p) = xbar + F (p - rbar), F = (sum w (x - xbar) d^T) M^+, which is linear in x:
  // coefficient_k = w_k / W + w_k d_k^T M^+ (p - rbar)  (the second part sums to zero).
  const Eigen::Vector3d g = minv * (restPoint - rbar);
  for (std::size_t k = 0; k < nearby.size(); ++k) {
    const Eigen::Vector3d d = restPositions[nearby[k]] - rbar;
    out.coefficients[k] = w[k] / wsum + w[k] * d.dot(g);
  }
  return out;
}

Eigen::Vector3d evaluateEmbedding(const PointEmbedding& embedding,
                                  const std::vector<Eigen::Vector3d>& positions) {
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < embedding.particles.size(); ++k)
    x += embedding.coefficients[k] * positions[embedding.particles[k]];
  return x;
}

} // namespace incise::engine
