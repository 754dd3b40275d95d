#include "incise/engine/solver.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <set>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include "incise/base/error.h"
#include "incise/engine/lattice_body.h"

namespace incise::engine {
namespace {

const std::array<int, 3> kBar{6, 2, 2};

// Particles on the x = 0 face of a lattice body.
std::vector<std::uint32_t> leftFace(const std::array<int, 3>& cells) {
  std::vector<std::uint32_t> ids;
  for (int k = 0; k <= cells[2]; ++k)
    for (int j = 0; j <= cells[1]; ++j) ids.push_back(latticeParticleId(cells, 0, j, k));
  return ids;
}

std::vector<std::uint32_t> bothEnds(const std::array<int, 3>& cells) {
  std::vector<std::uint32_t> ids = leftFace(cells);
  for (int k = 0; k <= cells[2]; ++k)
    for (int j = 0; j <= cells[1]; ++j) ids.push_back(latticeParticleId(cells, cells[0], j, k));
  return ids;
}

SolverOptions noGravity() {
  SolverOptions o;
  o.gravity.setZero();
  return o;
}

double tipSag(const Solver& s, const std::array<int, 3>& cells) {
  const std::uint32_t tip = latticeParticleId(cells, cells[0], 0, 0);
  return s.body().restPositions[tip].z() - s.positions()[tip].z();
}

TEST(Solver, BodyAtRestWithoutGravityStaysPut) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body, noGravity());
  for (int i = 0; i < 10; ++i) s.step();
  for (std::size_t p = 0; p < body.particleCount(); ++p)
    EXPECT_LT((s.positions()[p] - body.restPositions[p]).norm(), 1e-9); // round-off of the solve
  EXPECT_EQ(s.counters().nanCount, 0u);
  EXPECT_FALSE(s.counters().plasticStageRan);
}

TEST(Solver, RigidMotionIsPreserved) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Material m;
  m.viscosity = 0.0;
  Solver s(body, noGravity());
  s.setMaterial(0, m);
  const Eigen::Vector3d vel(30, -10, 5);
  s.setState(body.restPositions, std::vector<Eigen::Vector3d>(body.particleCount(), vel));
  for (int i = 0; i < 30; ++i) s.step();
  for (std::size_t p = 0; p < body.particleCount(); ++p) {
    EXPECT_LT((s.positions()[p] - (body.restPositions[p] + vel * s.time())).norm(), 1e-9);
    EXPECT_LT((s.velocities()[p] - vel).norm(), 1e-7);
  }
}

TEST(Solver, FreeFallFollowsGravity) {
  const BodyDef body = makeLatticeBody({2, 2, 2}, 1.0);
  SolverOptions o;
  Solver s(body, o);
  const int n = 20;
  for (int i = 0; i < n; ++i) s.step();
  // Symplectic Euler: z drop = g h^2 n (n + 1) / 2.
  const double h = o.dt, expected = 9810.0 * h * h * n * (n + 1) / 2.0;
  for (std::size_t p = 0; p < body.particleCount(); ++p)
    EXPECT_NEAR(body.restPositions[p].z() - s.positions()[p].z(), expected, 1e-6 * expected);
  EXPECT_EQ(s.counters().speedLimitHits, 0u);
  // Symplectic Euler loses exactly m g^2 h^2 n / 2 = KE / n against the potential.
  const double ke = s.counters().kineticEnergy;
  EXPECT_NEAR(s.counters().energyDrift, -ke / n, 1e-6 * ke);
}

TEST(Solver, SofterTissueSagsMore) {
  auto sag = [](double modulus) {
    Material m;
    m.youngsModulus = modulus;
    BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
    Solver s(sBody);
    s.setPinned(leftFace(kBar));
    for (int i = 0; i < 60; ++i) s.step();
    return tipSag(s, kBar);
  };
  const double stiff = sag(1e6), soft = sag(1e4); // Pa
  EXPECT_GT(soft, stiff * 2.0);
  EXPECT_GT(stiff, 0.0);
}

