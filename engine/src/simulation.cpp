// Simulation: the order of a step (cut, topology change, physics) and the pins' paths.
#include "incise/engine/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "incise/base/error.h"
#include "incise/base/stopwatch.h"
#include "incise/engine/clusters.h"
#include "incise/engine/surface_bvh.h"
#include "incise/engine/rest_mapping.h"

namespace incise::engine {

namespace {
constexpr std::uint32_t kNoGroup = std::numeric_limits<std::uint32_t>::max();

} // namespace

struct Simulation::Impl {
  TissueMap map;
  Cutter cutter;
  std::unique_ptr<Solver> solver; // reads map.body(), which the map keeps up to date
  std::vector<PinGroup> groups;
  std::vector<std::uint32_t> groupOf; // per particle: its pin group, kNoGroup if free
  std::vector<std::uint32_t> slotOf;  // per particle: its index in its group's particles
  double time = 0.0;
  bool followTissue = false;
  bool selfCollision = false;
  double cellSize = 1.0; // mm
  std::unique_ptr<RestMapper> restMapper; // with followTissue and a solver
  struct LastEdge {
    EdgePose world; ///< the edge where the last step ended
    EdgePose rest;  ///< where it was mapped to
  };
  std::vector<LastEdge> lastEdges; ///< per instrument
  /// The boundary's hierarchy, built at the first step with an obstacle and mended by every
  /// topology change after that; none while no step had contact.
  std::unique_ptr<SurfaceBvh> bvh;

  /// What the contacts of one step work on, fixed before the physics runs.
  struct ContactStep {
    std::vector<Obstacle> obstacles;
    std::vector<Eigen::Vector3d> xStart;   ///< positions at the step's start
    std::vector<Aabb> reach;               ///< each box's swept bounds, grown by how far tissue can move
    std::vector<std::uint32_t> candidates; ///< particles that can reach a box this step
    std::vector<std::uint8_t> fixed;       ///< pinned particles
    std::vector<Eigen::Vector3d> normals;  ///< outward normal of each candidate at the start
    std::vector<Eigen::Vector3d> scratch;  ///< velocities the in-iteration projections may write
    std::vector<WallContact> walls;        ///< vertex-triangle pairs of opposite cut walls within reach
    std::size_t wallPairs = 0;             ///< the triangle pairs they came from
    double wallDepth = 0;                  ///< how far behind a wall a vertex is still pushed back, mm
  };

  /// Keeps, in @p into, the larger of each count and of the penetration.
  static void takePeaks(ContactResult& into, const ContactResult& k) {
    into.contacts = std::max(into.contacts, k.contacts);
    into.crossings = std::max(into.crossings, k.crossings);
    into.startedInside = std::max(into.startedInside, k.startedInside);
    into.maxPenetrationMm = std::max(into.maxPenetrationMm, k.maxPenetrationMm);
  }

