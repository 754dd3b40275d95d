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

TEST(Stability, RigidLimitModulus100MPa) {
  Material m;
  m.youngsModulus = 1e8; // the largest accepted: far stiffer than any soft tissue
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody);
  s.setPinned(face(kBar, 0));
  runChecked(s, 60, 0.0, "E 100 MPa");
  // Stiffer than a soft bar under the same settings, and the implicit step holds it.
  Material soft;
  soft.youngsModulus = 1e4;
  BodyDef tBody = makeLatticeBody(kBar, 1.0, soft);
  Solver t(tBody);
  t.setPinned(face(kBar, 0));
  for (int i = 0; i < 60; ++i) t.step();
  const auto tip = latticeParticleId(kBar, 6, 0, 0);
  EXPECT_LT(s.body().restPositions[tip].z() - s.positions()[tip].z(),
            t.body().restPositions[tip].z() - t.positions()[tip].z());
  EXPECT_EQ(s.counters().speedLimitHits, 0u);
}

TEST(Stability, VerySoftModulus10Pa) {
  Material m;
  m.youngsModulus = 10.0;
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody);
  s.setPinned(face(kBar, 0));
  runChecked(s, 60, 0.0, "E 10 Pa");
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
  m.youngsModulus = 1e6;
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
  // The cut releases the elastic energy the sag stored; the motion may take up to that.
  const double stored = s.counters().elasticEnergy;
  TopologyChange change;
  sBody = cutBodyAlongPlane(s.body(), {2.0, 0, 0}, {1, 0, 0}, &change);
  s.applyTopologyChange(change);
  EXPECT_EQ(s.lastTopologyStats().clustersTouched, before);
  EXPECT_EQ(s.lastTopologyStats().clustersSplit, before);
  runChecked(s, 60, stored, "every cluster cut");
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
  m.youngsModulus = 1e4;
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
      m.youngsModulus = 10.0;
      s.setMaterial(0, m);
    } else if (i == 60) {
      m.youngsModulus = 1e8;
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

// A 16 x 16 x 10 mm block of 1 mm cells, E = 10 kPa, its bottom face pinned, under gravity
// for 2 s at dt 1/60. Returns the sag of the top face's centre (mm); the inverted fits are
// written out.
double pinnedBlockSag(int iterations, int substeps, double radius, double poisson, std::size_t* outInverted) {
  const std::array<int, 3> cells{16, 16, 10};
  Material m;
  m.youngsModulus = 1e4;
  m.poissonRatio = poisson;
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
  for (int i = 0; i < 120; ++i) s.step();
  *outInverted = s.counters().invertedClusters;
  const std::uint32_t top = latticeParticleId(cells, 8, 8, 10);
  return body.restPositions[top].z() - s.positions()[top].z();
}

// A block resting on a pinned bottom sags like a column under its own weight: with Poisson
// ratio 0 (no lateral coupling to the pinned face) the top sinks rho g H^2 / (2 E), 0.054 mm
// for H = 10 mm, E = 10 kPa, rho = 1100 kg/m^3.
TEST(Stability, PinnedBlockSagsAsAColumnUnderItsOwnWeight) {
  std::size_t inverted = 0;
  const double sag = pinnedBlockSag(3, 1, 2.0, 0.0, &inverted);
  const double expected = 1.1e-3 * 9810.0 * 100.0 / (2.0 * 1e4);
  std::cout << "[pinned block, E 10 kPa] top sag " << sag << " mm, column " << expected << " mm, inverted fits "
            << inverted << "\n";
  EXPECT_NEAR(sag, expected, 0.02 * expected); // measured 0.3 % over at 2 mm clusters
  EXPECT_EQ(inverted, 0u);
}

// The equilibrium is the energy's, not the discretisation's: substeps and iterations change
// how fast it is reached, not where.
TEST(Stability, EquilibriumDoesNotDependOnSubstepsOrIterations) {
  std::size_t inv = 0;
  const double base = pinnedBlockSag(3, 1, 4.0, 0.45, &inv);
  const double more = pinnedBlockSag(6, 4, 4.0, 0.45, &inv);
  std::cout << "[pinned block, nu 0.45] sag 3 iterations x 1 substep " << base << " mm, 6 x 4 " << more << " mm\n";
  EXPECT_NEAR(base, more, 0.03 * more);
  EXPECT_GT(base, 0.0);
}

} // namespace
} // namespace incise::engine