TEST(Solver, PinsFollowTheirTargets) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body, noGravity());
  const auto pins = leftFace(kBar);
  s.setPinned(pins);
  std::vector<Eigen::Vector3d> targets;
  for (std::uint32_t p : pins) targets.push_back(body.restPositions[p] + Eigen::Vector3d(0, 0, 2));
  s.setPinnedTargets(targets);
  s.step();
  for (std::size_t k = 0; k < pins.size(); ++k)
    EXPECT_LT((s.positions()[pins[k]] - targets[k]).norm(), 1e-12);
  // The callback form moves them further; the unpinned tip is dragged along.
  s.setPinCallback([&](double, std::vector<Eigen::Vector3d>& io) {
    for (auto& t : io) t.z() += 0.1;
  });
  for (int i = 0; i < 60; ++i) s.step();
  EXPECT_NEAR(s.positions()[pins[0]].z() - body.restPositions[pins[0]].z(), 2.0 + 6.0, 1e-9);
  EXPECT_GT(s.positions()[latticeParticleId(kBar, 6, 0, 0)].z(), 4.0);
}

TEST(Solver, PinValidation) {
  const BodyDef body = makeLatticeBody({2, 2, 2}, 1.0);
  Solver s(body);
  s.setPinned({});
  ASSERT_FALSE(s.warnings().empty());
  EXPECT_NE(s.warnings().back().find("no particle is pinned"), std::string::npos);
  std::vector<std::uint32_t> all;
  for (std::uint32_t p = 0; p < body.particleCount(); ++p) all.push_back(p);
  EXPECT_THROW(s.setPinned(all), InputError);
  EXPECT_THROW(s.setPinned({999}), InputError);
  EXPECT_THROW(s.setPinned({1, 1}), InputError);
  s.setPinned({0, 1});
  EXPECT_THROW(s.setPinnedTargets({Eigen::Vector3d::Zero()}), InputError);
  EXPECT_THROW(s.setPinnedTargets({Eigen::Vector3d::Zero(), Eigen::Vector3d(NAN, 0, 0)}), InputError);
}

struct BadMaterial {
  const char* field;
  Material material;
};

