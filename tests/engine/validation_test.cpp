// The solver against known answers of linear elasticity: the energy of uniform and varying
// strains and of a cantilever's Euler-Bernoulli bending, and the plate force of a block
// compressed to the strains of the Truth Cube experiments.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <iostream>
#include <limits>

#include "incise/engine/lattice_body.h"
#include "incise/engine/solver.h"

namespace incise::engine {
namespace {

Material beamMaterial(double modulusPa, double poisson) {
  Material m;
  m.density = 1e-3;
  m.youngsModulus = modulusPa;
  m.poissonRatio = poisson;
  m.viscosity = 0.0;
  return m;
}

std::vector<std::uint32_t> faceParticles(const std::array<int, 3>& cells, int axis, int index) {
  std::vector<std::uint32_t> out;
  for (int k = 0; k <= cells[2]; ++k)
    for (int j = 0; j <= cells[1]; ++j)
      for (int i = 0; i <= cells[0]; ++i) {
        const int ijk[3] = {i, j, k};
        if (ijk[axis] == index) out.push_back(latticeParticleId(cells, i, j, k));
      }
  return out;
}

// The particles of the bottom face, then those of the top face: a block between two plates.
std::vector<std::uint32_t> plateParticles(const std::array<int, 3>& cells) {
  std::vector<std::uint32_t> pins = faceParticles(cells, 2, 0);
  const auto top = faceParticles(cells, 2, cells[2]);
  pins.insert(pins.end(), top.begin(), top.end());
  return pins;
}

SolverOptions converged() {
  SolverOptions o;
  o.iterations = 6;
  o.cgIterations = 20;
  return o;
}

}  // namespace
}  // namespace incise::engine

