#include "incise/engine/contact.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "incise/engine/simulation.h"
#include "test_slab.h"

using namespace incise::engine;
using incise::engine::testing::slab;

namespace {

ObstaclePose at(const Eigen::Vector3d& c, const Eigen::Matrix3d& axes = Eigen::Matrix3d::Identity()) {
  return {c, axes};
}

/// Whether segment p-q crosses triangle (a, b, c) (Moller-Trumbore; a segment in the
/// triangle's plane does not count).
bool segmentCrossesTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& a,
                            const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d d = q - p, e1 = b - a, e2 = c - a;
  const Eigen::Vector3d h = d.cross(e2);
  const double det = e1.dot(h);
  if (std::abs(det) < 1e-14)
    return false;
  const Eigen::Vector3d s = p - a;
  const double u = s.dot(h) / det;
  if (u < 0 || u > 1)
    return false;
  const Eigen::Vector3d qv = s.cross(e1);
  const double v = d.dot(qv) / det;
  if (v < 0 || u + v > 1)
    return false;
  const double t = e2.dot(qv) / det;
  return t >= 0 && t <= 1;
}

/// The 12 triangles of a box shrunk by @p shrink mm, world coordinates.
std::vector<std::array<Eigen::Vector3d, 3>> boxTriangles(const ObstaclePose& pose, const Eigen::Vector3d& h,
                                                         double shrink) {
  auto corner = [&](int i) {
    Eigen::Vector3d l;
    for (int a = 0; a < 3; ++a)
      l[a] = (i >> a & 1 ? 1.0 : -1.0) * (h[a] - shrink);
    return Eigen::Vector3d(pose.centre + pose.axes * l);
  };
  const int faces[6][4] = {{0, 2, 6, 4}, {1, 5, 7, 3}, {0, 4, 5, 1}, {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 6, 7, 5}};
  std::vector<std::array<Eigen::Vector3d, 3>> out;
  for (const auto& f : faces) {
    out.push_back({corner(f[0]), corner(f[1]), corner(f[2])});
    out.push_back({corner(f[0]), corner(f[2]), corner(f[3])});
  }
  return out;
}

bool insideBox(const Eigen::Vector3d& p, const ObstaclePose& pose, const Eigen::Vector3d& h, double shrink) {
  const Eigen::Vector3d q = pose.axes.transpose() * (p - pose.centre);
  return (q.cwiseAbs().array() < (h.array() - shrink)).all();
}

/// Tissue boundary triangles that pass more than 1 um into the box (it is shrunk by 1e-3 mm,
/// so triangles lying on its faces do not count) and particles inside it, by brute force
/// over every pair of a tissue triangle and a box triangle.
std::size_t interpenetrations(const Simulation& sim, const ObstaclePose& pose, const Eigen::Vector3d& h) {
  const SurfaceMesh s = sim.map().boundary();
  const std::vector<Eigen::Vector3d>& x = sim.positions();
  const double skin = 1e-3; // mm
  const auto box = boxTriangles(pose, h, skin);
  std::size_t bad = 0;
  for (const auto& t : s.triangles) {
    const Eigen::Vector3d a = x[s.vertexParticle[t[0]]], b = x[s.vertexParticle[t[1]]], c = x[s.vertexParticle[t[2]]];
    bool crosses = false;
    for (const auto& f : box) {
      crosses = crosses || segmentCrossesTriangle(a, b, f[0], f[1], f[2]) ||
                segmentCrossesTriangle(b, c, f[0], f[1], f[2]) || segmentCrossesTriangle(c, a, f[0], f[1], f[2]);
      for (int k = 0; k < 3 && !crosses; ++k)
        crosses = segmentCrossesTriangle(f[k], f[(k + 1) % 3], a, b, c);
    }
    bad += crosses;
  }
  for (std::size_t p = 0; p < x.size(); ++p) {
    bad += sim.map().body().masses[p] > 0 && insideBox(x[p], pose, h, skin);
  }
  // A box wholly inside the tissue crosses no boundary triangle: rays from its centre then
  // cross the closed boundary an odd number of times (three rays, the majority decides, so
  // a ray through an edge cannot decide alone).
  int odd = 0;
  for (const Eigen::Vector3d& dir : {Eigen::Vector3d(0.123, 0.456, 0.881), Eigen::Vector3d(-0.71, 0.3, 0.2),
                                     Eigen::Vector3d(0.2, -0.8, -0.35)}) {
    const Eigen::Vector3d far = pose.centre + 1e4 * dir.normalized();
    std::size_t hits = 0;
    for (const auto& t : s.triangles)
      hits += segmentCrossesTriangle(pose.centre, far, x[s.vertexParticle[t[0]]], x[s.vertexParticle[t[1]]],
                                     x[s.vertexParticle[t[2]]]);
    odd += int(hits % 2);
  }
  bad += odd >= 2;
  return bad;
}