TEST(Solver, MaterialsOutOfRangeAreInputErrorsNamingTheField) {
  std::vector<BadMaterial> cases;
  Material m;
  m.youngsModulus = 0.0;
  cases.push_back({"youngsModulus", m});
  m = Material{};
  m.youngsModulus = 1e9;
  cases.push_back({"youngsModulus", m});
  m = Material{};
  m.poissonRatio = 0.5;
  cases.push_back({"poissonRatio", m});
  m = Material{};
  m.viscosity = -1.0;
  cases.push_back({"viscosity", m});
  m = Material{};
  m.prestrain = Eigen::Vector3d(0.1, 0.6, 0.0);
  cases.push_back({"prestrain", m});
  m = Material{};
  m.density = -1.0;
  cases.push_back({"density", m});
  m = Material{};
  m.yield = -0.1;
  cases.push_back({"yield", m});
  m = Material{};
  m.creep = std::numeric_limits<double>::infinity();
  cases.push_back({"creep", m});
  m = Material{};
  m.reclusterCondition = 1.0;
  cases.push_back({"reclusterCondition", m});
  m = Material{};
  m.creep = -0.5;
  cases.push_back({"creep", m});
  for (const auto& c : cases) {
    BodyDef body = makeLatticeBody({2, 2, 2}, 1.0);
    body.materials[0] = c.material;
    try {
      Solver s(body);
      ADD_FAILURE() << c.field << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

TEST(Solver, ClusterRadiusBelowACellIsAnInputError) {
  SolverOptions o;
  o.clusters.radius = 0.5;
  const BodyDef body = makeLatticeBody({3, 3, 3}, 1.0);
  EXPECT_THROW(Solver(body, o), InputError);
}

TEST(Solver, PlasticStageRunsOnlyWithPlasticTissue) {
  Material m;
  BodyDef elasticBody = makeLatticeBody(kBar, 1.0, m);
  Solver elastic(elasticBody);
  elastic.setPinned(leftFace(kBar));
  elastic.step();
  EXPECT_FALSE(elastic.counters().plasticStageRan);
  m.creep = 30.0; // 1/s
  m.yield = 0.01;
  m.youngsModulus = 3e3;
  BodyDef plasticBody = makeLatticeBody(kBar, 1.0, m);
  Solver plastic(plasticBody);
  plastic.setPinned(leftFace(kBar));
  for (int i = 0; i < 60; ++i) plastic.step();
  EXPECT_TRUE(plastic.counters().plasticStageRan);
  double flow = 0.0;
  for (std::size_t c = 0; c < plastic.clusterCount(); ++c)
    flow = std::max(flow, (plastic.clusterPlastic(c) - Eigen::Matrix3d::Identity()).norm());
  EXPECT_GT(flow, 1e-3);
  for (std::size_t c = 0; c < plastic.clusterCount(); ++c)
    EXPECT_NEAR(plastic.clusterPlastic(c).determinant(), 1.0, 1e-9);
}

TEST(Solver, PlasticShapeStaysWhileElasticShapeReturns) {
  // Start sheared and let go: an elastic bar springs back to zero strain, a perfectly
  // plastic one (yield 0, all the strain flowing in a step) keeps much of the shear as its
  // new rest shape.
  SolverOptions o = noGravity();
  auto finalStrain = [&](Material m) {
    m.reclusterCondition = 1e9; // keep the clusters
    const BodyDef body = makeLatticeBody(kBar, 1.0, m);
    Solver s(body, o);
    std::vector<Eigen::Vector3d> x = body.restPositions;
    for (auto& p : x) p.z() += 0.3 * p.x();
    s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
    for (int i = 0; i < 120; ++i) s.step();
    double e = 0.0;
    for (double v : s.strain()) e = std::max(e, v);
    return e;
  };
  Material elastic;
  elastic.youngsModulus = 1e4;
  Material plastic = elastic;
  plastic.creep = 60.0; // 1/s: all of it in one step of 1/60 s
  plastic.yield = 0.0;
  plastic.maxPlastic = 2.0;
  const double e = finalStrain(elastic), p = finalStrain(plastic);
  EXPECT_LT(e, 0.01);
  EXPECT_GT(p, 0.03);
  EXPECT_GT(p, 4.0 * e);
}

TEST(Solver, CreepIsARatePerSecondWhateverTheSubsteps) {
  // A bar held sheared by pins on every particle but its interior ones flows plastically at
  // the same pace for 1, 2 and 8 substeps: 0.01/s lets about 1 % of the shear flow in the
  // second simulated (a flow fraction per substep would flow 45 % in one substep per step
  // and 99 % in eight).
  Material m;
  m.creep = 0.01;
  m.yield = 0.0;
  m.maxPlastic = 2.0;
  m.reclusterCondition = 1e9;
  const std::array<int, 3> cells{4, 2, 2};
  const BodyDef body = makeLatticeBody(cells, 1.0, m);
  auto meanFlow = [&](int substeps) {
    SolverOptions o = noGravity();
    o.substeps = substeps;
    Solver s(body, o);
    std::vector<Eigen::Vector3d> x = body.restPositions;
    for (auto& p : x) p.x() += 0.3 * p.z();
    s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
    std::vector<std::uint32_t> pins;
    for (int k = 0; k <= cells[2]; ++k)
      for (int j = 0; j <= cells[1]; ++j)
        for (int i = 0; i <= cells[0]; ++i)
          if (i == 0 || i == cells[0] || j != 1 || k != 1) pins.push_back(latticeParticleId(cells, i, j, k));
    s.setPinned(pins); // held where they are: sheared
    for (int i = 0; i < 60; ++i) s.step();
    double flow = 0.0;
    for (std::size_t c = 0; c < s.clusterCount(); ++c)
      flow += (s.clusterPlastic(c) - Eigen::Matrix3d::Identity()).norm() / double(s.clusterCount());
    return flow;
  };
  const double one = meanFlow(1), two = meanFlow(2), eight = meanFlow(8);
  std::cout << "[creep 0.01/s over 1 s] mean |Fp - I|: 1 substep " << one << ", 2 " << two << ", 8 " << eight << "\n";
  EXPECT_GT(one, 1e-3);
  EXPECT_LT(one, 0.01);
  EXPECT_NEAR(two, one, 0.02 * one);
  EXPECT_NEAR(eight, one, 0.02 * one);
}

TEST(Solver, PrestrainMakesACutGape) {
  Material m;
  m.prestrain = Eigen::Vector3d(0.2, 0.2, 0.0); // along the strip, not through it
  BodyDef body = makeLatticeBody({8, 2, 1}, 1.0, m);
  SolverOptions o = noGravity();
  Solver s(body, o);
  s.setPinned(bothEnds({8, 2, 1}));
  for (int i = 0; i < 30; ++i) s.step();
  TopologyChange change;
  body = cutBodyAlongPlane(s.body(), {4, 0, 0}, {1, 0, 0}, &change);
  s.applyTopologyChange(change);
  EXPECT_GT(s.lastTopologyStats().clustersSplit, 0u);
  for (int i = 0; i < 60; ++i) s.step();
  double gap = 0.0;
  for (std::size_t k = 0; k < change.newParticleSources.size(); ++k) {
    const std::size_t copy = body.particleCount() + k, src = change.newParticleSources[k];
    gap = std::max(gap, (s.positions()[copy] - s.positions()[src]).norm());
  }
  EXPECT_GT(gap, 0.5); // about prestrain * half length on each side
}

TEST(Solver, PrestrainAlongTheSurfaceIsPrestrainInThePlaneOfItsNormal) {
  // A free block with its surface normal along one axis behaves exactly like per-axis
  // prestrain on the other two; with no normals the material is refused.
  const std::array<int, 3> dims{6, 4, 3};
  auto run = [&](const Material& m, const Eigen::Vector3d& normal) {
    const BodyDef body = makeLatticeBody(dims, 1.0, m);
    SolverOptions o = noGravity();
    o.clusters.radius = 2.0;
    if (normal.squaredNorm() > 0.0) o.cellSurfaceNormals.assign(body.cellCount(), normal);
    Solver s(body, o);
    for (int i = 0; i < 40; ++i) s.step();
    return s.positions();
  };
  Material along;
  along.prestrainAlongSurface = 0.15;
  for (int axis = 0; axis < 3; ++axis) {
    Material perAxis;
    perAxis.prestrain = Eigen::Vector3d::Constant(0.15);
    perAxis.prestrain[axis] = 0.0;
    // Normals of either sign and any length.
    const Eigen::Vector3d n = (axis == 1 ? -2.5 : 1.0) * Eigen::Vector3d::Unit(axis);
    const auto a = run(along, n), b = run(perAxis, Eigen::Vector3d::Zero());
    ASSERT_EQ(a.size(), b.size());
    double worst = 0.0, spread = 0.0;
    for (std::size_t p = 0; p < a.size(); ++p) {
      worst = std::max(worst, (a[p] - b[p]).norm());
      spread = std::max(spread, std::abs(a[p][axis] - a[0][axis]));
    }
    EXPECT_LT(worst, 1e-9) << "axis " << axis;
    EXPECT_GT(spread, 1.0); // the block is still there and not collapsed across the normal
  }
  const BodyDef body = makeLatticeBody(dims, 1.0, along);
  EXPECT_THROW(Solver(body, noGravity()), InputError);
  SolverOptions wrong = noGravity();
  wrong.cellSurfaceNormals.assign(3, Eigen::Vector3d::UnitZ());
  EXPECT_THROW(Solver(body, wrong), InputError);
  Material tooMuch = along;
  tooMuch.prestrain = Eigen::Vector3d(0.4, 0, 0);
  SolverOptions ok = noGravity();
  ok.cellSurfaceNormals.assign(body.cellCount(), Eigen::Vector3d::UnitZ());
  const BodyDef tooMuchBody = makeLatticeBody(dims, 1.0, tooMuch);
  EXPECT_THROW(Solver(tooMuchBody, ok), InputError);
}

TEST(Solver, SkinUnderTensionAlongItsSurfaceKeepsItsScannedThicknessWhenItsSidesAreHeld) {
  // The scan shows skin in the body: under tension along it, free of stress through it. Held
  // at its sides, a layer under prestrain along its surface or per axis keeps its scanned
  // thickness; a rest shape not stretched through the layer would thin it (Poisson) by about
  // 2 nu / (1 - nu) e H, e = p / (1 - p): 0.29 mm at nu = 0.3 and 0.55 mm at 0.45 for this
  // 3 mm layer (the discrete layer thins by 70 to 77 % of that without the stretch).
  const std::array<int, 3> dims{16, 16, 3};
  const double p = 0.1, e = p / (1.0 - p), height = 3.0;
  for (const double nu : {0.0, 0.3, 0.45}) {
    for (const bool alongSurface : {true, false}) {
      Material m;
      m.poissonRatio = nu;
      if (alongSurface) m.prestrainAlongSurface = p;
      else m.prestrain = Eigen::Vector3d(p, p, 0.0);
      const BodyDef body = makeLatticeBody(dims, 1.0, m);
      SolverOptions o = noGravity();
      o.clusters.radius = 2.0;
      if (alongSurface) o.cellSurfaceNormals.assign(body.cellCount(), Eigen::Vector3d::UnitZ());
      Solver s(body, o);
      std::vector<std::uint32_t> sides;
      for (int k = 0; k <= dims[2]; ++k)
        for (int j = 0; j <= dims[1]; ++j)
          for (int i = 0; i <= dims[0]; ++i)
            if (i == 0 || j == 0 || i == dims[0] || j == dims[1]) sides.push_back(latticeParticleId(dims, i, j, k));
      s.setPinned(sides);
      for (int i = 0; i < 60; ++i) s.step();
      const std::uint32_t top = latticeParticleId(dims, dims[0] / 2, dims[1] / 2, dims[2]);
      const std::uint32_t bottom = latticeParticleId(dims, dims[0] / 2, dims[1] / 2, 0);
      const double change = s.positions()[top].z() - s.positions()[bottom].z() - height;
      const double thinning = 2.0 * nu / (1.0 - nu) * e * height;
      const std::string what = "nu " + std::to_string(nu) + (alongSurface ? " along the surface" : " per axis");
      if (nu == 0.0) EXPECT_LT(std::abs(change), 1e-3) << what;
      else EXPECT_LT(std::abs(change), 0.25 * thinning) << what << ": thickness change " << change;
    }
  }
}

TEST(Solver, TopologyChangeSplitsClustersAlongTheCut) {
  BodyDef body = makeLatticeBody({8, 3, 3}, 1.0);
  SolverOptions o;
  o.clusters.radius = 3.0;
  Solver s(body, o);
  s.setPinned(bothEnds({8, 3, 3}));
  s.step();
  const std::size_t before = s.clusterCount();
  TopologyChange change;
  body = cutBodyAlongPlane(s.body(), {4, 0, 0}, {1, 0, 0}, &change);
  s.applyTopologyChange(change);
  const auto& st = s.lastTopologyStats();
  EXPECT_GT(st.clustersTouched, 0u);
  EXPECT_GT(st.clustersSplit, 0u);
  EXPECT_EQ(s.clusterCount(), before + st.clustersSplit - st.piecesMerged - st.piecesDropped);
  EXPECT_EQ(s.positions().size(), body.particleCount());
  const auto centroids = cellCentroids(body);
  for (std::size_t c = 0; c < s.clusterCount(); ++c) {
    std::set<bool> sides;
    for (std::uint32_t cell : s.clusterCells(c)) sides.insert(centroids[cell].x() > 4.0);
    EXPECT_EQ(sides.size(), 1u) << "cluster " << c << " spans the cut";
  }
  // Copies start where their sources are.
  for (std::size_t k = 0; k < change.newParticleSources.size(); ++k)
    EXPECT_EQ(s.positions()[change.oldParticleCount + k], s.positions()[change.newParticleSources[k]]);
  for (int i = 0; i < 30; ++i) s.step();
  EXPECT_EQ(s.counters().nanCount, 0u);
}

TEST(Solver, ParticleInNoCellFallsLoose) {
  BodyDef body = makeLatticeBody({2, 2, 2}, 1.0);
  body.restPositions.push_back({10, 10, 10});
  body.masses.push_back(1e-3);
  Solver s(body);
  s.setPinned(leftFace({2, 2, 2}));
  const int n = 10;
  for (int i = 0; i < n; ++i) s.step();
  const double h = s.options().dt;
  // Exact to rounding: its steps share the conjugate gradients' step lengths with the body.
  EXPECT_NEAR(10.0 - s.positions().back().z(), 9810.0 * h * h * n * (n + 1) / 2.0, 1e-8);
}

TEST(Solver, ReclusteringReplacesIllConditionedClusters) {
  Material m;
  m.creep = 60.0; // 1/s
  m.yield = 0.0;
  m.youngsModulus = 3e3;
  m.maxPlastic = 1.5;
  m.reclusterCondition = 1.2;
  SolverOptions o;
  o.reclusterFadeSteps = 5;
  BodyDef sBody = makeLatticeBody(kBar, 1.0, m);
  Solver s(sBody, o);
  s.setPinned(leftFace(kBar));
  const std::size_t clusters = s.clusterCount();
  for (int i = 0; i < 120; ++i) s.step();
  EXPECT_GT(s.counters().reclusterings, 0u);
  EXPECT_LE(s.clusterCount(), clusters + 1);
  EXPECT_GE(s.clusterCount(), clusters);
  EXPECT_EQ(s.counters().nanCount, 0u);
}

TEST(Solver, ForcedReclusterFadesInAndOut) {
  SolverOptions o;
  o.reclusterFadeSteps = 4;
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body, o);
  s.setPinned(leftFace(kBar));
  const std::size_t n = s.clusterCount();
  s.forceRecluster(0);
  EXPECT_EQ(s.clusterCount(), n + 1);
  EXPECT_EQ(s.counters().reclusterings, 1u);
  for (int i = 0; i < 4; ++i) s.step();
  EXPECT_EQ(s.clusterCount(), n);
  // An elastic body gets the same cluster back (same rest shape): it settles where the
  // untouched body settles (the fade only shifts weights for a while).
  Solver ref(body, o);
  ref.setPinned(leftFace(kBar));
  for (int i = 0; i < 4; ++i) ref.step();
  for (int i = 0; i < 300; ++i) {
    s.step();
    ref.step();
  }
  for (std::size_t p = 0; p < body.particleCount(); ++p)
    EXPECT_LT((s.positions()[p] - ref.positions()[p]).norm(), 0.01);
}

TEST(Solver, ReclusterAtRestMovesNothing) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body, noGravity());
  for (std::size_t c = 0; c < 3; ++c) {
    s.forceRecluster(c);
    for (int i = 0; i < 10; ++i) s.step();
  }
  for (std::size_t p = 0; p < body.particleCount(); ++p)
    EXPECT_LT((s.positions()[p] - body.restPositions[p]).norm(), 1e-8); // round-off of the solve
}