namespace incise::engine {
namespace {

// Elastic energy of a prescribed displacement field, with the clusters fitted to it.
double energyOf(const BodyDef& body, double clusterRadius, const std::function<Eigen::Vector3d(const Eigen::Vector3d&)>& at) {
  SolverOptions o;
  o.dt = 1e-9; // the step moves nothing measurable
  o.gravity.setZero();
  o.clusters.radius = clusterRadius;
  Solver s(body, o);
  std::vector<Eigen::Vector3d> x;
  for (const auto& p : body.restPositions) x.push_back(at(p));
  s.setState(x, std::vector<Eigen::Vector3d>(x.size(), Eigen::Vector3d::Zero()));
  s.step();
  return s.counters().elasticEnergy;
}

// A uniform strain costs exactly the linear elastic energy, whatever the clusters' shapes
// (those at the faces and edges are truncated).
TEST(Validation, UniformStrainEnergyIsLinearElastic) {
  for (double nu : {0.0, 0.3, 0.45}) {
    const BodyDef body = makeLatticeBody({8, 8, 8}, 1.0, beamMaterial(1e4, nu));
    const Material& m = body.materials[0];
    const double e = 1e-3, volume = 512.0;
    const double stretch = energyOf(body, 1.5, [&](const Eigen::Vector3d& p) {
      return Eigen::Vector3d(p.x() * (1.0 + e), p.y(), p.z());
    });
    const double expected = (m.shearModulus() + 0.5 * m.lameLambda()) * e * e * volume;
    std::cout << "[uniform strain] nu " << nu << ": energy " << stretch << ", linear elasticity " << expected << "\n";
    EXPECT_NEAR(stretch, expected, 2e-3 * expected);
  }
}

// A strain that varies across the clusters: the column's u_z = -c (H z - z^2 / 2). The affine
// fits average it; the non-affine term charges part of it back: within 15 % of the continuum
// at clusters up to 4 mm (measured: 1.4 % low at 1.5 and 2 mm, 12 % at 4 mm).
TEST(Validation, VaryingStrainEnergyIsCloseToTheContinuum) {
  const BodyDef body = makeLatticeBody({10, 10, 10}, 1.0, beamMaterial(1e4, 0.0));
  const double h = 10.0, c = 1e-3;
  const double continuum = 0.5 * 1e4 * c * c * 100.0 * h * h * h / 3.0; // (E / 2) int eps^2 dV
  for (double r : {1.5, 2.0, 4.0}) {
    const double e = energyOf(body, r, [&](const Eigen::Vector3d& p) {
      return Eigen::Vector3d(p.x(), p.y(), p.z() - c * (h * p.z() - 0.5 * p.z() * p.z()));
    });
    std::cout << "[varying strain] clusters " << r << " mm: energy " << e << ", continuum " << continuum << "\n";
    EXPECT_NEAR(e, continuum, 0.15 * continuum) << "cluster radius " << r;
  }
}

// Bending: the energy of the Euler-Bernoulli deflection of a 40 x 4 x 4 mm cantilever. Clusters
// as wide as the beam is thick stiffen it (a cluster's goal cannot bend); the excess falls as
// the clusters shrink against the thickness.
TEST(Validation, BendingEnergyFallsTowardsEulerBernoulliWithTheClusterSize) {
  const double length = 40.0, modulus = 4e6, delta = 0.5, inertia = 4.0 * 64.0 / 12.0;
  const BodyDef body = makeLatticeBody({40, 4, 4}, 1.0, beamMaterial(modulus, 0.0));
  auto bent = [&](const Eigen::Vector3d& p) {
    const double x = p.x(), z = p.z() - 2.0, l4 = std::pow(length, 4);
    const double w = delta * x * x * (6 * length * length - 4 * length * x + x * x) / (3 * l4);
    const double slope = delta * (12 * length * length * x - 12 * length * x * x + 4 * x * x * x) / (3 * l4);
    return Eigen::Vector3d(p.x() - z * slope, p.y(), p.z() + w);
  };
  const double analytic = 8.0 * modulus * inertia * delta * delta / (5.0 * std::pow(length, 3));
  double previous = std::numeric_limits<double>::infinity();
  for (double r : {4.0, 2.5, 1.5}) {
    const double ratio = energyOf(body, r, bent) / analytic;
    std::cout << "[bending] clusters " << r << " mm: energy / Euler-Bernoulli " << ratio << "\n";
    EXPECT_LT(ratio, previous);
    EXPECT_GT(ratio, 0.95);
    previous = ratio;
  }
  EXPECT_LT(previous, 1.6);
}

// The cantilever itself: a 40 x 4 x 4 mm beam of 4 MPa tissue (1100 kg/m^3, nu 0), clamped
// at x = 0, under gravity. Euler-Bernoulli's tip deflection is rho g A L^4 / (8 E I), 0.65 mm
// here (1.6 % of the length; shear adds under 1 % at this slenderness). The tip is the mean
// sag of the end face's particles. The equilibrium is found by relaxation: long steps whose
// velocity is dropped after each, so that every step only moves the beam down its energy.
// Local-global iterations approach a bending equilibrium slowly, so the beam is relaxed from
// both sides (from straight, and from twice Euler-Bernoulli's shape): the two bracket the
// discrete equilibrium, and both must end within 10 % of Euler-Bernoulli.
double cantileverTipRatio(double clusterRadius, double startShape, int steps) {
  const double length = 40.0, modulus = 4e6, density = 1.1e-3, g = 9810.0;
  const double inertia = 4.0 * 64.0 / 12.0, area = 16.0;
  const double analytic = density * g * area * std::pow(length, 4) / (8.0 * modulus * inertia);
  const std::array<int, 3> cells{40, 4, 4};
  Material m = beamMaterial(modulus, 0.0);
  m.density = density;
  const BodyDef body = makeLatticeBody(cells, 1.0, m);
  SolverOptions o;
  o.gravity = Eigen::Vector3d(0, 0, -g);
  o.clusters.radius = clusterRadius;
  o.dt = 0.5;
  o.iterations = 12;
  o.cgIterations = 60;
  Solver s(body, o);
  s.setPinned(faceParticles(cells, 0, 0));
  // Euler-Bernoulli's deflection curve under a uniform load, scaled to startShape times its tip.
  std::vector<Eigen::Vector3d> x;
  for (const auto& p : body.restPositions) {
    const double u = p.x() / length;
    x.push_back(p - Eigen::Vector3d(0, 0, startShape * analytic * u * u * (6 - 4 * u + u * u) / 3.0));
  }
  const std::vector<Eigen::Vector3d> still(body.particleCount(), Eigen::Vector3d::Zero());
  s.setState(x, still);
  for (int i = 0; i < steps; ++i) {
    s.step();
    s.setState(s.positions(), still);
  }
  const auto tip = faceParticles(cells, 0, cells[0]);
  double sag = 0.0;
  for (std::uint32_t p : tip) sag += body.restPositions[p].z() - s.positions()[p].z();
  sag /= static_cast<double>(tip.size());
  std::cout << "[cantilever] clusters " << clusterRadius << " mm, from " << startShape
            << " x Euler-Bernoulli, " << steps << " steps: tip sag " << sag << " mm, Euler-Bernoulli "
            << analytic << " mm, ratio " << sag / analytic << "\n";
  return sag / analytic;
}

TEST(Validation, CantileverUnderGravitySagsAsEulerBernoulliWithSmallClusters) {
  const int steps = 200;
  const double below = cantileverTipRatio(1.5, 0.0, steps), above = cantileverTipRatio(1.5, 2.0, steps);
  EXPECT_LE(below, above);
  EXPECT_NEAR(below, 1.0, 0.1);
  EXPECT_NEAR(above, 1.0, 0.1);
}

}  // namespace
}  // namespace incise::engine

