#include "incise/engine/simulation.h"

#include <algorithm>
#include <array>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "test_slab.h"
#include <tbb/global_control.h>

#include "incise/base/error.h"

using namespace incise::engine;
using incise::engine::testing::slab;

namespace {

/// A vertical blade at x = x0 (heel at z0, tip at z1) moving along y from ya to yb.
InstrumentMotion blade(double x0, double ya, double yb, double z0, double z1) {
  InstrumentMotion m;
  for (int k = 0; k <= 2; ++k) {
    const double y = ya + (yb - ya) * k / 2.0;
    m.poses.push_back({{x0, y, z0}, {x0, y, z1}});
  }
  return m;
}

SimulationOptions physics() {
  SimulationOptions o;
  SolverOptions so;
  so.clusters.radius = 1.8;
  o.physics = so;
  return o;
}

std::string problems(const MapValidation& v) {
  std::string all;
  for (const auto& p : v.problems) all += p + "\n";
  return all;
}

double bodyMass(const BodyDef& b) {
  double m = 0;
  for (double x : b.masses) m += x;
  return m;
}

/// Pins the particles of the bottom face (z = 0), lifted by 0.1 mm/s along z.
PinGroup bottomFace(const BodyDef& body) {
  PinGroup g;
  for (std::uint32_t p = 0; p < body.particleCount(); ++p)
    if (body.restPositions[p].z() < 0.5) g.particles.push_back(p);
  g.offset = [](double t) { return Eigen::Vector3d(0, 0, 0.1 * t); };
  return g;
}

/// Runs the blade across an 8 x 6 x 4 slab at x = 4.3, from above it to below it.
std::uint64_t cutThrough(Simulation& sim, int steps) {
  double t = 0;
  for (int s = 0; s < steps; ++s) {
    t += 1.0 / 60.0;
    const double ya = -1.0 + 8.0 * s / steps, yb = -1.0 + 8.0 * (s + 1) / steps;
    const StepResult r = sim.step(t, {blade(4.3, ya, yb, -1.0, 5.0)});
    EXPECT_TRUE(r.unstable.empty()) << r.unstable;
  }
  return sim.solver() ? sim.solver()->stateHash() : 0;
}

/// The checks that hold after a cut (the two sides of a cut wall share positions in rest
/// space, so duplicate boundary vertices are expected there).
bool healthyAfterCut(const MapValidation& v) {
  return v.cgalValid && v.closed && v.orbitCountsMatch && v.positiveVolumes && v.bodyMatches && v.outward &&
         v.massRelativeError < 1e-9;
}

/// An oblique incision into a 14 x 10 x 6 slab whose base was first moved rigidly by
/// x -> a x + b (every particle of the bottom face pinned on its own path, no gravity; one
/// second to settle), by a blade whose path is moved the same way. The blade leans across
/// its path and reaches 3.7 mm deep, off the lattice. Returns the swept surface (rest mm).
std::vector<SweptTriangle> cutMovedSlab(const Eigen::Matrix3d& a, const Eigen::Vector3d& b, bool follow,
                                        double* outShift = nullptr) {
  SimulationOptions o = physics();
  o.physics->gravity = Eigen::Vector3d::Zero();
  o.physics->iterations = 6;
  o.cutWhereTissueIs = follow;
  Simulation sim(slab(14, 10, 6), o);
  std::vector<PinGroup> pins;
  const BodyDef& body = sim.map().body();
  for (std::uint32_t p = 0; p < body.particleCount(); ++p)
    if (body.restPositions[p].z() < 0.5) {
      const Eigen::Vector3d shift = (a - Eigen::Matrix3d::Identity()) * body.restPositions[p] + b;
      PinGroup g;
      g.particles = {p};
      g.offset = [shift](double) { return shift; };
      pins.push_back(std::move(g));
    }
  sim.setPins(std::move(pins));
  double t = 0;
  for (int s = 0; s < 60; ++s) sim.step(t += 1.0 / 60.0, std::vector<InstrumentMotion>{});
  const Eigen::Vector3d heel(2.6, 1.0, 9.0), tip(3.4, 1.4, 2.3), along(9.0, 6.0, 0.0);
  double shift = 0;
  const int steps = 12;
  for (int s = 0; s < steps; ++s) {
    InstrumentMotion m;
    for (int k = 0; k <= 1; ++k) {
      const Eigen::Vector3d d = along * (double(s + k) / steps);
      m.poses.push_back({a * (heel + d) + b, a * (tip + d) + b});
    }
    const StepResult r = sim.step(t += 1.0 / 60.0, {m});
    EXPECT_TRUE(r.unstable.empty()) << r.unstable;
    shift = std::max(shift, r.restShiftMm);
  }
  if (outShift) *outShift = shift;
  return sim.cutter().sweptSurface();
}

double largestDistance(const std::vector<SweptTriangle>& u, const std::vector<SweptTriangle>& v) {
  EXPECT_EQ(u.size(), v.size());
  double worst = 0;
  for (std::size_t k = 0; k < std::min(u.size(), v.size()); ++k)
    for (int i = 0; i < 3; ++i) worst = std::max(worst, (u[k][i] - v[k][i]).norm());
  return worst;
}

} // namespace