SimulationOptions physics(double dt) {
  SimulationOptions o;
  SolverOptions so;
  so.dt = dt;
  so.clusters.radius = 1.8;
  o.physics = so;
  return o;
}

} // namespace

TEST(Contact, AParticleDrivenIntoABoxEndsOnTheFaceItEntered) {
  Obstacle box;
  box.halfExtents = {2, 2, 2};
  box.start = box.end = at({0, 0, 0});
  box.friction = 0.0;
  std::vector<Eigen::Vector3d> x{{0, 0.5, 1.0}}, v{{0, 30, -240}};
  const ContactResult r = resolveContacts(x, v, {{0, 0, 5}}, {1.0}, {0}, {0}, {box}, 1.0 / 60);
  EXPECT_EQ(r.contacts, 1u);
  EXPECT_EQ(r.crossings, 0u);
  EXPECT_NEAR(r.maxPenetrationMm, 1.0, 1e-12);
  EXPECT_NEAR(x[0].z(), 2.0, 1e-8);
  EXPECT_NEAR(x[0].y(), 0.5, 1e-12);
  EXPECT_NEAR(v[0].z(), 0.0, 1e-12); // the approach stops
  EXPECT_NEAR(v[0].y(), 30.0, 1e-12); // no friction: the slide goes on
  EXPECT_NEAR(r.impulse[0].z(), 240.0, 1e-9);
}

TEST(Contact, AFastBoxCarriesAStillParticleInsteadOfPassingIt) {
  // 1 m/s, a 1/60 s step: 16.7 mm in one step, far more than the box is thick.
  Obstacle box;
  box.halfExtents = {3, 3, 1};
  box.start = at({0, 0, 10});
  box.end = at({0, 0, 10 - 1000.0 / 60});
  std::vector<Eigen::Vector3d> x{{0.5, 0, 0}}, v{{0, 0, 0}};
  const ContactResult r = resolveContacts(x, v, {{0.5, 0, 0}}, {1.0}, {0}, {0}, {box}, 1.0 / 60);
  EXPECT_EQ(r.crossings, 1u);
  EXPECT_NEAR(x[0].z(), 10 - 1000.0 / 60 - 1, 1e-8); // on the box's leading face
  EXPECT_NEAR(v[0].z(), -1000.0, 1e-6);               // moving with it
}

