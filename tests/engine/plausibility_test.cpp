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

/// The default settings: the implicit step holds a stiff bar at any step length.
SolverOptions holding() { return SolverOptions{}; }

TEST(Plausibility, BlockStandingOnItsPinnedBasePassesEveryCheck) {
  const std::array<int, 3> cells{4, 4, 3};
  Material m;
  m.youngsModulus = 1e5;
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

TEST(Plausibility, VerySoftBarSagsBeyondItsSize) {
  // A 6 mm bar of 10 Pa (a thousandth of the softest tissue) hangs from its pinned end
  // further than its own length, which the displacement check calls implausible.
  Material m;
  m.youngsModulus = 10.0;
  const BodyDef body = makeLatticeBody(kBar, 1.0, m);
  Solver s(body);
  s.setPinned(leftFace());
  PlausibilityMonitor monitor(s);
  const auto failure = runChecked(s, monitor, 60);
  ASSERT_TRUE(failure);
  EXPECT_EQ(failure->value.check, PlausibilityCheck::Displacement);
}

TEST(Plausibility, SoftBarWithALongStepAndStrongGravitySagsTooFar) {
  Material m;
  m.youngsModulus = 3e3;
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
  EXPECT_NE(failure->message.find("simulation.iterations"), std::string::npos) << failure->message;
}

TEST(Plausibility, AMirroredBodyFailsTheInvertedShare) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  SolverOptions o;
  o.gravity.setZero();
  o.iterations = 1; // one fit per step: the mirrored one
  Solver s(body, o);
  PlausibilityLimits limits;
  limits.displacement = 100.0; // the snap back out of the mirror image is large too; not the check here
  PlausibilityMonitor monitor(s, limits);
  std::vector<Eigen::Vector3d> x = body.restPositions;
  for (auto& p : x) p.y() = kBar[1] - p.y(); // every cluster turned inside out, in place
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  const auto failure = runChecked(s, monitor, 1);
  ASSERT_TRUE(failure);
  EXPECT_EQ(failure->value.check, PlausibilityCheck::InvertedShare) << failure->message;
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
  // What is left is the wobble of steps that are not fully converged (measured 1.5e-3 of the
  // diagonal, 0.01 mm), far below the limit of 0.5.
  EXPECT_LT(monitor.peaks()[0].value, 5e-3);
}

TEST(Plausibility, ACheckAboveHalfItsLimitWarns) {
  Material m;
  m.youngsModulus = 1e4;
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
