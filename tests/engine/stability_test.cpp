// Stability matrix: extreme stiffness, time steps, densities, rest shapes, degenerate
// clusters, cuts and plasticity. Every case asserts finite state, kinetic energy bounded by
// what gravity (and the initial deformation) put in, and reports its counters.
#include <cmath>
#include <iostream>

#include <gtest/gtest.h>

#include "incise/engine/lattice_body.h"
#include "incise/engine/solver.h"

namespace incise::engine {
namespace {

std::vector<std::uint32_t> face(const std::array<int, 3>& cells, int i) {
  std::vector<std::uint32_t> ids;
  for (int k = 0; k <= cells[2]; ++k)
    for (int j = 0; j <= cells[1]; ++j) ids.push_back(latticeParticleId(cells, i, j, k));
  return ids;
}

std::vector<std::uint32_t> concat(std::vector<std::uint32_t> a, const std::vector<std::uint32_t>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Runs `steps` steps and checks after each: all positions finite, and kinetic energy below
// the gravitational energy released (m g drop, summed) plus `extraEnergy` (energy stored in
// an initial deformation), with 5% slack. `between(step)` may change the solver mid-run.
void runChecked(Solver& s, int steps, const double& extraEnergy, const char* name,
                const std::function<void(int)>& between = {}) {
  const std::vector<Eigen::Vector3d> x0 = s.positions();
  const double ke0 = s.counters().kineticEnergy;
  const double g = s.options().gravity.norm();
  const Eigen::Vector3d down = g > 0 ? Eigen::Vector3d(s.options().gravity / g) : Eigen::Vector3d::Zero();
  for (int i = 0; i < steps; ++i) {
    if (between) between(i);
    s.step();
    double released = 0.0;
    const auto& x = s.positions();
    for (std::size_t p = 0; p < x.size(); ++p) {
      ASSERT_TRUE(x[p].allFinite()) << name << ": particle " << p << " at step " << i;
      const Eigen::Vector3d start = p < x0.size() ? x0[p] : x0[s.body().particleCount() - 1];
      released += s.body().masses[p] * g * (x[p] - start).dot(down);
    }
    const double bound = 1.05 * (std::max(0.0, released) + extraEnergy + ke0) + 1e-9;
    ASSERT_LE(s.counters().kineticEnergy, bound) << name << " at step " << i;
  }
  const auto& c = s.counters();
  std::cout << "[" << name << "] nan " << c.nanCount << ", inverted " << c.invertedClusters
            << ", degenerate " << c.degenerateClusters << ", clamps " << c.pseudoInverseClamps
            << ", speed hits " << c.speedLimitHits << ", max speed " << c.maxSpeed
            << " mm/s, KE " << c.kineticEnergy << ", drift " << c.energyDrift << ", reruns "
            << c.stepsRerun << "\n";
}

// Energy a deformed state may release: every particle moving at most the extent of the rest
// and current shapes in one substep (a goal projection moves a particle at most to its goal,
// which lies within the rest shape's size of the cluster centre).
double deformationBound(const Solver& s) {
  auto diagonal = [](const std::vector<Eigen::Vector3d>& pts) {
    Eigen::Vector3d lo = pts[0], hi = lo;
    for (const auto& r : pts) {
      lo = lo.cwiseMin(r);
      hi = hi.cwiseMax(r);
    }
    return (hi - lo).norm();
  };
  const double extent = diagonal(s.body().restPositions) + diagonal(s.positions());
  const double h = s.options().dt / s.options().substeps;
  double m = 0.0;
  for (double mi : s.body().masses) m += mi;
  return 0.5 * m * std::pow(extent / h, 2);
}

const std::array<int, 3> kBar{6, 2, 2};

TEST(Stability, RigidLimitStiffnessOne) {
  Material m;
  m.stiffness = 1.0;
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody);
  s.setPinned(face(kBar, 0));
  runChecked(s, 60, 0.0, "stiffness 1");
  // As rigid as the iterations allow: stiffer than a softer bar under the same settings.
  Material soft;
  soft.stiffness = 0.2;
  BodyDef tBody = makeLatticeBody(kBar, 1.0, soft);
  Solver t(tBody);
  t.setPinned(face(kBar, 0));
  for (int i = 0; i < 60; ++i) t.step();
  const auto tip = latticeParticleId(kBar, 6, 0, 0);
  EXPECT_LT(s.body().restPositions[tip].z() - s.positions()[tip].z(),
            t.body().restPositions[tip].z() - t.positions()[tip].z());
}

TEST(Stability, VerySoftStiffness1e4) {
  Material m;
  m.stiffness = 1e-4;
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody);
  s.setPinned(face(kBar, 0));
  runChecked(s, 60, 0.0, "stiffness 1e-4");
}

TEST(Stability, TinyTimeStep1e5) {
  SolverOptions o;
  o.dt = 1e-5;
  BodyDef sBody = makeLatticeBody(kBar, 1.0);
  Solver s(sBody, o);
  s.setPinned(face(kBar, 0));
  runChecked(s, 300, 0.0, "dt 1e-5");
}

TEST(Stability, LargeTimeStepOneThirtieth) {
  SolverOptions o;
  o.dt = 1.0 / 30.0;
  Material m;
  m.stiffness = 0.9;
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody, o);
  s.setPinned(face(kBar, 0));
  runChecked(s, 60, 0.0, "dt 1/30");
}