  /// Finds the particles that can reach an obstacle this step: those of boundary triangles
  /// within a box's swept bounds grown by the farthest a particle can go in a step (its
  /// speed and gravity's pull over dt, and a cell).
  ContactStep prepareContacts(const std::vector<Obstacle>& obstacles) {
    ContactStep c;
    c.obstacles = obstacles;
    c.xStart = solver->positions();
    if (!bvh) {
      bvh = std::make_unique<SurfaceBvh>();
      bvh->build(map, c.xStart);
    } else {
      bvh->refit(c.xStart);
    }
    const BodyDef& body = map.body();
    const double dt = solver->options().dt;
    double speed = 0;
    for (const Eigen::Vector3d& v : solver->velocities())
      speed = std::max(speed, v.norm());
    const double grow = speed * dt + solver->options().gravity.norm() * dt * dt + cellSize;
    for (const Obstacle& o : obstacles) {
      Aabb b;
      for (const ObstaclePose* pose : {&o.start, &o.end})
        for (int corner = 0; corner < 8; ++corner) {
          Eigen::Vector3d local;
          for (int a = 0; a < 3; ++a)
            local[a] = (corner >> a & 1 ? 1.0 : -1.0) * o.halfExtents[a];
          b.add(pose->centre + pose->axes * local);
        }
      c.reach.push_back(b.inflated(grow));
    }
    // Only boundary particles touch an instrument; the tissue behind them answers
    // elastically (a particle inside the tissue that reached a box would be put onto its
    // face with the surface, flattening the cells between).
    // Each boundary particle's outward normal: the area-weighted sum of its triangles'.
    c.normals.assign(c.xStart.size(), Eigen::Vector3d::Zero());
    std::vector<std::uint8_t> surface(c.xStart.size(), 0);
    const std::vector<Eigen::Vector3d>& x = c.xStart;
    for (const Aabb& b : c.reach)
      bvh->query(b, x, [&](const TriangleRef&, const BoundaryTriangle& t) {
        const Eigen::Vector3d n = (x[t.particles[1]] - x[t.particles[0]]).cross(x[t.particles[2]] - x[t.particles[0]]);
        for (std::uint32_t p : t.particles) {
          surface[p] = 1;
          c.normals[p] += n;
        }
      });
    for (std::uint32_t p = 0; p < x.size(); ++p)
      if (surface[p] && body.masses[p] > 0.0) {
        c.candidates.push_back(p);
        c.normals[p].normalize();
      }
    c.fixed.assign(c.xStart.size(), 0);
    for (std::uint32_t p : solver->pinnedParticles())
      c.fixed[p] = 1;
    c.scratch.assign(c.xStart.size(), Eigen::Vector3d::Zero());
    if (selfCollision) {
      c.wallDepth = cellSize;
      // The walls' reach: as the obstacles' but with the fastest particle's travel capped
      // at a cell (the pairs grow with the square of the reach, and the walls move little
      // against each other).
      const double reach = std::min(speed * dt, cellSize) + solver->options().gravity.norm() * dt * dt + 1.5 * cellSize;
      c.walls = cutWallContacts(*bvh, c.xStart, reach, &c.wallPairs);
    }
    return c;
  }

  /// The obstacles where they are at @p fraction of the step (centres linear, axes by the
  /// shortest rotation), posed from the step's start.
  static std::vector<Obstacle> posedAt(const std::vector<Obstacle>& obstacles, double fraction) {
    std::vector<Obstacle> out = obstacles;
    for (Obstacle& o : out) {
      o.end.centre = o.start.centre + fraction * (o.end.centre - o.start.centre);
      const Eigen::Quaterniond q0(o.start.axes), q1(o.end.axes);
      o.end.axes = q0.slerp(fraction, q1).toRotationMatrix();
    }
    return out;
  }

  /// Pushes the tissue out of the obstacles after the physics (see contact.h): particles
  /// along their paths from the step's start, then the edges and boundary triangles that
  /// overlap a box. Velocities lose their approach here.
  void collide(const ContactStep& c, StepResult& r) {
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<Eigen::Vector3d> x = solver->positions(), v = solver->velocities();
    const BodyDef& body = map.body();
    const double dt = solver->options().dt;
    // The cut walls first: the rigid obstacles have the last word.
    projectWallContacts(c.walls, x, body.masses, c.fixed, c.wallDepth, 64, r.selfContact);
    const ContactResult settled =
        resolveContacts(x, v, c.xStart, body.masses, c.fixed, c.candidates, c.obstacles, dt, &c.normals);
    takePeaks(r.contact, settled);
    r.contact.impulse = settled.impulse;
    bvh->refit(x);
    std::vector<std::array<std::uint32_t, 3>> triangles;
    for (const Aabb& b : c.reach)
      bvh->query(b, x, [&](const TriangleRef&, const BoundaryTriangle& t) { triangles.push_back(t.particles); });
    std::sort(triangles.begin(), triangles.end());
    triangles.erase(std::unique(triangles.begin(), triangles.end()), triangles.end());
    // Cell edges whose bounds meet a box's reach (an edge is shorter than a box is wide, so
    // none spans a box without that).
    std::vector<std::array<std::uint32_t, 2>> edges;
    for (const auto& e : body.edges) {
      if (e[0] == e[1])
        continue;
      Aabb eb{x[e[0]], x[e[0]]};
      eb.add(x[e[1]]);
      if (std::any_of(c.reach.begin(), c.reach.end(), [&](const Aabb& b) { return b.overlaps(eb); }))
        edges.push_back(e);
    }
    resolveShapeContacts(x, v, c.xStart, body.masses, c.fixed, edges, triangles, c.obstacles, dt, r.contact);
    settleWallContacts(c.walls, x, v, body.masses, c.fixed, c.wallDepth);
    r.selfContact.pairs = c.wallPairs;
    solver->setState(x, v);
    r.collided = true;
    r.collisionMs += msSince(t0);
  }