namespace incise::engine {
namespace {

// Uniaxial compression of a 10 mm cube between two bonded plates, to the strains of the
// Truth Cube experiments (5, 12.5 and 18 %). With Poisson ratio 0 the bonded plates hold
// nothing back sideways, so the plate force is E eps A exactly in linear elasticity. Clusters
// of 2 mm pass the patch test (below), so the block takes the uniform strain and the force is
// E eps A to rounding; with the least-squares fit it was 14 % under.
double compressionForce(double strain, double poisson, double modulus) {
  const std::array<int, 3> cells{10, 10, 10};
  const BodyDef body = makeLatticeBody(cells, 1.0, beamMaterial(modulus, poisson));
  SolverOptions o = converged();
  o.gravity.setZero();
  o.clusters.radius = 2.0;
  Solver s(body, o);
  const auto bottom = faceParticles(cells, 2, 0);
  const std::vector<std::uint32_t> pins = plateParticles(cells);
  s.setPinned(pins);
  const double h = 10.0, steps = 60;
  s.setPinCallback([&](double t, std::vector<Eigen::Vector3d>& io) {
    const double f = std::min(1.0, t / (steps * s.options().dt));
    for (std::size_t k = bottom.size(); k < io.size(); ++k)
      io[k].z() = body.restPositions[pins[k]].z() - f * strain * h;
  });
  for (int i = 0; i < 2 * steps; ++i) s.step();
  const auto forces = s.pinForces();
  double f = 0.0;
  for (std::size_t k = bottom.size(); k < forces.size(); ++k) f += forces[k].z();
  return f; // the body pushes the top plate up
}

// One test per strain, so that they run side by side (each is a few hundred steps of a
// converged solve; under AddressSanitizer all three in one test took most of its timeout).
void expectCompressionForce(double strain) {
  const double modulus = 15e3, area = 100.0;
  const double f = compressionForce(strain, 0.0, modulus), expected = modulus * strain * area;
  std::cout << "[compression] strain " << strain << ": plate force " << f * 1e-6 << " N, E eps A "
            << expected * 1e-6 << " N\n";
  EXPECT_NEAR(f, expected, 1e-3 * expected) << "strain " << strain;
}

TEST(Validation, CompressionForceMatchesTheModulusAt5Percent) { expectCompressionForce(0.05); }

// The patch test: a block whose plates impose a uniform strain (Poisson ratio 0, so the free
// sides stay where they are) settles on that uniform field at every particle, faces and edges
// included. Clusters within two cells use the cells' own gradients, which pass it; the
// least-squares fit of larger overlapping clusters does not (its particles next to the
// plates move off the field).
double patchTestError(double clusterRadius) {
  const std::array<int, 3> cells{8, 8, 8};
  const BodyDef body = makeLatticeBody(cells, 1.0, beamMaterial(15e3, 0.0));
  SolverOptions o = converged();
  o.gravity.setZero();
  o.clusters.radius = clusterRadius;
  Solver s(body, o);
  const std::vector<std::uint32_t> pins = plateParticles(cells);
  s.setPinned(pins);
  const double strain = 0.05, h = 8.0;
  std::vector<Eigen::Vector3d> targets;
  for (std::uint32_t p : pins) targets.push_back(body.restPositions[p] - Eigen::Vector3d(0, 0, strain * body.restPositions[p].z()));
  s.setPinnedTargets(targets);
  for (int i = 0; i < 100; ++i) s.step();
  double worst = 0.0;
  for (std::size_t p = 0; p < body.particleCount(); ++p) {
    const Eigen::Vector3d& r = body.restPositions[p];
    worst = std::max(worst, (s.positions()[p] - (r - Eigen::Vector3d(0, 0, strain * r.z()))).norm());
  }
  std::cout << "[patch test] clusters " << clusterRadius << " mm: largest distance from the uniform field "
            << worst << " mm (plates moved " << strain * h << " mm)\n";
  return worst;
}

TEST(Validation, SmallClustersPassThePatchTest) {
  EXPECT_LT(patchTestError(1.5), 1e-6);
  EXPECT_LT(patchTestError(2.0), 1e-6);
  // The least-squares fit of 4 mm clusters leaves particles off the field by a share of the
  // plates' travel (measured: 0.12 mm of 0.4 mm); kept here so that the difference shows.
  EXPECT_GT(patchTestError(4.0), 1e-3);
}
TEST(Validation, CompressionForceMatchesTheModulusAt12Point5Percent) { expectCompressionForce(0.125); }
TEST(Validation, CompressionForceMatchesTheModulusAt18Percent) { expectCompressionForce(0.18); }

}  // namespace
}  // namespace incise::engine