TEST(Stability, DensityRatioOneMillionBetweenNeighbours) {
  Material light, heavy;
  light.density = 1e-6;
  heavy.density = 1.0;
  const BodyDef body = makeLatticeBody(kBar, 1.0, {light, heavy},
                                       [](int i, int, int) { return std::uint8_t(i % 2); });
  Solver s(body);
  s.setPinned(face(kBar, 0));
  runChecked(s, 60, 0.0, "density ratio 1e6");
}

TEST(Stability, RestShapeCompressedToNearZeroVolume) {
  const BodyDef body = makeLatticeBody({4, 4, 4}, 1.0);
  SolverOptions o;
  o.gravity.setZero();
  Solver s(body, o);
  std::vector<Eigen::Vector3d> x = body.restPositions;
  for (auto& p : x) p.z() = 2.0 + 1e-7 * (p.z() - 2.0);
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  runChecked(s, 90, deformationBound(s), "compressed to near zero volume");
  // It recovers its height.
  const double h = s.positions()[latticeParticleId({4, 4, 4}, 0, 0, 4)].z() -
                   s.positions()[latticeParticleId({4, 4, 4}, 0, 0, 0)].z();
  EXPECT_GT(std::abs(h), 2.0);
}

TEST(Stability, MirroredInvertedRestShape) {
  const BodyDef body = makeLatticeBody({4, 3, 3}, 1.0);
  SolverOptions o;
  o.gravity.setZero();
  Solver s(body, o);
  std::vector<Eigen::Vector3d> x = body.restPositions;
  for (auto& p : x) p.x() = 4.0 - p.x();
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  runChecked(s, 90, deformationBound(s), "mirrored rest shape");
  EXPECT_GT(s.counters().invertedClusters, 0u);
}

TEST(Stability, CoplanarCollinearAndSingleParticleClusters) {
  BodyDef body = makeLatticeBody({3, 2, 2}, 1.0);
  const std::size_t base = body.particleCount();
  auto addParticle = [&](Eigen::Vector3d r) {
    body.restPositions.push_back(r);
    body.masses.push_back(1e-3);
    return static_cast<std::uint32_t>(body.restPositions.size() - 1);
  };
  auto addCell = [&](std::vector<std::uint32_t> ps) {
    for (auto p : ps) body.cellParticles.push_back(p);
    body.cellOffsets.push_back(static_cast<std::uint32_t>(body.cellParticles.size()));
    body.cellVolumes.push_back(0.0);
    body.cellTissue.push_back(0);
  };
  // A flat quad hanging off the body's end face, sharing two particles.
  const auto a = addParticle({4, 0, 0}), b = addParticle({4, 1, 0});
  addCell({latticeParticleId({3, 2, 2}, 3, 0, 0), latticeParticleId({3, 2, 2}, 3, 1, 0), a, b});
  // A collinear chain of three, attached at one particle.
  const auto c = addParticle({-1, 0, 0}), d = addParticle({-2, 0, 0});
  addCell({latticeParticleId({3, 2, 2}, 0, 0, 0), c, d});
  // A lone single-particle cell and a lone flat cell elsewhere.
  addCell({addParticle({10, 10, 10})});
  addCell({addParticle({20, 0, 0}), addParticle({21, 0, 0}), addParticle({20, 1, 0}), addParticle({21, 1, 0})});
  body.edges.push_back({a, b});
  (void)base;
  SolverOptions o;
  o.clusters.radius = 1.0;
  Solver s(body, o);
  s.setPinned(face({3, 2, 2}, 0));
  EXPECT_GE(s.counters().degenerateClusters, 4u);
  EXPECT_FALSE(s.warnings().empty());
  runChecked(s, 60, 0.0, "degenerate clusters");
}

