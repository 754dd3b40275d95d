#include "incise/engine/mls.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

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

MlsModel::MlsModel(const BodyDef& body, const MlsOptions& options) {
  const std::size_t np = body.particleCount();
  std::vector<std::uint32_t> count(np + 1, 0);
  for (const auto& e : body.edges) {
    ++count[e[0] + 1];
    ++count[e[1] + 1];
  }
  offsets_.assign(np + 1, 0);
  for (std::size_t p = 0; p < np; ++p) offsets_[p + 1] = offsets_[p] + count[p + 1];
  neighbours_.assign(offsets_.back(), 0);
  std::vector<std::uint32_t> fill(offsets_.begin(), offsets_.end() - 1);
  for (const auto& e : body.edges) {
    neighbours_[fill[e[0]]++] = e[1];
    neighbours_[fill[e[1]]++] = e[0];
  }
  weightedU_.assign(neighbours_.size(), Eigen::Vector3d::Zero());
  invMoment_.assign(np, Eigen::Matrix3d::Zero());
  nullProjector_.assign(np, Eigen::Matrix3d::Zero());
  std::vector<std::uint8_t> clampedFlag(np, 0);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 512), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      // Sort each row so sums run in a fixed order whatever the edge order.
      std::sort(neighbours_.begin() + offsets_[i], neighbours_.begin() + offsets_[i + 1]);
      double hmax = 0.0;
      for (std::uint32_t t = offsets_[i]; t < offsets_[i + 1]; ++t)
        hmax = std::max(hmax, (body.restPositions[neighbours_[t]] - body.restPositions[i]).norm());
      const double h2 = std::pow(options.kernelScale * hmax, 2);
      Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
      for (std::uint32_t t = offsets_[i]; t < offsets_[i + 1]; ++t) {
        const Eigen::Vector3d u = body.restPositions[neighbours_[t]] - body.restPositions[i];
        const double s = h2 > 0.0 ? 1.0 - u.squaredNorm() / h2 : 0.0;
        const double w = s > 0.0 ? s * s * s : 0.0;
        weightedU_[t] = w * u;
        a += w * u * u.transpose();
      }
      if (offsets_[i + 1] == offsets_[i]) continue;
      int clamped = 0;
      invMoment_[i] = pseudoInverseSymmetric(a, options.clampRatio, &clamped);
      clampedFlag[i] = clamped > 0 ? 1 : 0;
      if (clamped > 0) nullProjector_[i] = Eigen::Matrix3d::Identity() - a * invMoment_[i];
    }
  });
  for (std::uint8_t f : clampedFlag) clamped_ += f;
}

void MlsModel::deformationGradients(const std::vector<Eigen::Vector3d>& positions,
                                    std::vector<Eigen::Matrix3d>& outF) const {
  const std::size_t np = invMoment_.size();
  outF.resize(np);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, np, 1024), [&](const auto& range) {
    for (std::size_t i = range.begin(); i != range.end(); ++i) {
      if (offsets_[i + 1] == offsets_[i]) {
        outF[i] = Eigen::Matrix3d::Identity();
        continue;
      }
      Eigen::Matrix3d b = Eigen::Matrix3d::Zero();
      for (std::uint32_t t = offsets_[i]; t < offsets_[i + 1]; ++t)
        b += (positions[neighbours_[t]] - positions[i]) * weightedU_[t].transpose();
      // A rank-deficient moment leaves F without its missing directions; they map as the
      // identity so a particle with coplanar neighbours does not read as crushed flat.
      outF[i] = b * invMoment_[i] + nullProjector_[i];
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