TEST(Simulation, TheBladeCutsTheTissueWhereItIsNow) {
  // The same incision, on a slab at rest and on one whose base was moved 5 mm down (and, in
  // the second case, also turned by 5 degrees), the blade following the moved slab: mapped
  // back through the tissue's displacement, the cut lands at the same rest place within
  // 0.1 mm. Without the mapping it lands 5 mm off.
  const Eigen::Matrix3d still = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d down(0, 0, -5);
  const std::vector<SweptTriangle> atRest = cutMovedSlab(still, Eigen::Vector3d::Zero(), true);
  double shift = 0;
  const double moved = largestDistance(cutMovedSlab(still, down, true, &shift), atRest);
  const Eigen::Matrix3d turn = Eigen::AngleAxisd(5.0 * M_PI / 180.0, Eigen::Vector3d(0.3, 1, 0).normalized()).matrix();
  const double turned = largestDistance(cutMovedSlab(turn, down, true), atRest);
  const double ghost = (cutMovedSlab(still, down, false).front()[0] - atRest.front()[0]).norm();
  std::cout << "[cut where the tissue is] rest-space cut off by " << moved << " mm (moved 5 mm), " << turned
            << " mm (moved and turned), " << ghost << " mm without following; largest blade shift " << shift
            << " mm\n";
  EXPECT_LT(moved, 0.1);
  EXPECT_LT(turned, 0.1);
  EXPECT_GT(ghost, 4.0);
  EXPECT_NEAR(shift, 5.0, 0.1);
}

TEST(Simulation, StepsWithCutsKeepTheMapValidAndTheMass) {
  Simulation sim(slab(8, 6, 4), physics());
  const double mass0 = sim.map().totalMass();
  const std::size_t particles0 = sim.map().particleCount();
  double t = 0;
  std::size_t topologySteps = 0;
  for (int s = 0; s < 10; ++s) {
    t += 1.0 / 60.0;
    const StepResult r = sim.step(t, {blade(4.3, -1.0 + s, s + 0.0, 1.5, 5.0)});
    ASSERT_TRUE(r.unstable.empty()) << r.unstable;
    if (r.cut.topology.changed()) {
      ++topologySteps;
      EXPECT_TRUE(r.touchedTissue);
      // The solver took the change: one state per particle of the map's body.
      EXPECT_EQ(sim.positions().size(), sim.map().body().particleCount());
      const MapValidation v = sim.map().validate();
      EXPECT_TRUE(healthyAfterCut(v)) << problems(v);
    }
  }
  EXPECT_GT(topologySteps, 3u);
  EXPECT_GT(sim.map().particleCount(), particles0);
  EXPECT_NEAR(sim.map().totalMass(), mass0, 1e-9 * mass0);
  EXPECT_NEAR(bodyMass(sim.solver()->body()), mass0, 1e-9 * mass0);
  EXPECT_EQ(&sim.solver()->body(), &sim.map().body()); // one copy of the body
  EXPECT_NEAR(sim.time(), t, 1e-12);
}

