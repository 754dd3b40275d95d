// Simulation: the order of a step (cut, topology change, physics) and the pins' paths.
#include "incise/engine/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "incise/base/error.h"
#include "incise/base/stopwatch.h"
#include "incise/engine/clusters.h"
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
  double time = 0.0;
  bool followTissue = false;
  double cellSize = 1.0; // mm
  std::unique_ptr<RestMapper> restMapper; // with followTissue and a solver
  struct LastEdge {
    EdgePose world; ///< the edge where the last step ended
    EdgePose rest;  ///< where it was mapped to
  };
  std::vector<LastEdge> lastEdges; ///< per instrument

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
      : map(std::move(m)), cutter(map, options.cut), followTissue(options.cutWhereTissueIs) {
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
    if (!groupOf.empty()) {
      for (std::size_t k = 0; k < change.newParticleSources.size(); ++k) {
        const std::uint32_t g = groupOf[change.newParticleSources[k]];
        groupOf.push_back(g);
        if (g != kNoGroup)
          groups[g].particles.push_back(std::uint32_t(change.oldParticleCount + k));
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
  std::vector<std::uint32_t> groupOf(np, kNoGroup);
  std::vector<std::uint32_t> pinned;
  for (std::size_t g = 0; g < groups.size(); ++g)
    for (std::uint32_t p : groups[g].particles) {
      if (p >= np)
        throw InputError("pins: group " + std::to_string(g) + " names particle " + std::to_string(p) +
                         " but the body has " + std::to_string(np));
      if (groupOf[p] == kNoGroup) {
        groupOf[p] = std::uint32_t(g);
        pinned.push_back(p);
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
      const auto& offset = g != kNoGroup ? impl->groups[g].offset : std::function<Eigen::Vector3d(double)>{};
      targets[i] = body.restPositions[ps[i]] + (offset ? offset(t) : Eigen::Vector3d::Zero());
    }
  });
}

StepResult Simulation::step(double endTime, const std::vector<InstrumentMotion>& instruments) {
  StepResult mapped;
  const std::vector<SweptTriangle> swept = impl_->sweptOf(instruments, mapped);
  StepResult r = step(endTime, swept);
  r.restShiftMm = mapped.restShiftMm;
  r.restUnsettled = mapped.restUnsettled;
  return r;
}

StepResult Simulation::step(double endTime, const std::vector<SweptTriangle>& swept) {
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
    try {
      I.solver->step();
    } catch (const UnstableError& e) {
      r.unstable = e.what();
    }
    r.physicsMs = msSince(p0);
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