TEST(Contact, NeverGainsEnergyAgainstTheBoxAndLeavesNoParticleInside) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  const double dt = 1.0 / 60;
  for (int trial = 0; trial < 2000; ++trial) {
    Obstacle box;
    box.halfExtents = {1 + std::abs(u(rng)), 0.5 + std::abs(u(rng)), 0.2 + std::abs(u(rng))};
    const Eigen::Matrix3d r0 = Eigen::AngleAxisd(u(rng), Eigen::Vector3d(u(rng), u(rng), 1).normalized()).toRotationMatrix();
    const Eigen::Matrix3d r1 = Eigen::AngleAxisd(0.1 * u(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix() * r0;
    box.start = at({u(rng), u(rng), u(rng)}, r0);
    box.end = at(box.start.centre + 3 * Eigen::Vector3d(u(rng), u(rng), u(rng)), r1);
    box.friction = 0.5 * (1 + u(rng));
    const Eigen::Vector3d xs = 3 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    std::vector<Eigen::Vector3d> x{xs + Eigen::Vector3d(u(rng), u(rng), u(rng))};
    std::vector<Eigen::Vector3d> v{(x[0] - xs) / dt};
    const std::vector<Eigen::Vector3d> before = v;
    const ContactResult r = resolveContacts(x, v, {xs}, {1.0}, {0}, {0}, {box}, dt);
    if (r.contacts == 0)
      continue;
    const Eigen::Vector3d local = box.end.axes.transpose() * (x[0] - box.end.centre);
    const Eigen::Vector3d vBox = (x[0] - (box.start.centre + box.start.axes * local)) / dt;
    EXPECT_LE((v[0] - vBox).norm(), (before[0] - vBox).norm() + 1e-9) << "trial " << trial;
    EXPECT_FALSE(insideBox(x[0], box.end, box.halfExtents, 1e-9)) << "trial " << trial;
  }
}

TEST(Contact, ATrianglePokedByABoxCornerIsPushedOff) {
  Obstacle box;
  box.halfExtents = {1, 1, 1};
  const Eigen::Matrix3d tilt = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  box.start = box.end = at({0, 0, 0}, tilt);
  // A large triangle above the box, its corners far outside, the box's top corner through it.
  double top = -1e9;
  for (int c = 0; c < 8; ++c)
    top = std::max(top, (tilt * Eigen::Vector3d(c & 1 ? 1 : -1, c & 2 ? 1 : -1, c & 4 ? 1 : -1)).z());
  std::vector<Eigen::Vector3d> x{{-6, -6, top - 0.3}, {6, -6, top - 0.3}, {0, 8, top - 0.3}};
  std::vector<Eigen::Vector3d> v(3, Eigen::Vector3d(0, 0, -100));
  ASSERT_GT(triangleBoxOverlap({x[0], x[1], x[2]}, box.end, box.halfExtents), 0.0);
  std::vector<Eigen::Vector3d> xs = x;
  ContactResult r = resolveContacts(x, v, xs, {1, 1, 1}, {0, 0, 0}, {0, 1, 2}, {box}, 1.0 / 60);
  EXPECT_EQ(r.contacts, 0u); // every corner is outside: the particles alone miss it
  resolveShapeContacts(x, v, xs, {1, 1, 1}, {0, 0, 0}, {}, {{0, 1, 2}}, {box}, 1.0 / 60, r);
  EXPECT_EQ(r.triangleContacts, 1u);
  EXPECT_EQ(triangleBoxOverlap({x[0], x[1], x[2]}, box.end, box.halfExtents), 0.0);
  for (const auto& f : boxTriangles(box.end, box.halfExtents, 1e-6))
    for (int k = 0; k < 3; ++k)
      EXPECT_FALSE(segmentCrossesTriangle(f[k], f[(k + 1) % 3], x[0], x[1], x[2]));
  // The corners that moved went along the normal of one face of the box, upwards (the side
  // the triangle came from), onto the plane that supports the box across it, and no longer
  // approach along it; the others were beyond it already and keep their velocity.
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  std::size_t moved = 0;
  for (int k = 0; k < 3; ++k)
    if ((x[k] - xs[k]).norm() > 0) {
      n = (x[k] - xs[k]).normalized();
      ++moved;
    }
  ASSERT_GT(moved, 0u);
  double along = 0;
  for (int a = 0; a < 3; ++a)
    along = std::max(along, std::abs(n.dot(tilt.col(a))));
  EXPECT_NEAR(along, 1.0, 1e-12);
  EXPECT_GT(n.z(), 0.0);
  double support = 0;
  for (int c = 0; c < 8; ++c)
    support = std::max(support, n.dot(tilt * Eigen::Vector3d(c & 1 ? 1 : -1, c & 2 ? 1 : -1, c & 4 ? 1 : -1)));
  for (int k = 0; k < 3; ++k) {
    if ((x[k] - xs[k]).norm() > 0) {
      EXPECT_NEAR((x[k] - xs[k]).normalized().dot(n), 1.0, 1e-12) << "corner " << k;
      EXPECT_NEAR(n.dot(x[k]), support, 1e-6) << "corner " << k;
      EXPECT_GE(v[k].dot(n), -1e-9) << "corner " << k;
    }
    EXPECT_GE(n.dot(x[k]), support - 1e-9) << "corner " << k;
  }
}

namespace {

/// A 2 mm layer (two 1 mm cells thick), 20 x 20 mm, optionally pinned on its rim, and a 6 x 6
/// x 3 mm block above it. The block moves down by @p path[s] mm in step s (1/60 s each).
/// Returns how far the layer's mass centre moved down, mm.
double driveBlockThroughLayer(bool pinRim, const std::vector<double>& path, std::size_t& crossings) {
  const double dt = 1.0 / 60;
  Simulation sim(slab(20, 20, 2), physics(dt));
  if (pinRim) {
    PinGroup rim;
    for (std::uint32_t p = 0; p < sim.map().body().particleCount(); ++p) {
      const Eigen::Vector3d& q = sim.map().body().restPositions[p];
      if (q.x() < 0.5 || q.x() > 19.5 || q.y() < 0.5 || q.y() > 19.5)
        rim.particles.push_back(p);
    }
    sim.setPins({rim});
  }
  Obstacle block;
  block.halfExtents = {3, 3, 1.5};
  ObstaclePose pose = at({10.2, 9.7, 2.0 + 1.5 + 1.0});
  for (std::size_t s = 0; s < path.size(); ++s) {
    block.start = pose;
    pose.centre.z() -= path[s];
    block.end = pose;
    const StepResult r = sim.step(double(s + 1) * dt, std::vector<SweptTriangle>{}, {block});
    EXPECT_TRUE(r.unstable.empty()) << r.unstable;
    EXPECT_TRUE(r.collided);
    crossings += r.contact.crossings;
    EXPECT_EQ(interpenetrations(sim, pose, block.halfExtents), 0u) << "step " << s;
  }
  // How far the layer's mass centre moved down.
  double moved = 0, mass = 0;
  for (std::size_t p = 0; p < sim.positions().size(); ++p) {
    const double m = sim.map().body().masses[p];
    moved += m * (sim.map().body().restPositions[p].z() - sim.positions()[p].z());
    mass += m;
  }
  return moved / mass;
}

} // namespace

TEST(Contact, AnInstrumentAtOneMetrePerSecondDoesNotTunnelThroughAThinLayer) {
  // 1 m/s with 1/60 s steps: 16.7 mm a step, eight times the layer's thickness. A free
  // layer is carried off in front of the block (it bags round it), none of it passed or
  // inside; its mass centre follows the block (46 mm down after three steps, less the 1 mm
  // gap the block started with, less the bag's drag).
  std::size_t crossings = 0;
  const double moved = driveBlockThroughLayer(false, std::vector<double>(3, 1000.0 / 60), crossings);
  EXPECT_GT(moved, 20.0);
  EXPECT_LT(moved, 50.0);
  EXPECT_GT(crossings, 0u); // the block would have passed the layer within the first step
}

TEST(Contact, ALayerPinnedOnItsRimStaysInFrontOfABlockThatPunchedAndHolds) {
  // The block passes the layer's whole thickness in one step at 1 m/s and then holds 6 mm
  // below where the layer was; the stretched layer pulls back on it for five steps.
  std::size_t crossings = 0;
  std::vector<double> path{1000.0 / 60 - 10.7, 0, 0, 0, 0, 0};
  const double moved = driveBlockThroughLayer(true, path, crossings);
  EXPECT_GT(moved, 0.5);
  EXPECT_GT(crossings, 0u);
}

namespace {

/// A free 12 x 12 x 3 mm slab falls 0.5 mm onto a rigid plate (8 mm wide, 40 mm long,
/// tilted 0.1 rad), as onto a retractor's blade, for 1 s. Returns the slab's mass centre's
/// travel down the slope at 0.5 s and at 1 s, mm. With @p resting, checks that it lies on the
/// plate at the end and never passes into it.
std::array<double, 2> dropOnTiltedPlate(double friction, bool resting) {
  const double dt = 1.0 / 60;
  SimulationOptions o = physics(dt);
  // Two substeps: a step's fall under gravity from rest (g dt^2 = 2.7 mm at 1/60 s) would
  // pass the plate's 2 mm in one global step; each substep's (0.7 mm) does not.
  o.physics->substeps = 2;
  Simulation sim(slab(12, 12, 3), o);
  Obstacle plate;
  plate.halfExtents = {20, 4, 1};
  plate.friction = friction;
  const Eigen::Matrix3d tilt = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Vector3d up = tilt.col(2);
  // Its top face 0.5 mm below the slab's lowest corner.
  double lowest = 1e9;
  for (const Eigen::Vector3d& q : sim.positions())
    lowest = std::min(lowest, (q - Eigen::Vector3d(6, 6, 0)).dot(up));
  plate.start = plate.end = at(Eigen::Vector3d(6, 6, 0) + (lowest - 0.5 - 1.0) * up, tilt);
  const BodyDef& body = sim.map().body();
  auto downSlope = [&] {
    Eigen::Vector3d drift = Eigen::Vector3d::Zero();
    double mass = 0;
    for (std::size_t p = 0; p < sim.positions().size(); ++p) {
      drift += body.masses[p] * (sim.positions()[p] - body.restPositions[p]);
      mass += body.masses[p];
    }
    return drift.dot(tilt.col(0)) / mass; // tilt.col(0) points down the slope
  };
  std::array<double, 2> travel{};
  std::size_t contacts = 0;
  for (int s = 1; s <= 60; ++s) {
    const StepResult r = sim.step(s * dt, std::vector<SweptTriangle>{}, {plate});
    EXPECT_TRUE(r.unstable.empty()) << r.unstable;
    contacts += r.contact.contacts;
    if (resting) {
      EXPECT_EQ(interpenetrations(sim, plate.end, plate.halfExtents), 0u) << "step " << s;
    }
    if (s == 30)
      travel[0] = downSlope();
  }
  travel[1] = downSlope();
  EXPECT_GT(contacts, 0u);
  // The underside over the plate lies on it.
  for (std::size_t p = 0; p < sim.positions().size() && resting; ++p)
    if (body.restPositions[p].z() < 0.5 && std::abs(body.restPositions[p].y() - 6) < 3) {
      EXPECT_NEAR((sim.positions()[p] - plate.end.centre).dot(up), 1.0, 0.05) << "particle " << p;
    }
  return travel;
}

} // namespace

TEST(Contact, TissueDroppedOnATiltedPlateLiesOnItAndFrictionHoldsIt) {
  // 0.1 rad is below the friction angle atan 0.3: the slab settles and stays. Without
  // friction it slides down the slope (g sin 0.1 = 980 mm/s^2: 120 mm in 0.5 s, off the
  // plate's end).
  const std::array<double, 2> held = dropOnTiltedPlate(0.3, true);
  EXPECT_LT(std::abs(held[0]), 0.5);
  EXPECT_LT(std::abs(held[1] - held[0]), 0.02);
  const std::array<double, 2> loose = dropOnTiltedPlate(0.0, false);
  EXPECT_GT(loose[0], 20.0);
}

TEST(Contact, ARetractorDrawsAnIncisionOpenWithoutPassingIntoTheTissue) {
  // A 32 x 22 x 8 mm slab of skin under 20 % tension along x and y (100 kPa), held on its
  // sides and bottom. A 16 mm incision 4.2 mm deep along x at y = 11.3 gapes for half a
  // second; a 6 x 6 mm plate, 1 mm thick, then goes 3 mm down into it and draws the +y lip
  // 3 mm aside, and holds it.
  const int nx = 32, ny = 22, nz = 8;
  const std::array<int, 3> dims{nx + 1, ny + 1, nz + 1};
  const std::vector<float> values(std::size_t(dims[0]) * dims[1] * dims[2], 1.0f);
  LatticeFieldView field;
  field.dims = dims;
  field.values = values.data();
  MeshOptions mesh;
  Material skin;
  skin.youngsModulus = 100e3;
  skin.poissonRatio = 0.45;
  skin.prestrain = Eigen::Vector3d(0.2, 0.2, 0);
  mesh.materials = {skin};
  SimulationOptions options = physics(1.0 / 60);
  options.physics->clusters.radius = 3;
  Simulation sim(TissueMap::fromLattice(field, mesh), options);
  PinGroup held;
  for (std::uint32_t p = 0; p < sim.map().body().particleCount(); ++p) {
    const Eigen::Vector3d& q = sim.map().body().restPositions[p];
    if (q.z() < 0.5 || q.x() < 0.5 || q.x() > nx - 0.5 || q.y() < 0.5 || q.y() > ny - 0.5)
      held.particles.push_back(p);
  }
  sim.setPins({held});
  const double yc = 11.3, top = nz;
  int s = 0;
  auto t = [&] { return (s + 1) / 60.0; };
  for (; s < 16; ++s) { // the incision, 1 mm a step
    InstrumentMotion blade;
    blade.poses = {{{8.0 + s, yc, top + 1}, {8.0 + s, yc, top - 4.2}}, {{9.0 + s, yc, top + 1}, {9.0 + s, yc, top - 4.2}}};
    ASSERT_TRUE(sim.step(t(), {blade}).unstable.empty());
  }
  for (; s < 46; ++s)
    ASSERT_TRUE(sim.step(t(), std::vector<SweptTriangle>{}).unstable.empty());
  // The lip beside the plate: particles between the cut and 2 mm into the +y side.
  const BodyDef& body = sim.map().body();
  auto lipY = [&] {
    double y = 0;
    int n = 0;
    for (std::size_t p = 0; p < sim.positions().size(); ++p) {
      const Eigen::Vector3d& r = body.restPositions[p];
      if (std::abs(r.x() - 16.2) < 2 && r.y() > yc + 0.1 && r.y() < yc + 2 && r.z() > top - 3) {
        y += sim.positions()[p].y();
        ++n;
      }
    }
    return y / n;
  };
  const double lipBefore = lipY();
  Obstacle plate;
  plate.halfExtents = {3, 0.5, 3};
  Eigen::Vector3d c(16.2, yc, top + 5);
  double worst = 0;
  for (; s < 46 + 20 + 45 + 15; ++s) {
    plate.start.centre = c;
    if (s < 66)
      c.z() = std::max(c.z() - 0.25, top);
    else if (s < 111)
      c.y() += 3.0 / 45;
    plate.end.centre = c;
    const StepResult r = sim.step(t(), std::vector<SweptTriangle>{}, {plate});
    ASSERT_TRUE(r.unstable.empty()) << r.unstable;
    EXPECT_EQ(interpenetrations(sim, plate.end, plate.halfExtents), 0u) << "step " << s;
    for (std::size_t p = 0; p < sim.positions().size(); ++p)
      worst = std::max(worst, (sim.positions()[p] - body.restPositions[p]).norm());
  }
  // The plate travelled 3 mm; it meets the lip only after the lip's own gape, and the lip
  // compresses in front of it, so its first 2 mm move 1.8 mm on average. Nothing goes far
  // beyond the plate's travel and the gape.
  EXPECT_GT(lipY() - lipBefore, 1.5);
  EXPECT_LT(worst, 6.0);
}

TEST(Contact, APlateUnderRestingTissueCarriesItsWeight) {
  // An 8 x 8 x 2 mm slab dropped 0.5 mm onto a level plate wider than it, nothing else
  // holding it: once it rests (the last half second of 1.5 s), the plate's force is its weight.
  const double dt = 1.0 / 60;
  SimulationOptions o = physics(dt);
  o.physics->substeps = 2;
  Simulation sim(slab(8, 8, 2), o);
  Obstacle plate;
  plate.halfExtents = {10, 10, 1};
  plate.start = plate.end = at({4, 4, -1.5});
  const double weight = sim.map().totalMass() * 9810.0;
  Eigen::Vector3d late = Eigen::Vector3d::Zero();
  int counted = 0;
  for (int s = 1; s <= 90; ++s) {
    const StepResult r = sim.step(s * dt, std::vector<SweptTriangle>{}, {plate});
    ASSERT_TRUE(r.unstable.empty()) << r.unstable;
    ASSERT_EQ(r.obstacleForces.size(), 1u);
    if (s > 60) {
      late += r.obstacleForces[0];
      ++counted;
    }
  }
  late /= counted;
  EXPECT_NEAR(late.z(), weight, 0.02 * weight);
  EXPECT_LT(late.head<2>().norm(), 0.02 * weight);
}

namespace {

/// Vertices of one wall of a cut behind the other wall by more than @p tolMm, by brute force
/// over every pair of a wall vertex and a triangle of the other wall that lay at its place at
/// rest (within 1 mm: the walls coincide there) and faces the vertex's own wall: behind the
/// triangle's plane, its projection inside the triangle. @p deepest, when given, takes the
/// largest distance behind, mm.
std::size_t wallsPassedThrough(const Simulation& sim, double tolMm, double* deepest = nullptr) {
  const SurfaceMesh s = sim.map().boundary();
  const std::vector<Eigen::Vector3d>& x = sim.positions();
  const std::vector<Eigen::Vector3d>& rest = sim.map().body().restPositions;
  std::array<std::vector<std::uint32_t>, 2> vertices;
  std::array<std::vector<std::array<std::uint32_t, 3>>, 2> triangles;
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    const std::uint8_t tag = s.triangleTag[t];
    if (!isCutWall(tag))
      continue;
    std::array<std::uint32_t, 3> tri{};
    for (int k = 0; k < 3; ++k)
      tri[std::size_t(k)] = s.vertexParticle[s.triangles[t][std::size_t(k)]];
    triangles[tag - 1].push_back(tri);
    vertices[tag - 1].insert(vertices[tag - 1].end(), tri.begin(), tri.end());
  }
  // Each wall vertex's normal: the area-weighted sum of its own wall triangles'.
  std::vector<Eigen::Vector3d> normal(x.size(), Eigen::Vector3d::Zero());
  for (int side = 0; side < 2; ++side)
    for (const auto& t : triangles[side])
      for (std::uint32_t p : t)
        normal[p] += (x[t[1]] - x[t[0]]).cross(x[t[2]] - x[t[0]]);
  std::size_t behind = 0;
  for (int side = 0; side < 2; ++side) {
    std::sort(vertices[side].begin(), vertices[side].end());
    vertices[side].erase(std::unique(vertices[side].begin(), vertices[side].end()), vertices[side].end());
    for (std::uint32_t p : vertices[side])
      for (const auto& t : triangles[1 - side]) {
        if (std::find(t.begin(), t.end(), p) != t.end() ||
            ((rest[t[0]] + rest[t[1]] + rest[t[2]]) / 3.0 - rest[p]).norm() > 1.0)
          continue;
        const Eigen::Vector3d &a = x[t[0]], &b = x[t[1]], &c = x[t[2]];
        Eigen::Vector3d n = (b - a).cross(c - a);
        const double area2 = n.squaredNorm();
        const double u = (b - x[p]).cross(c - x[p]).dot(n) / area2, w = (c - x[p]).cross(a - x[p]).dot(n) / area2;
        const double d = n.normalized().dot(x[p] - a);
        // Only a triangle that faces the vertex's own wall (a folded sliver's plane says
        // nothing about which side of the other wall the vertex is on).
        const bool facing = n.normalized().dot(normal[p].normalized()) < -0.5;
        if (facing && u >= 0 && w >= 0 && u + w <= 1 && d < -tolMm) {
          if (deepest)
            *deepest = std::max(*deepest, -d);
          ++behind;
          break;
        }
      }
  }
  return behind;
}

/// A 20 x 10 x 6 mm slab held at its ends, cut 4.4 mm deep at y = 5.3 from x = 5 to 15 (a
/// wound whose floor lies between lattice planes), then pressed shut by two plates that push its sides 2 mm in each over half a
/// second and hold. Returns the wall vertices behind the other wall at the end, and in
/// @p maxPassed the most at any step, in @p deepest the deepest, mm.
std::size_t pressWoundShut(bool selfCollision, std::size_t& maxPassed, double& deepest, std::size_t& contacts) {
  const double dt = 1.0 / 60;
  SimulationOptions o = physics(dt);
  o.selfCollision = selfCollision;
  Simulation sim(slab(20, 10, 6), o);
  PinGroup ends;
  for (std::uint32_t p = 0; p < sim.map().body().particleCount(); ++p) {
    const double px = sim.map().body().restPositions[p].x();
    if (px < 0.5 || px > 19.5)
      ends.particles.push_back(p);
  }
  sim.setPins({ends});
  Obstacle left, right;
  left.halfExtents = right.halfExtents = {3, 0.5, 4};
  left.start = left.end = at({10, -0.51, 3});
  right.start = right.end = at({10, 10.51, 3});
  // The plates stand against the sides while the blade cuts (the scene has contact from the
  // first step, as a run with a contact body does).
  int s = 0;
  for (; s < 10; ++s) {
    InstrumentMotion blade;
    blade.poses = {{{5.0 + s, 5.3, 7}, {5.0 + s, 5.3, 1.6}}, {{6.0 + s, 5.3, 7}, {6.0 + s, 5.3, 1.6}}};
    EXPECT_TRUE(sim.step((s + 1) * dt, {blade}, {left, right}).unstable.empty());
  }
  maxPassed = contacts = 0;
  deepest = 0;
  for (int k = 0; k < 60; ++k, ++s) {
    const double in0 = 2.0 * std::min(1.0, k / 30.0), in1 = 2.0 * std::min(1.0, (k + 1) / 30.0);
    left.start = at({10, -0.51 + in0, 3});
    left.end = at({10, -0.51 + in1, 3});
    right.start = at({10, 10.51 - in0, 3});
    right.end = at({10, 10.51 - in1, 3});
    const StepResult r = sim.step((s + 1) * dt, std::vector<SweptTriangle>{}, {left, right});
    EXPECT_TRUE(r.unstable.empty()) << r.unstable;
    contacts += r.selfContact.contacts;
    maxPassed = std::max(maxPassed, wallsPassedThrough(sim, 0.01, &deepest));
  }
  return wallsPassedThrough(sim, 0.01);
}

} // namespace