TEST(Stability, EveryClusterCutInTwoAtOnce) {
  const std::array<int, 3> cells{4, 3, 3};
  SolverOptions o;
  o.clusters.radius = 2.5;
  BodyDef sBody = makeLatticeBody(cells, 1.0);
  Solver s(sBody, o);
  s.setPinned(concat(face(cells, 0), face(cells, 4)));
  runChecked(s, 10, 0.0, "before the cut");
  const std::size_t before = s.clusterCount();
  TopologyChange change;
  sBody = cutBodyAlongPlane(s.body(), {2.0, 0, 0}, {1, 0, 0}, &change);
  s.applyTopologyChange(change);
  EXPECT_EQ(s.lastTopologyStats().clustersTouched, before);
  EXPECT_EQ(s.lastTopologyStats().clustersSplit, before);
  runChecked(s, 60, 0.0, "every cluster cut");
}

TEST(Stability, CutThroughTheWholeBodyUnderGravity) {
  // 2 mm cells, 4 substeps: gravity moves a particle 0.17 mm per substep, well below a cell.
  const std::array<int, 3> cells{8, 2, 2};
  BodyDef body = makeLatticeBody(cells, 2.0);
  SolverOptions o;
  o.substeps = 4;
  Solver s(body, o);
  s.setPinned(concat(face(cells, 0), face(cells, 8)));
  runChecked(s, 20, 0.0, "bar before the cut");
  TopologyChange change;
  body = cutBodyAlongPlane(s.body(), {8.0, 0, 0}, {1, 0, 0}, &change);
  s.applyTopologyChange(change);
  EXPECT_EQ(s.lastTopologyStats().looseParticles, 0u);
  runChecked(s, 90, 0.0, "bar cut through");
  // The two halves came apart (each droops from its own end, so the faces part)...
  double gap = 0.0;
  for (std::size_t k = 0; k < change.newParticleSources.size(); ++k)
    gap = std::max(gap, (s.positions()[body.particleCount() + k] -
                         s.positions()[change.newParticleSources[k]]).norm());
  EXPECT_GT(gap, 0.3);
  // ... and each stays in one piece: edges keep their length within 50%.
  for (const auto& e : s.body().edges) {
    const double rest = (s.body().restPositions[e[0]] - s.body().restPositions[e[1]]).norm();
    const double now = (s.positions()[e[0]] - s.positions()[e[1]]).norm();
    EXPECT_NEAR(now, rest, 0.5 * rest);
  }
}

TEST(Stability, PerfectlyPlasticYieldZeroCreepOne) {
  Material m;
  m.yield = 0.0;
  m.creep = 60.0; // 1/s: all the strain flows in one step of 1/60 s
  m.stiffness = 0.3;
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody);
  s.setPinned(face(kBar, 0));
  runChecked(s, 90, 0.0, "perfectly plastic");
  EXPECT_TRUE(s.counters().plasticStageRan);
}

TEST(Stability, StiffnessChangeMidRun) {
  BodyDef sBody = makeLatticeBody(kBar, 1.0);
  Solver s(sBody);
  s.setPinned(face(kBar, 0));
  // Stiffening a sagged body is work done on it: the deformation it holds becomes stored
  // energy, so the bound allows the deformation energy on top of gravity's.
  double extra = 0.0;
  runChecked(s, 150, extra, "stiffness change", [&](int i) {
    Material m;
    if (i == 30) {
      m.stiffness = 1e-3;
      s.setMaterial(0, m);
    } else if (i == 60) {
      m.stiffness = 1.0;
      s.setMaterial(0, m);
      extra = deformationBound(s);
    }
  });
  // Once stiff again, the snap-back is damped out.
  EXPECT_LT(s.counters().kineticEnergy, 0.01 * extra);
}

} // namespace
} // namespace incise::engine