  /// The force each obstacle and each pin group applied over the step (StepResult::
  /// obstacleForces): the momentum balance of the particles it holds, @p v0 the velocities
  /// at the step's start.
  void measureForces(const std::vector<Eigen::Vector3d>& v0, const ContactStep* c, StepResult& r) const {
    const BodyDef& body = map.body();
    const std::vector<Eigen::Vector3d>& x = solver->positions();
    const std::vector<Eigen::Vector3d>& v = solver->velocities();
    const double dt = solver->options().dt;
    const Eigen::Vector3d g = solver->options().gravity;
    const auto balance = [&](const std::vector<std::uint32_t>& ps) {
      const std::vector<Eigen::Vector3d> elastic = solver->elasticForces(ps);
      Eigen::Vector3d f = Eigen::Vector3d::Zero();
      for (std::size_t i = 0; i < ps.size(); ++i) {
        const std::uint32_t p = ps[i];
        const Eigen::Vector3d dv = p < v0.size() ? Eigen::Vector3d(v[p] - v0[p]) : Eigen::Vector3d::Zero();
        f += body.masses[p] * (dv / dt - g) - elastic[i];
      }
      return f;
    };
    if (c) {
      // A box holds the candidates that lie on its surface after the projections.
      const double touching = 0.01 * cellSize;
      for (const Obstacle& o : c->obstacles) {
        std::vector<std::uint32_t> held;
        for (std::uint32_t p : c->candidates)
          if (!c->fixed[p] && boxSignedDistance(x[p], o.end, o.halfExtents) <= touching)
            held.push_back(p);
        r.obstacleForces.push_back(balance(held));
      }
    }
    // Only the groups an instrument holds: a face pinned over the whole body would cost a
    // pass over its memberships every step.
    // A particle in two groups belongs to the first (groupOf).
    for (std::size_t g = 0; g < groups.size(); ++g) {
      std::vector<std::uint32_t> owned;
      if (groups[g].frame)
        for (std::uint32_t p : groups[g].particles)
          if (groupOf[p] == g)
            owned.push_back(p);
      r.pinForces.push_back(balance(owned));
    }
  }