TEST(Simulation, ACutInTissueAtRestLeavesEveryParticleWhereItIs) {
  // Nothing loads the slab, so it stays at rest through the cut: the vertices the cut inserts
  // on edges (0.3 mm from the nearer lattice corner, and at each step's front) start where
  // they lie and their clusters keep them there (they used to start on the nearer end, and
  // stay on it: the sawtooth of open wounds' lips).
  SimulationOptions o = physics();
  o.physics->gravity.setZero();
  Simulation sim(slab(8, 6, 4), o);
  const std::size_t particles0 = sim.map().particleCount();
  double t = 0;
  for (int s = 0; s < 14; ++s) {
    t += 1.0 / 60.0;
    const double y = std::min(7.0, -1.0 + s);
    ASSERT_TRUE(sim.step(t, {blade(4.3, std::min(7.0, y - 1.0), y, 1.5, 5.0)}).unstable.empty());
    const BodyDef& body = sim.map().body();
    double worst = 0;
    for (std::uint32_t p = 0; p < body.particleCount(); ++p)
      worst = std::max(worst, (sim.positions()[p] - body.restPositions[p]).norm());
    EXPECT_LT(worst, 1e-6) << "step " << s;
  }
  EXPECT_GT(sim.map().particleCount(), particles0 + 20);
}

TEST(Simulation, ACutThroughPinnedParticlesKeepsThemPinnedOnTheirPath) {
  Simulation sim(slab(8, 6, 4), physics());
  sim.setPins({bottomFace(sim.map().body())});
  const std::size_t pinned0 = sim.solver()->pinnedParticles().size();
  const double mass0 = sim.map().totalMass();
  cutThrough(sim, 12);
  // The blade split pinned particles: their copies joined the group, and the solver pins them.
  const std::vector<std::uint32_t>& pinned = sim.solver()->pinnedParticles();
  EXPECT_GT(pinned.size(), pinned0);
  EXPECT_EQ(pinned.size(), sim.pins().front().particles.size());
  EXPECT_GT(sim.cutter().countPieces(), 1u);
  // One more step: every pinned particle sits on rest + offset(t).
  const double t = sim.time() + 1.0 / 60.0;
  ASSERT_TRUE(sim.step(t, std::vector<InstrumentMotion>{}).unstable.empty());
  const BodyDef& body = sim.map().body();
  for (std::uint32_t p : pinned)
    EXPECT_NEAR((sim.positions()[p] - (body.restPositions[p] + Eigen::Vector3d(0, 0, 0.1 * t))).norm(), 0.0,
                1e-9)
        << "pinned particle " << p;
  const MapValidation v = sim.map().validate();
  EXPECT_TRUE(healthyAfterCut(v)) << problems(v);
  EXPECT_NEAR(sim.map().totalMass(), mass0, 1e-9 * mass0);
}

TEST(Simulation, SameStateOnOneAndTwoThreads) {
  std::uint64_t hash[2] = {0, 0};
  for (int threads : {1, 2}) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
    Simulation sim(slab(8, 6, 4), physics());
    sim.setPins({bottomFace(sim.map().body())});
    cutThrough(sim, 12);
    double t = sim.time();
    for (int s = 0; s < 10; ++s) sim.step(t += 1.0 / 60.0, std::vector<InstrumentMotion>{});
    hash[threads - 1] = sim.solver()->stateHash();
  }
  EXPECT_EQ(hash[0], hash[1]);
}

TEST(Simulation, RigidTissueIsCutWithoutASolver) {
  SimulationOptions o; // no physics
  Simulation sim(slab(6, 4, 3), o);
  EXPECT_EQ(sim.solver(), nullptr);
  double t = 0;
  for (int s = 0; s < 8; ++s) sim.step(t += 1.0 / 60.0, {blade(3.3, -1.0 + s, s + 0.0, -1.0, 4.0)});
  EXPECT_EQ(sim.cutter().countPieces(), 2u);
  EXPECT_EQ(&sim.positions(), &sim.map().body().restPositions);
  const MapValidation v = sim.map().validate();
  EXPECT_TRUE(healthyAfterCut(v)) << problems(v);
}

TEST(Simulation, PinsOutOfRangeOrOnEveryParticleAreInputErrors) {
  Simulation sim(slab(3, 3, 3), physics());
  PinGroup bad;
  bad.particles = {std::uint32_t(sim.map().particleCount())};
  EXPECT_THROW(sim.setPins({bad}), incise::InputError);
  PinGroup all;
  for (std::uint32_t p = 0; p < sim.map().particleCount(); ++p) all.particles.push_back(p);
  EXPECT_THROW(sim.setPins({all}), incise::InputError);
}