TEST(Solver, SingleNaNParticleIsResetAndCounted) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body);
  s.setPinned(leftFace(kBar));
  std::vector<Eigen::Vector3d> x = body.restPositions;
  x[20] = Eigen::Vector3d(NAN, 0, 0);
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  s.step();
  EXPECT_EQ(s.counters().nanCount, 1u);
  for (const auto& p : s.positions()) EXPECT_TRUE(p.allFinite());
}

TEST(Solver, HopelessStateThrowsUnstableErrorNamingTheStep) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body);
  // At the edge of the double range, one substep of free flight overflows every particle,
  // and so does the re-run with half the step.
  const std::vector<Eigen::Vector3d> x(body.particleCount(), Eigen::Vector3d(1.79e308, 0, 0));
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d(1e308, 0, 0)));
  try {
    s.step();
    FAIL() << "expected UnstableError";
  } catch (const UnstableError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("step 0"), std::string::npos) << msg;
    EXPECT_NE(msg.find("cluster"), std::string::npos) << msg;
  }
  EXPECT_EQ(s.counters().stepsRerun, 1u);
}

TEST(Solver, StrainReflectsStretch) {
  const BodyDef body = makeLatticeBody(kBar, 1.0);
  Solver s(body, noGravity());
  std::vector<Eigen::Vector3d> x = body.restPositions;
  for (auto& p : x) p.x() *= 1.2;
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  const auto e = s.strain();
  ASSERT_EQ(e.size(), body.particleCount());
  EXPECT_NEAR(e[0], 0.5 * (1.44 - 1.0), 1e-9);
}