namespace incise::engine {
namespace {

// A 30 x 30 x 10 mm block of 1 mm cells, stiffness 0.7, its bottom face pinned, under
// gravity for 2 s at dt 1/60. Returns the largest displacement (mm); the inverted fits and
// the fits done are written out.
double pinnedBlockSag(int iterations, int substeps, double radius, std::size_t* outInverted,
                      std::size_t* outFits) {
  const std::array<int, 3> cells{30, 30, 10};
  Material m;
  m.stiffness = 0.7;
  m.density = 1.1e-3;
  const BodyDef body = makeLatticeBody(cells, 1.0, m);
  SolverOptions o;
  o.iterations = iterations;
  o.substeps = substeps;
  o.clusters.radius = radius;
  Solver s(body, o);
  std::vector<std::uint32_t> bottom;
  for (int j = 0; j <= cells[1]; ++j)
    for (int i = 0; i <= cells[0]; ++i) bottom.push_back(latticeParticleId(cells, i, j, 0));
  s.setPinned(bottom);
  const int steps = 120;
  for (int i = 0; i < steps; ++i) s.step();
  double maxDisplacement = 0.0;
  for (std::size_t p = 0; p < body.particleCount(); ++p)
    maxDisplacement = std::max(maxDisplacement, (s.positions()[p] - body.restPositions[p]).norm());
  *outInverted = s.counters().invertedClusters;
  *outFits = s.clusterCount() * static_cast<std::size_t>(iterations * substeps * steps);
  return maxDisplacement;
}

// The settings of the default scenario (assets/scenarios/default.yaml). A stiff block resting
// on a pinned bottom barely moves: an elastic block of height H = 10 mm and Young's modulus E
// sags rho g H^2 / (2 E) under its own weight, 0.05 mm for E = 10 kPa (soft tissue is
// 10..100 kPa). Shape matching is softer than that, but at stiffness 0.7 its sag must stay a
// small part of a cell: 0.5 mm. The old default (4 iterations, 1 substep, 4 mm clusters) sank
// 26 mm here with a third of its fits inverted.
TEST(Stability, PinnedBlockUnderGravityHoldsItsShape) {
  std::size_t inverted = 0, fits = 0;
  const double sag = pinnedBlockSag(1, 8, 12.0, &inverted, &fits);
  std::cout << "[pinned block, 8 substeps x 1 iteration, 12 mm clusters] max displacement "
            << sag << " mm, inverted fits " << inverted << " of " << fits << "\n";
  EXPECT_LT(sag, 0.5);
  // Nothing here is compressed past a cell, so no fit may come out inverted.
  EXPECT_EQ(inverted, 0u);
}

// Why substeps beat iterations: a pass moves a particle towards goals that follow the pins
// only a fraction of the way, so a smooth sag needs many passes to undo, while gravity's
// pull per substep, g h^2, falls with the square of the substep length. At the same cost
// (4 passes per step), 4 substeps of 1 iteration sag far less than 1 substep of 4.
TEST(Stability, SubstepsHoldAPinnedBlockBetterThanIterationsAtTheSameCost) {
  std::size_t inv4 = 0, fits4 = 0, invSub = 0, fitsSub = 0;
  const double iterated = pinnedBlockSag(4, 1, 4.0, &inv4, &fits4);
  const double substepped = pinnedBlockSag(1, 4, 4.0, &invSub, &fitsSub);
  std::cout << "[pinned block, 4 mm clusters] 4 iterations: " << iterated << " mm (" << inv4
            << " inverted of " << fits4 << "); 4 substeps: " << substepped << " mm (" << invSub
            << " inverted of " << fitsSub << ")\n";
  EXPECT_LT(substepped, 0.5 * iterated);
  EXPECT_LE(invSub, inv4);
}

} // namespace
} // namespace incise::engine