namespace {

/// A grasp of the particles of @p sim within @p half of @p centre (world mm, at their current
/// places), held in a frame that rises by @p lift mm over the first half second and stays.
PinGroup graspAround(const Simulation& sim, const Eigen::Vector3d& centre, const Eigen::Vector3d& half, double lift) {
  PinGroup g;
  g.name = "grasp";
  for (std::uint32_t p = 0; p < sim.positions().size(); ++p) {
    const Eigen::Vector3d local = sim.positions()[p] - centre;
    if ((local.cwiseAbs() - half).maxCoeff() <= 0.0) {
      g.particles.push_back(p);
      g.anchors.push_back(local);
    }
  }
  g.frame = [centre, lift](double t) {
    ObstaclePose pose;
    pose.centre = centre + Eigen::Vector3d(0, 0, lift * std::min(1.0, 2.0 * t));
    pose.axes = Eigen::AngleAxisd(0.2 * std::min(1.0, 2.0 * t), Eigen::Vector3d::UnitX()).toRotationMatrix();
    return pose;
  };
  return g;
}

/// Where the pose of @p g at time @p t puts its particle number @p i.
Eigen::Vector3d graspTarget(const PinGroup& g, std::size_t i, double t) {
  const ObstaclePose pose = g.frame(t);
  return pose.centre + pose.axes * g.anchors[i];
}

} // namespace

TEST(Simulation, AGraspedPatchFollowsItsHolderWhoseForceCarriesTheWeight) {
  // A free 10 x 10 x 2 mm slab, grasped at the middle of its top (a 4 x 4 mm patch, the top
  // layer of particles), lifted 6 mm and tilted 0.2 rad over half a second, then held: it
  // hangs from the grasp, whose force must carry its weight.
  Simulation sim(slab(10, 10, 2), physics());
  const PinGroup g = graspAround(sim, {5, 5, 2}, {2.01, 2.01, 0.01}, 6.0);
  ASSERT_EQ(g.particles.size(), 25u);
  sim.setPins({g});
  const double dt = 1.0 / 60.0, weight = sim.map().totalMass() * 9810.0;
  Eigen::Vector3d late = Eigen::Vector3d::Zero();
  int counted = 0;
  for (int s = 1; s <= 120; ++s) {
    const StepResult r = sim.step(s * dt, std::vector<SweptTriangle>{});
    ASSERT_TRUE(r.unstable.empty()) << r.unstable;
    ASSERT_EQ(r.pinForces.size(), 1u);
    if (s > 60) {
      late += r.pinForces[0];
      ++counted;
    }
  }
  for (std::size_t i = 0; i < g.particles.size(); ++i)
    EXPECT_NEAR((sim.positions()[g.particles[i]] - graspTarget(g, i, sim.time())).norm(), 0.0, 1e-9);
  // Averaged over the last second (the hanging slab still swings a little), the grasp holds
  // the weight up and pushes nothing sideways.
  late /= counted;
  EXPECT_NEAR(late.z(), weight, 0.02 * weight);
  EXPECT_LT(late.head<2>().norm(), 0.03 * weight);
}

TEST(Simulation, ACutThroughAGraspKeepsTheSplitParticlesInTheJaws) {
  Simulation sim(slab(8, 6, 4), physics());
  PinGroup bottom = bottomFace(sim.map().body());
  bottom.offset = {};
  // The top layer around the blade's line x = 4.3, y 1 to 5.
  const PinGroup g = graspAround(sim, {4.3, 3, 4}, {1.5, 2.01, 0.01}, 1.0);
  sim.setPins({bottom, g});
  const std::size_t held0 = sim.pins()[1].particles.size();
  cutThrough(sim, 12);
  const PinGroup& held = sim.pins()[1];
  EXPECT_GT(held.particles.size(), held0); // the blade split grasped particles
  ASSERT_EQ(held.anchors.size(), held.particles.size());
  ASSERT_TRUE(sim.step(sim.time() + 1.0 / 60.0, std::vector<InstrumentMotion>{}).unstable.empty());
  for (std::size_t i = 0; i < held.particles.size(); ++i) {
    const std::uint32_t p = held.particles[i];
    if (std::find(bottom.particles.begin(), bottom.particles.end(), p) != bottom.particles.end())
      continue; // the first group that holds a particle owns it
    EXPECT_NEAR((sim.positions()[p] - graspTarget(held, i, sim.time())).norm(), 0.0, 1e-9) << "particle " << p;
  }
  // A group with a frame needs one anchor per particle.
  PinGroup bad = g;
  bad.anchors.pop_back();
  EXPECT_THROW(sim.setPins({bad}), incise::InputError);
}