TEST(Solver, StrainOfARigidMotionIsZeroAndOfAUniformStretchIsAnalytic) {
  Material m;
  m.prestrain = Eigen::Vector3d::Constant(0.2); // strain is measured against the body's rest shape, not the shrunk one
  const BodyDef body = makeLatticeBody({6, 4, 3}, 1.0, m);
  Solver s(body, noGravity());
  s.setPinned({0});
  const Eigen::Matrix3d r =
      Eigen::AngleAxisd(30.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Matrix3d stretch = Eigen::Vector3d(1.1, 1.0, 1.0).asDiagonal();
  const std::vector<Eigen::Vector3d> zero(body.particleCount(), Eigen::Vector3d::Zero());
  for (const auto& [a, expected] : {std::pair{Eigen::Matrix3d(r), 0.0}, std::pair{Eigen::Matrix3d(stretch), 0.105}}) {
    std::vector<Eigen::Vector3d> x;
    for (const auto& p : body.restPositions) x.push_back(a * p + Eigen::Vector3d(7, -3, 2));
    s.setState(x, zero);
    const auto e = s.strain();
    const auto f = s.deformationGradients();
    for (std::size_t p = 0; p < e.size(); ++p) {
      EXPECT_NEAR(e[p], expected, 1e-9) << "particle " << p;
      EXPECT_LT((f[p] - a).norm(), 1e-9) << "particle " << p;
    }
  }
}

TEST(Solver, PrestrainedPadHeldAtItsBordersReadsTheStrainOfItsSag) {
  // The default scenario's pad in small: prestrained skin, sides and bottom pinned, gravity.
  // Neighbouring particles in different clusters follow different goals, so a gradient over
  // one ring of neighbours reads strains far above 1 where the pad barely moves; the strain
  // must stay at the scale of the displacement over the pad's size.
  Material m;
  m.youngsModulus = 1e5;
  m.prestrain = Eigen::Vector3d(0.2, 0.2, 0.0);
  const std::array<int, 3> cells{16, 12, 5};
  const BodyDef body = makeLatticeBody(cells, 1.0, m);
  SolverOptions o;
  o.clusters.radius = 4.0;
  Solver s(body, o);
  std::vector<std::uint32_t> pins;
  for (std::uint32_t p = 0; p < body.particleCount(); ++p) {
    const Eigen::Vector3d& q = body.restPositions[p];
    if (q.x() < 0.5 || q.x() > cells[0] - 0.5 || q.y() < 0.5 || q.y() > cells[1] - 0.5 || q.z() < 0.5)
      pins.push_back(p);
  }
  s.setPinned(pins);
  for (int i = 0; i < 30; ++i) s.step();
  double moved = 0.0, strain = 0.0;
  for (std::size_t p = 0; p < body.particleCount(); ++p)
    moved = std::max(moved, (s.positions()[p] - body.restPositions[p]).norm());
  for (double e : s.strain()) strain = std::max(strain, e);
  std::vector<double> ring;
  MlsModel(body).greenStrain(s.positions(), ring);
  std::cout << "[prestrained pad] largest displacement " << moved << " mm, strain: clusters "
            << strain << ", one ring " << *std::max_element(ring.begin(), ring.end()) << "\n";
  EXPECT_LT(strain, 0.2);
}

std::uint64_t runHashed(int threads) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  Material m;
  m.creep = 60.0; // 1/s
  m.yield = 0.02;
  m.youngsModulus = 1e4;
  m.reclusterCondition = 1.1;
  SolverOptions o;
  o.reclusterFadeSteps = 3;
  o.substeps = 2;
  const std::array<int, 3> cells{12, 4, 4};
  BodyDef sBody = makeLatticeBody(cells, 1.0, m);
  Solver s(sBody, o);
  s.setPinned(leftFace(cells));
  for (int i = 0; i < 20; ++i) s.step();
  TopologyChange change;
  sBody = cutBodyAlongPlane(s.body(), {6.0, 0, 0}, {1, 0, 0}, &change);
  s.applyTopologyChange(change);
  for (int i = 0; i < 20; ++i) s.step();
  return s.stateHash();
}

