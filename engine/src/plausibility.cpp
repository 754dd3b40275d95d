#include "incise/engine/plausibility.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "incise/base/error.h"

namespace incise::engine {

namespace {

constexpr double kMinGravity = 9810.0; // mm/s^2: the energy scale of a run without gravity

double restDiagonal(const BodyDef& body) {
  Eigen::Vector3d lo = body.restPositions[0], hi = lo;
  for (const auto& r : body.restPositions) {
    lo = lo.cwiseMin(r);
    hi = hi.cwiseMax(r);
  }
  return std::max((hi - lo).norm(), characteristicCellSize(body));
}

/// Largest displacement from rest of a clustered unpinned particle, less the largest of a
/// pinned one, mm. Without pins, displacements are taken from the mean displacement (a body
/// that nothing holds falls as a whole).
double excessDisplacement(const Solver& solver) {
  const std::vector<Eigen::Vector3d>& x = solver.positions();
  const std::vector<Eigen::Vector3d>& rest = solver.body().restPositions;
  const std::size_t n = std::min(x.size(), rest.size());
  auto clustered = [&](std::size_t p) { return solver.membershipCount(p) > 0; };
  std::vector<std::uint8_t> pinned(x.size(), 0);
  double pinMax = 0.0;
  for (std::uint32_t p : solver.pinnedParticles()) {
    pinned[p] = 1;
    pinMax = std::max(pinMax, (x[p] - rest[p]).norm());
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  if (solver.pinnedParticles().empty()) {
    std::size_t count = 0;
    for (std::size_t p = 0; p < n; ++p)
      if (clustered(p)) {
        mean += x[p] - rest[p];
        ++count;
      }
    if (count > 0) mean /= static_cast<double>(count);
  }
  double freeMax = 0.0;
  for (std::size_t p = 0; p < n; ++p)
    if (!pinned[p] && clustered(p)) freeMax = std::max(freeMax, (x[p] - rest[p] - mean).norm());
  return std::max(0.0, freeMax - pinMax);
}

double share(std::size_t part, std::size_t whole) {
  return whole > 0 ? static_cast<double>(part) / static_cast<double>(whole) : 0.0;
}

} // namespace

const char* plausibilityCheckName(PlausibilityCheck check) {
  switch (check) {
  case PlausibilityCheck::Displacement: return "displacement";
  case PlausibilityCheck::InvertedShare: return "inverted_share";
  case PlausibilityCheck::SpeedLimitShare: return "speed_limit_share";
  case PlausibilityCheck::EnergyGain: return "energy_gain";
  }
  return "unknown";
}

const char* plausibilityCheckFix(PlausibilityCheck check) {
  switch (check) {
  case PlausibilityCheck::Displacement:
    return "the tissue sagged or flew far beyond its pins: check material.youngs_modulus_kpa "
           "(soft tissue is 1..1000 kPa) and the pins, raise simulation.iterations or "
           "simulation.cg_iterations (the report's stability.residual says how far each step "
           "is from converged), or lower gravity or material.plasticity.max";
  case PlausibilityCheck::InvertedShare:
    return "too many cluster fits turned inside out: raise simulation.iterations or "
           "simulation.cg_iterations, or hold the tissue (pins) where it is crushed";
  case PlausibilityCheck::SpeedLimitShare:
    return "particles hit the solver's speed limit: lower simulation.dt or raise "
           "simulation.substeps";
  case PlausibilityCheck::EnergyGain:
    return "the tissue gained energy that nothing put in: lower simulation.dt or raise "
           "simulation.substeps (or lower material.plasticity.max)";
  }
  return "";
}

PlausibilityMonitor::PlausibilityMonitor(const Solver& solver, const PlausibilityLimits& limits)
    : limits_(limits), last_(solver.counters()) {
  for (double l : {limits.displacement, limits.invertedShare, limits.speedLimitShare, limits.energyGain})
    if (!(l > 0.0) || !std::isfinite(l))
      throw InputError("plausibility limits: every limit must be a finite number > 0");
  if (!(limits.warnFraction > 0.0 && limits.warnFraction < 1.0))
    throw InputError("plausibility limits: warnFraction must be in (0, 1); 0.5 is typical");
  const BodyDef& body = solver.body();
  diagonal_ = restDiagonal(body);
  double mass = 0.0;
  for (double m : body.masses) mass += m;
  energyScale_ = mass * std::max(solver.options().gravity.norm(), kMinGravity) * diagonal_;
  drift0_ = solver.counters().energyDrift;
  const std::array<double, kPlausibilityChecks> limit{limits.displacement, limits.invertedShare,
                                                      limits.speedLimitShare, limits.energyGain};
  for (std::size_t k = 0; k < kPlausibilityChecks; ++k)
    peaks_[k] = {static_cast<PlausibilityCheck>(k), 0.0, limit[k], 0};
}

std::optional<PlausibilityFailure> PlausibilityMonitor::check(const Solver& solver) {
  const StabilityCounters& c = solver.counters();
  const std::array<double, kPlausibilityChecks> value{
      excessDisplacement(solver) / diagonal_,
      share(c.invertedClusters - last_.invertedClusters, c.clusterFits - last_.clusterFits),
      share(c.speedLimitHits - last_.speedLimitHits, c.particleSubsteps - last_.particleSubsteps),
      (c.energyDrift - drift0_) / energyScale_};
  last_ = c;
  std::optional<PlausibilityFailure> failure;
  for (std::size_t k = 0; k < kPlausibilityChecks; ++k) {
    PlausibilityValue& peak = peaks_[k];
    // A non-finite value is as bad as it gets.
    const double v = std::isfinite(value[k]) ? value[k] : std::numeric_limits<double>::infinity();
    if (peak.step == 0 || v > peak.value) {
      peak.value = v;
      peak.step = solver.stepIndex();
    }
    if (failure || !(v > peak.limit)) continue;
    failure = PlausibilityFailure{{peak.check, v, peak.limit, solver.stepIndex()}, {}};
    std::ostringstream m;
    m << "implausible physics after step " << solver.stepIndex() << " (t = " << solver.time()
      << " s): " << plausibilityCheckName(peak.check) << " = " << v << " exceeds its limit "
      << peak.limit << "; " << plausibilityCheckFix(peak.check);
    failure->message = m.str();
  }
  return failure;
}

std::vector<std::string> PlausibilityMonitor::nearMisses() const {
  std::vector<std::string> out;
  for (const PlausibilityValue& p : peaks_) {
    if (!(p.value > limits_.warnFraction * p.limit) || p.value > p.limit) continue;
    std::ostringstream m;
    m << "physics came close to implausible: " << plausibilityCheckName(p.check) << " reached "
      << p.value << " at step " << p.step << ", " << std::lround(100.0 * p.value / p.limit)
      << " % of its limit " << p.limit << "; " << plausibilityCheckFix(p.check);
    out.push_back(m.str());
  }
  return out;
}

} // namespace incise::engine
