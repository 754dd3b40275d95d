// Simulation: the order of a step (cut, topology change, physics) and the pins' paths.
#include "incise/engine/simulation.h"

#include <chrono>
#include <limits>

#include "incise/base/error.h"
#include "incise/base/stopwatch.h"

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

  Impl(TissueMap m, const SimulationOptions& options) : map(std::move(m)), cutter(map, options.cut) {
    if (options.physics)
      solver = std::make_unique<Solver>(map.body(), *options.physics);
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
  std::vector<SweptTriangle> swept;
  for (const InstrumentMotion& m : instruments)
    for (std::size_t k = 0; k + 1 < m.poses.size(); ++k) {
      const Eigen::Vector3d &h0 = m.poses[k].heel, &t0 = m.poses[k].tip;
      const Eigen::Vector3d &t1 = m.poses[k + 1].tip, &h1 = m.poses[k + 1].heel;
      swept.push_back({h0, t0, t1});
      swept.push_back({h0, t1, h1});
    }
  return step(endTime, swept);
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