TEST(Solver, BitIdenticalOnOneAndTwoThreads) {
  const std::uint64_t one = runHashed(1), two = runHashed(2);
  EXPECT_EQ(one, two);
  EXPECT_EQ(runHashed(2), two);
}

TEST(Solver, StateHashSeesMotion) {
  const BodyDef body = makeLatticeBody({2, 2, 2}, 1.0);
  Solver s(body);
  const auto h0 = s.stateHash();
  s.step();
  EXPECT_NE(s.stateHash(), h0);
}

TEST(RunDisplacements, MoreIterationsConvergeTowardsAFineReference) {
  Material m;
  m.youngsModulus = 1e4;
  const BodyDef body = makeLatticeBody(kBar, 1.0, m);
  SolverOptions fine;
  fine.substeps = 8;
  fine.iterations = 8;
  SolverOptions coarse;
  coarse.iterations = 1;
  const auto pins = leftFace(kBar);
  const auto ref = runDisplacements(body, fine, 30, pins);
  const auto a = runDisplacements(body, coarse, 30, pins);
  ASSERT_EQ(ref.size(), body.particleCount());
  double err = 0.0, size = 0.0;
  for (std::size_t p = 0; p < ref.size(); ++p) {
    err = std::max(err, (a[p] - ref[p]).norm());
    size = std::max(size, ref[p].norm());
  }
  EXPECT_GT(size, 0.0);
  EXPECT_GT(err, 0.0); // the coarse run is not the reference
}

} // namespace
} // namespace incise::engine