TEST(Contact, AWoundPressedShutKeepsItsWallsApart) {
  std::size_t looseMax = 0, keptMax = 0, contacts = 0;
  double looseDeepest = 0, keptDeepest = 0;
  const std::size_t loose = pressWoundShut(false, looseMax, looseDeepest, contacts);
  // Without self-contact the walls pass into each other by millimetres.
  EXPECT_GT(loose, 20u);
  EXPECT_GT(looseDeepest, 1.5);
  EXPECT_EQ(contacts, 0u);
  const std::size_t kept = pressWoundShut(true, keptMax, keptDeepest, contacts);
  EXPECT_GT(contacts, 0u);
  // With it: none at the end; at any step a twentieth of the most that pass without it at
  // most (a few vertices where the projection inside the solver's iterations has not yet
  // caught up), none deeper than a third of a cell.
  EXPECT_EQ(kept, 0u);
  EXPECT_LE(20 * keptMax, looseMax);
  EXPECT_LT(keptDeepest, 0.35);
  std::printf("wound pressed shut: wall vertices behind the other wall (> 0.01 mm) at the end %zu, most at a step %zu, "
              "deepest %.3f mm; without self-contact %zu, %zu, %.3f mm\n",
              kept, keptMax, keptDeepest, loose, looseMax, looseDeepest);
}
