#include "incise/engine/simulation.h"

#include <chrono>
#include <map>

#include "incise/base/error.h"

namespace incise::engine {
namespace {
using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
} // namespace

struct Simulation::Impl {
  TissueMap map;
  Cutter cutter;
  BodyDef body;
  std::unique_ptr<Solver> solver;
  std::vector<PinGroup> groups;
  std::vector<std::uint32_t> pinned;     // pinned particles in the solver's order
  std::vector<std::uint32_t> pinGroupOf; // group of each

  Impl(TissueMap m, const SimulationOptions& o) : map(std::move(m)), cutter(map, o.cut) {
    body = map.body();
    if (o.physics)
      solver = std::make_unique<Solver>(body, *o.physics);
  }

  void installPins() {
    solver->setPinned(pinned);
    solver->setPinCallback([this](double t, std::vector<Eigen::Vector3d>& targets) {
      targets.resize(pinned.size());
      const BodyDef& b = solver->body();
      for (std::size_t i = 0; i < pinned.size(); ++i) {
        const PinGroup& g = groups[pinGroupOf[i]];
        targets[i] = b.restPositions[pinned[i]] + (g.offset ? g.offset(t) : Eigen::Vector3d::Zero());
      }
    });
  }

  /// Hands a cut's change to the solver; particles split off pinned ones join their groups.
  void applyChange(const CutChange& ch) {
    const std::size_t oldCount = body.particleCount();
    cutter.updateBody(body);
    if (!solver)
      return;
    TopologyChange tc;
    // A particle split off one created in this same cut starts where that one's source is.
    for (std::uint32_t src : ch.newParticleSource) {
      while (src >= oldCount)
        src = tc.newParticleSources[src - oldCount];
      tc.newParticleSources.push_back(src);
    }
    tc.changedCells = ch.changedCells;
    tc.removedCells = ch.removedCells;
    for (std::size_t k = 0; k < ch.newCells.size(); ++k)
      tc.newCells.push_back({ch.newCells[k], ch.newCellSource[k]});
    solver->applyTopologyChange(body, tc);
    if (pinned.empty())
      return;
    std::map<std::uint32_t, std::uint32_t> groupOf;
    for (std::size_t i = 0; i < pinned.size(); ++i)
      groupOf[pinned[i]] = pinGroupOf[i];
    for (std::size_t k = 0; k < tc.newParticleSources.size(); ++k) {
      const auto it = groupOf.find(tc.newParticleSources[k]);
      if (it == groupOf.end())
        continue;
      pinned.push_back(std::uint32_t(oldCount + k));
      pinGroupOf.push_back(it->second);
    }
    installPins();
  }
};

Simulation::Simulation(TissueMap map, const SimulationOptions& options)
    : impl_(std::make_unique<Impl>(std::move(map), options)) {}
Simulation::~Simulation() = default;

void Simulation::setPins(std::vector<PinGroup> groups) {
  Impl& I = *impl_;
  if (!I.solver)
    return;
  I.groups = std::move(groups);
  std::map<std::uint32_t, std::uint32_t> groupOf;
  const std::size_t np = I.body.particleCount();
  for (std::size_t g = 0; g < I.groups.size(); ++g)
    for (std::uint32_t p : I.groups[g].particles) {
      if (p >= np)
        throw InputError("pins: particle " + std::to_string(p) + " does not exist (" +
                         std::to_string(np) + " particles)");
      groupOf.emplace(p, std::uint32_t(g));
    }
  if (!groupOf.empty() && groupOf.size() == np)
    throw InputError("pins hold every particle; nothing could move. Pin only the borders");
  I.pinned.clear();
  I.pinGroupOf.clear();
  for (const auto& [p, g] : groupOf) {
    I.pinned.push_back(p);
    I.pinGroupOf.push_back(g);
  }
  I.installPins();
}

StepResult Simulation::step(double endTime, const std::vector<InstrumentMotion>& instruments) {
  Impl& I = *impl_;
  (void)endTime;
  StepResult r;
  std::vector<SweptTriangle> tris;
  for (const InstrumentMotion& m : instruments)
    for (std::size_t k = 0; k + 1 < m.poses.size(); ++k) {
      const EdgePose &a = m.poses[k], &b = m.poses[k + 1];
      tris.push_back({a.heel, a.tip, b.tip});
      tris.push_back({a.heel, b.tip, b.heel});
    }
  if (!tris.empty()) {
    const auto c0 = Clock::now();
    r.cut = I.cutter.cut(tris);
    r.cutMs = msSince(c0);
    r.touchedTissue = r.cut.topologyChanged() || r.cut.waitingCells > 0;
    if (r.cut.topologyChanged()) {
      const auto t0 = Clock::now();
      I.applyChange(r.cut);
      r.topologyMs = msSince(t0);
    }
  }
  if (I.solver) {
    const auto p0 = Clock::now();
    try {
      I.solver->step();
    } catch (const UnstableError& e) {
      r.unstable = e.what();
    }
    r.physicsMs = msSince(p0);
  }
  return r;
}

CutChange Simulation::excise(const std::vector<std::uint32_t>& cells) {
  Impl& I = *impl_;
  CutChange ch = I.cutter.exciseCells(cells);
  if (ch.topologyChanged())
    I.applyChange(ch);
  return ch;
}

const TissueMap& Simulation::map() const { return impl_->map; }
const Cutter& Simulation::cutter() const { return impl_->cutter; }
const Solver* Simulation::solver() const { return impl_->solver.get(); }
const std::vector<Eigen::Vector3d>& Simulation::positions() const {
  return impl_->solver ? impl_->solver->positions() : impl_->body.restPositions;
}

} // namespace incise::engine