  /// Where the edge @p e (world) is in the tissue's rest coordinates: its tip is mapped back
  /// (RestMapper), and the edge turned by the inverse of the tissue's rotation there (the
  /// rotation of the deformation gradient), so a rigid motion of the tissue is undone exactly.
  /// The edge stays straight, so each step's sweep stays a ruled quad as without the mapping.
  EdgePose restEdge(const EdgePose& e, StepResult& r) {
    const std::vector<Eigen::Vector3d>& x = solver->positions();
    const Eigen::Vector3d tip = restMapper->toRest(e.tip, x, map.body().masses);
    const Eigen::Matrix3d f = Eigen::Matrix3d::Identity() + restMapper->gradientAt(tip, x, map.body().masses);
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(f, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d u = svd.matrixU();
    const Eigen::Matrix3d v = svd.matrixV();
    if ((u * v.transpose()).determinant() < 0.0) u.col(2) *= -1.0;
    // Only a near-rigid neighbourhood's rotation is the tissue's: in an open wound the fit
    // blends two walls that move apart, and its rotation means nothing. The rotation fades
    // out as the stretch ratio goes from 1.1 to 1.5.
    const Eigen::Vector3d sigma = svd.singularValues();
    const double ratio = sigma[0] / std::max(sigma[2], 1e-12);
    const double trust = std::clamp((1.5 - ratio) / 0.4, 0.0, 1.0);
    Eigen::AngleAxisd turn(Eigen::Matrix3d(u * v.transpose()));
    turn.angle() *= trust;
    const Eigen::Matrix3d rotation = turn.toRotationMatrix();
    const Eigen::Vector3d heel = tip + rotation.transpose() * (e.heel - e.tip);
    r.restShiftMm = std::max({r.restShiftMm, (tip - e.tip).norm(), (heel - e.heel).norm()});
    return {heel, tip};
  }

  /// The instruments' swept quads (heel_k, tip_k, tip_k+1, heel_k+1), in rest coordinates:
  /// the edges as given, or with followTissue each mapped back to rest (restEdge).
  std::vector<SweptTriangle> sweptOf(const std::vector<InstrumentMotion>& instruments, StepResult& r) {
    std::vector<SweptTriangle> swept;
    const bool follow = followTissue && solver;
    if (follow) restMapper->update(map.body().restPositions, solver->positions(), map.body().masses);
    const std::size_t unsettled0 = follow ? restMapper->unsettled() : 0;
    lastEdges.resize(std::max(lastEdges.size(), instruments.size()));
    // A triangle that sweeps no area in the world (the blade moving along its own edge, as in
    // a plunge) sweeps none in the tissue either, however the mapping moves its corners.
    const double flat = 1e-12 * cellSize * cellSize;
    const auto sweeps = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
      return !follow || (b - a).cross(c - a).norm() >= flat;
    };
    for (std::size_t n = 0; n < instruments.size(); ++n) {
      const std::vector<EdgePose>& world = instruments[n].poses;
      std::vector<EdgePose> rest = world;
      if (follow)
        for (std::size_t k = 0; k < world.size(); ++k) {
          // The edge where the last step ended keeps its rest place, so the swept sheet stays
          // closed between steps (the tissue moved in between).
          const LastEdge& last = lastEdges[n];
          const bool same = k == 0 && last.world.heel == world[k].heel && last.world.tip == world[k].tip;
          rest[k] = same ? last.rest : restEdge(world[k], r);
        }
      if (follow && !world.empty()) lastEdges[n] = {world.back(), rest.back()};
      for (std::size_t k = 0; k + 1 < world.size(); ++k) {
        const EdgePose &w0 = world[k], &w1 = world[k + 1], &e0 = rest[k], &e1 = rest[k + 1];
        if (sweeps(w0.heel, w0.tip, w1.tip)) swept.push_back({e0.heel, e0.tip, e1.tip});
        if (sweeps(w0.heel, w1.tip, w1.heel)) swept.push_back({e0.heel, e1.tip, e1.heel});
      }
    }
    if (follow) r.restUnsettled = restMapper->unsettled() - unsettled0;
    return swept;
  }

  Impl(TissueMap m, const SimulationOptions& options)
      : map(std::move(m)), cutter(map, options.cut), followTissue(options.cutWhereTissueIs),
        selfCollision(options.selfCollision) {
    if (options.physics)
      solver = std::make_unique<Solver>(map.body(), *options.physics);
    cellSize = characteristicCellSize(map.body());
    if (followTissue && solver)
      restMapper = std::make_unique<RestMapper>(cellSize);
  }

