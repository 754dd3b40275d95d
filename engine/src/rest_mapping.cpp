// RestMapper: moving-least-squares displacement and its inversion by Newton's method.
#include "incise/engine/rest_mapping.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

namespace incise::engine {

namespace {
constexpr int kIterations = 40;
constexpr double kSettled = 1e-7; // of a cell: the residual that ends the iteration
constexpr double kFar = 4.0;      // the wide fit's radius, in near radii
} // namespace

RestMapper::RestMapper(double cellSize) : radius_(2.0 * cellSize), bucket_(2.0 * cellSize) {}

std::int64_t RestMapper::keyOf(std::int64_t i, std::int64_t j, std::int64_t k) {
  return (i & 0x1fffff) | ((j & 0x1fffff) << 21) | ((k & 0x1fffff) << 42);
}

void RestMapper::update(const std::vector<Eigen::Vector3d>& rest, const std::vector<Eigen::Vector3d>& current,
                        const std::vector<double>& masses) {
  const auto bucketOf = [&](double v) { return static_cast<std::int64_t>(std::floor(v / bucket_)); };
  for (std::size_t p = rest_.size(); p < rest.size(); ++p) {
    rest_.push_back(rest[p]);
    grid_[keyOf(bucketOf(rest[p].x()), bucketOf(rest[p].y()), bucketOf(rest[p].z()))].push_back(
        static_cast<std::uint32_t>(p));
  }
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double count = 0.0;
  for (std::size_t p = 0; p < std::min(rest_.size(), current.size()); ++p)
    if (p >= masses.size() || masses[p] > 0.0) {
      sum += current[p] - rest_[p];
      count += 1.0;
    }
  meanDisplacement_ = count > 0.0 ? Eigen::Vector3d(sum / count) : Eigen::Vector3d::Zero();
}

template <class Visit>
void RestMapper::forEachWithin(const Eigen::Vector3d& rest, double radius, const std::vector<Eigen::Vector3d>& current,
                               const std::vector<double>& masses, Visit&& visit) const {
  const double r2 = radius * radius;
  const auto lo = [&](double v) { return static_cast<std::int64_t>(std::floor((v - radius) / bucket_)); };
  const auto hi = [&](double v) { return static_cast<std::int64_t>(std::floor((v + radius) / bucket_)); };
  for (std::int64_t k = lo(rest.z()); k <= hi(rest.z()); ++k)
    for (std::int64_t j = lo(rest.y()); j <= hi(rest.y()); ++j)
      for (std::int64_t i = lo(rest.x()); i <= hi(rest.x()); ++i) {
        const auto it = grid_.find(keyOf(i, j, k));
        if (it == grid_.end()) continue;
        for (std::uint32_t p : it->second) {
          if (p >= current.size() || (p < masses.size() && !(masses[p] > 0.0))) continue;
          const Eigen::Vector3d d = rest_[p] - rest;
          const double dd = d.squaredNorm();
          if (dd < r2) visit(d, dd / r2, current[p] - rest_[p]);
        }
      }
}

RestMapper::Fit RestMapper::linearFit(const Eigen::Vector3d& rest, double radius,
                                      const std::vector<Eigen::Vector3d>& current, const std::vector<double>& masses,
                                      const Eigen::Matrix3d* priorSlope) const {
  // u(X + d) ~ a + B d, weights (1 - d^2 / radius^2)^2. A ridge pulls B towards the prior
  // slope (zero without one) where the neighbourhood leaves it undetermined: a flat patch of
  // surface particles, or one or two particles.
  Eigen::Matrix4d moment = Eigen::Matrix4d::Zero();
  Eigen::Matrix<double, 4, 3> rhs = Eigen::Matrix<double, 4, 3>::Zero();
  double nearest = 1.0; // squared, in radius^2
  forEachWithin(rest, radius, current, masses, [&](const Eigen::Vector3d& d, double s, const Eigen::Vector3d& u) {
    const double w = (1.0 - s) * (1.0 - s);
    const Eigen::Vector4d b(1.0, d.x(), d.y(), d.z());
    moment.noalias() += w * b * b.transpose();
    rhs.noalias() += w * b * u.transpose();
    nearest = std::min(nearest, s);
  });
  Fit fit;
  fit.nearest = std::sqrt(nearest) * radius;
  if (moment(0, 0) > 0.0) fit.mean = rhs.row(0).transpose() / moment(0, 0);
  fit.weight = moment(0, 0);
  if (!(fit.weight > 0.0)) return fit;
  const Eigen::Vector3d mean = moment.block<3, 1>(1, 0) / fit.weight;
  const Eigen::Matrix3d spread = moment.bottomRightCorner<3, 3>() / fit.weight - mean * mean.transpose();
  fit.spread = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(spread, Eigen::EigenvaluesOnly).eigenvalues()[0] /
               (radius * radius);
  const double ridge = (priorSlope ? 1e-2 : 1e-6) * radius * radius * fit.weight;
  Eigen::Matrix4d a = moment;
  a.bottomRightCorner<3, 3>() += ridge * Eigen::Matrix3d::Identity();
  if (priorSlope) rhs.bottomRows<3>() += ridge * priorSlope->transpose();
  const Eigen::Matrix<double, 4, 3> coef = a.ldlt().solve(rhs);
  if (!coef.allFinite()) {
    fit.value = rhs.row(0).transpose() / fit.weight;
    return fit;
  }
  fit.value = coef.row(0).transpose();
  fit.slope = coef.bottomRows<3>().transpose();
  return fit;
}

RestMapper::Fit RestMapper::field(const Eigen::Vector3d& rest, const std::vector<Eigen::Vector3d>& current,
                                  const std::vector<double>& masses) const {
  const Fit near = linearFit(rest, radius_, current, masses, nullptr);
  // A full, three-dimensional neighbourhood: the near fit alone.
  constexpr double kFull = 4.0, kSpread = 0.01;
  if (near.weight >= kFull && near.spread >= kSpread) return near;
  // Towards the surface and into the air: the fit over kFar R gives the slope the near one
  // lacks and the value where it has too few particles; beyond every particle's reach it
  // blends into the body's mean displacement. Each blend weight falls continuously to zero.
  const Fit far = linearFit(rest, kFar * radius_, current, masses, nullptr);
  // Ramped by the distance to the nearest particle (continuous): whole within half the reach.
  const double farShare = std::clamp(2.0 * (1.0 - far.nearest / (kFar * radius_)), 0.0, 1.0);
  // The linear fit extrapolates only a near radius into the air; beyond twice that the
  // neighbourhood's mean displacement takes over (a slope carried far out of the tissue would
  // throw points in the air centimetres away).
  const double linear = std::clamp(2.0 - far.nearest / radius_, 0.0, 1.0);
  Fit out;
  out.value = farShare * (linear * far.value + (1.0 - linear) * far.mean) + (1.0 - farShare) * meanDisplacement_;
  out.slope = (farShare * linear) * far.slope;
  if (!(near.weight > 0.0)) return out;
  const Fit guided = linearFit(rest, radius_, current, masses, &far.slope);
  const double nearShare = std::min(1.0, near.weight / kFull);
  out.value = nearShare * guided.value + (1.0 - nearShare) * out.value;
  out.slope = nearShare * guided.slope + (1.0 - nearShare) * out.slope;
  return out;
}

Eigen::Vector3d RestMapper::toRest(const Eigen::Vector3d& x, const std::vector<Eigen::Vector3d>& current,
                                   const std::vector<double>& masses) {
  // Newton on X + u(X) = x with the fit's slope for u's gradient (I + slope is the
  // deformation gradient, invertible where the tissue is not inverted: across an open wound
  // too, where the fixed-point iteration X <- x - u(X) would diverge). Steps are limited to
  // one radius; a singular gradient takes a damped fixed-point step instead.
  Eigen::Vector3d rest = x;
  const double settled = kSettled * 0.5 * radius_;
  for (int it = 0; it < kIterations; ++it) {
    const Fit f = field(rest, current, masses);
    const Eigen::Vector3d r = rest + f.value - x;
    if (r.norm() < settled) return rest;
    const Eigen::Matrix3d jac = Eigen::Matrix3d::Identity() + f.slope;
    Eigen::Vector3d step = -0.5 * r;
    if (jac.determinant() > 0.05) {
      const Eigen::Vector3d newton = jac.partialPivLu().solve(-r);
      if (newton.allFinite()) step = newton;
    }
    const double length = step.norm();
    if (length > radius_) step *= radius_ / length;
    rest += step;
  }
  ++unsettled_;
  return rest.allFinite() ? rest : x;
}

} // namespace incise::engine
