// The plausibility checks: a stable pinned bar passes; each check fails the run it is made
// for, names itself and the setting to change; a near miss warns.
#include "incise/engine/plausibility.h"

#include <cmath>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/engine/lattice_body.h"

namespace incise::engine {
namespace {

const std::array<int, 3> kBar{6, 2, 2};

std::vector<std::uint32_t> leftFace() {
  std::vector<std::uint32_t> ids;
  for (int k = 0; k <= kBar[2]; ++k)
    for (int j = 0; j <= kBar[1]; ++j) ids.push_back(latticeParticleId(kBar, 0, j, k));
  return ids;
}

/// Runs @p steps steps, checking after each; returns the first failure.
std::optional<PlausibilityFailure> runChecked(Solver& s, PlausibilityMonitor& monitor, int steps) {
  for (int i = 0; i < steps; ++i) {
    s.step();
    if (auto f = monitor.check(s)) return f;
  }
  return std::nullopt;
}

/// Settings under which the bar holds: one goal pass per substep pulls a particle part of the
/// way, so gravity's pull per substep (g h^2) must stay small against the cell size.
SolverOptions holding() {
  SolverOptions o;
  o.substeps = 8;
  o.iterations = 1;
  return o;
}

TEST(Plausibility, BlockStandingOnItsPinnedBasePassesEveryCheck) {
  const std::array<int, 3> cells{4, 4, 3};
  Material m;
  m.stiffness = 0.7;
  const BodyDef body = makeLatticeBody(cells, 1.0, m);
  Solver s(body, holding());
  std::vector<std::uint32_t> base;
  for (int j = 0; j <= cells[1]; ++j)
    for (int i = 0; i <= cells[0]; ++i) base.push_back(latticeParticleId(cells, i, j, 0));
  s.setPinned(base);
  PlausibilityMonitor monitor(s);
  const auto failure = runChecked(s, monitor, 120);
  EXPECT_FALSE(failure) << failure->message;
  for (const PlausibilityValue& p : monitor.peaks()) {
    EXPECT_LT(p.value, monitor.limits().warnFraction * p.limit) << plausibilityCheckName(p.check) << " at step " << p.step;
    EXPECT_GT(p.step, 0u);
  }
  EXPECT_GT(monitor.peaks()[0].value, 0.0); // the block settles a little
  EXPECT_TRUE(monitor.nearMisses().empty());
}

TEST(Plausibility, BarWithOneGoalPassPerStepSagsBeyondItsSize) {
  // Default solver settings (one substep of 1/60 s, two passes): the 6 mm bar sags 8 mm in
  // two steps, which the displacement check calls implausible.
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body);
  s.setPinned(leftFace());
  PlausibilityMonitor monitor(s);
  const auto failure = runChecked(s, monitor, 60);
  ASSERT_TRUE(failure);
  EXPECT_EQ(failure->value.check, PlausibilityCheck::Displacement);
}

TEST(Plausibility, SoftBarWithALongStepAndStrongGravitySagsTooFar) {
  Material m;
  m.stiffness = 0.05;
  const BodyDef body = makeLatticeBody(kBar, 1.0, m);
  SolverOptions o;
  o.dt = 0.1;
  o.gravity = {0, 0, -981000};
  Solver s(body, o);
  s.setPinned(leftFace());
  PlausibilityMonitor monitor(s);
  const auto failure = runChecked(s, monitor, 60);
  ASSERT_TRUE(failure);
  EXPECT_GT(failure->value.value, failure->value.limit);
  EXPECT_EQ(failure->value.step, s.stepIndex());
  EXPECT_NE(failure->message.find(plausibilityCheckName(failure->value.check)), std::string::npos);
  EXPECT_NE(failure->message.find("simulation.substeps"), std::string::npos) << failure->message;
}

TEST(Plausibility, AMirroredBodyFailsTheInvertedShare) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  SolverOptions o;
  o.gravity.setZero();
  Solver s(body, o);
  PlausibilityMonitor monitor(s);
  std::vector<Eigen::Vector3d> x = body.restPositions;
  for (auto& p : x) p.y() = kBar[1] - p.y(); // every cluster turned inside out, in place
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  const auto failure = runChecked(s, monitor, 1);
  ASSERT_TRUE(failure);
  EXPECT_EQ(failure->value.check, PlausibilityCheck::InvertedShare);
  EXPECT_GT(failure->value.value, 0.5);
}

TEST(Plausibility, EnergyFromNowhereFailsTheEnergyGain) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  SolverOptions o;
  o.dt = 1e-4;
  o.gravity.setZero();
  Solver s(body, o);
  PlausibilityMonitor monitor(s);
  // A rigid spin at 2000 rad/s: no inversion, little displacement per step, much energy.
  const Eigen::Vector3d centre(3, 1, 1), omega(0, 0, 2000);
  std::vector<Eigen::Vector3d> v;
  for (const auto& r : body.restPositions) v.push_back(omega.cross(r - centre));
  s.setState(body.restPositions, v);
  const auto failure = runChecked(s, monitor, 1);
  ASSERT_TRUE(failure);
  EXPECT_EQ(failure->value.check, PlausibilityCheck::EnergyGain) << failure->message;
}

TEST(Plausibility, FreeFallIsNotADisplacement) {
  // Without pins the displacement is taken from the body's mean motion.
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body);
  PlausibilityMonitor monitor(s);
  EXPECT_FALSE(runChecked(s, monitor, 60)) << "fell " << body.restPositions[0].z() - s.positions()[0].z() << " mm";
  EXPECT_LT(monitor.peaks()[0].value, 1e-6);
}

TEST(Plausibility, ACheckAboveHalfItsLimitWarns) {
  Material m;
  m.stiffness = 0.7;
  const BodyDef body = makeLatticeBody(kBar, 1.0, m);
  Solver first(body, holding());
  first.setPinned(leftFace());
  PlausibilityMonitor probe(first);
  ASSERT_FALSE(runChecked(first, probe, 60));
  const double sag = probe.peaks()[0].value;
  ASSERT_GT(sag, 0.0);
  Solver second(body, holding());
  second.setPinned(leftFace());
  PlausibilityLimits limits;
  limits.displacement = 1.5 * sag; // the same run now comes to two thirds of the limit
  PlausibilityMonitor monitor(second, limits);
  ASSERT_FALSE(runChecked(second, monitor, 60));
  const auto warnings = monitor.nearMisses();
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("displacement"), std::string::npos) << warnings[0];
  EXPECT_NE(warnings[0].find("67 %"), std::string::npos) << warnings[0];
}

TEST(Plausibility, LimitsAreValidated) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body);
  PlausibilityLimits bad;
  bad.invertedShare = 0.0;
  EXPECT_THROW(PlausibilityMonitor(s, bad), InputError);
  bad = PlausibilityLimits{};
  bad.warnFraction = 1.0;
  EXPECT_THROW(PlausibilityMonitor(s, bad), InputError);
}

} // namespace
} // namespace incise::engine