  /// Hands a change of the map's body to the solver; particles split off pinned ones join
  /// their source's group (the solver pins them on its side, in the same order).
  void applyTopology(const TopologyChange& change, StepResult* result) {
    if (!change.changed())
      return;
    const auto t0 = std::chrono::steady_clock::now();
    if (solver)
      solver->applyTopologyChange(change);
    if (bvh)
      bvh->update(map, change.boundaryCells, solver ? solver->positions() : map.body().restPositions);
    if (!groupOf.empty()) {
      for (std::size_t k = 0; k < change.newParticleSources.size(); ++k) {
        const std::uint32_t source = change.newParticleSources[k];
        const std::uint32_t g = groupOf[source];
        groupOf.push_back(g);
        slotOf.push_back(0);
        if (g == kNoGroup)
          continue;
        PinGroup& group = groups[g];
        if (group.frame)
          group.anchors.push_back(group.anchors[slotOf[source]]);
        slotOf.back() = std::uint32_t(group.particles.size());
        group.particles.push_back(std::uint32_t(change.oldParticleCount + k));
      }
    }
    if (result)
      result->topologyMs = msSince(t0);
  }
};

Simulation::Simulation(TissueMap map, const SimulationOptions& options)
    : impl_(std::make_unique<Impl>(std::move(map), options)) {}
Simulation::~Simulation() = default;

void Simulation::setPins(std::vector<PinGroup> groups) {
  Impl& I = *impl_;
  const std::size_t np = I.map.body().particleCount();
  std::vector<std::uint32_t> groupOf(np, kNoGroup), slotOf(np, 0);
  std::vector<std::uint32_t> pinned;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (groups[g].frame && groups[g].anchors.size() != groups[g].particles.size())
      throw InputError("pins: group " + std::to_string(g) + " has a frame, " + std::to_string(groups[g].particles.size()) +
                       " particles and " + std::to_string(groups[g].anchors.size()) + " anchors; give one anchor each");
    for (std::size_t i = 0; i < groups[g].particles.size(); ++i) {
      const std::uint32_t p = groups[g].particles[i];
      if (p >= np)
        throw InputError("pins: group " + std::to_string(g) + " names particle " + std::to_string(p) +
                         " but the body has " + std::to_string(np));
      if (groupOf[p] == kNoGroup) {
        groupOf[p] = std::uint32_t(g);
        slotOf[p] = std::uint32_t(i);
        pinned.push_back(p);
      }
    }
  }
  if (pinned.size() == np)
    throw InputError("pins hold every particle; nothing could move. Pin only the borders");
  if (!I.solver)
    return;
  if (pinned.empty() && I.groupOf.empty())
    return; // nothing pinned before or now
  std::sort(pinned.begin(), pinned.end());
  I.groups = std::move(groups);
  I.groupOf = pinned.empty() ? std::vector<std::uint32_t>{} : std::move(groupOf);
  I.slotOf = pinned.empty() ? std::vector<std::uint32_t>{} : std::move(slotOf);
  I.solver->setPinned(pinned);
  if (pinned.empty()) {
    I.solver->setPinCallback({});
    return;
  }
  // Targets follow the solver's own pin list, which grows when a cut splits a pinned
  // particle: the list and the targets can never disagree.
  const Solver* solver = I.solver.get();
  Impl* impl = &I;
  I.solver->setPinCallback([solver, impl](double t, std::vector<Eigen::Vector3d>& targets) {
    const std::vector<std::uint32_t>& ps = solver->pinnedParticles();
    const BodyDef& body = impl->map.body();
    targets.resize(ps.size());
    for (std::size_t i = 0; i < ps.size(); ++i) {
      const std::uint32_t g = ps[i] < impl->groupOf.size() ? impl->groupOf[ps[i]] : kNoGroup;
      if (g == kNoGroup) {
        targets[i] = body.restPositions[ps[i]];
        continue;
      }
      const PinGroup& group = impl->groups[g];
      if (group.frame) {
        const ObstaclePose pose = group.frame(t);
        targets[i] = pose.centre + pose.axes * group.anchors[impl->slotOf[ps[i]]];
      } else {
        targets[i] = body.restPositions[ps[i]] + (group.offset ? group.offset(t) : Eigen::Vector3d::Zero());
      }
    }
  });
}

StepResult Simulation::step(double endTime, const std::vector<InstrumentMotion>& instruments,
                             const std::vector<Obstacle>& obstacles) {
  StepResult mapped;
  const std::vector<SweptTriangle> swept = impl_->sweptOf(instruments, mapped);
  StepResult r = step(endTime, swept, obstacles);
  r.restShiftMm = mapped.restShiftMm;
  r.restUnsettled = mapped.restUnsettled;
  return r;
}

StepResult Simulation::step(double endTime, const std::vector<SweptTriangle>& swept,
                             const std::vector<Obstacle>& obstacles) {
  Impl& I = *impl_;
  StepResult r;
  // 1) cut
  const auto c0 = std::chrono::steady_clock::now();
  r.cut = I.cutter.cut(swept);
  r.cutMs = msSince(c0);
  r.touchedTissue = r.cut.topologyChanged() || r.cut.waitingCells > 0;
  // 2) topology change
  I.applyTopology(r.cut.topology, &r);
  // 3) physics
  if (I.solver) {
    const auto p0 = std::chrono::steady_clock::now();
    // The contacts are projected inside the solver's iterations too, so the elastic answer
    // takes them up within the step; collide() then settles positions and velocities.
    std::optional<Impl::ContactStep> contact;
    if (!obstacles.empty()) {
      const auto k0 = std::chrono::steady_clock::now();
      contact = I.prepareContacts(obstacles);
      r.collisionMs = msSince(k0);
      I.solver->setProjector([&I, &contact, &r](std::vector<Eigen::Vector3d>& x, double fraction,
                                                std::vector<std::uint32_t>& held) {
        const auto q0 = std::chrono::steady_clock::now();
        Impl::ContactStep& c = *contact;
        std::vector<std::uint32_t> walls;
        if (!c.walls.empty()) // first, so that the rigid obstacles have the last word
          projectWallContacts(c.walls, x, I.map.body().masses, c.fixed, c.wallDepth, 2, r.selfContact, &walls);
        const ContactResult k = resolveContacts(x, c.scratch, c.xStart, I.map.body().masses, c.fixed, c.candidates,
                                                Impl::posedAt(c.obstacles, fraction), I.solver->options().dt * fraction,
                                                &c.normals);
        Impl::takePeaks(r.contact, k);
        held = k.touched;
        held.insert(held.end(), walls.begin(), walls.end());
        r.collisionMs += msSince(q0);
      });
    }
    std::vector<Eigen::Vector3d> v0;
    const bool held = std::any_of(I.groups.begin(), I.groups.end(), [](const PinGroup& g) { return bool(g.frame); });
    if (contact || held)
      v0 = I.solver->velocities();
    try {
      I.solver->step();
    } catch (const UnstableError& e) {
      r.unstable = e.what();
    }
    I.solver->setProjector({});
    r.physicsMs = msSince(p0) - r.collisionMs;
    // 4) collision
    if (contact && r.unstable.empty())
      I.collide(*contact, r);
    if (r.unstable.empty() && !v0.empty())
      I.measureForces(v0, contact ? &*contact : nullptr, r);
  }
  I.time = endTime;
  return r;
}

CutChange Simulation::excise(const std::vector<std::uint32_t>& cells) {
  Impl& I = *impl_;
  CutChange change = I.cutter.exciseCells(cells);
  I.applyTopology(change.topology, nullptr);
  return change;
}

const TissueMap& Simulation::map() const { return impl_->map; }
const Cutter& Simulation::cutter() const { return impl_->cutter; }
const Solver* Simulation::solver() const { return impl_->solver.get(); }
const std::vector<Eigen::Vector3d>& Simulation::positions() const {
  return impl_->solver ? impl_->solver->positions() : impl_->map.body().restPositions;
}
const std::vector<PinGroup>& Simulation::pins() const { return impl_->groups; }
double Simulation::time() const { return impl_->time; }

} // namespace incise::engine
