// Forceps grasps and the forces instruments apply (holding.h).
#include "holding.h"

#include <algorithm>
#include <cstdio>

#include "incise/base/error.h"

namespace incise::scenarios {

namespace {

/// The name of the pin group that forceps @p name hold.
std::string graspGroup(const std::string& name) { return "grasp:" + name; }

std::string seconds(double t) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g s", t);
  return buf;
}

constexpr double kMicroNewton = 1e-6; // the engine's g mm/s^2 in N

} // namespace

engine::ObstaclePose instrumentBoxPose(const Instrument& ins, const Eigen::Vector2d& lo, const Eigen::Vector2d& hi,
                                       double t) {
  const auto [ref, frame] = ins.trajectory.frameAt(t);
  const Eigen::Vector2d mid = 0.5 * (lo + hi);
  engine::ObstaclePose pose;
  pose.centre = ref + mid.x() * frame.col(0) + mid.y() * frame.col(1);
  pose.axes = frame;
  return pose;
}

Eigen::Vector3d instrumentBoxHalfExtents(const Eigen::Vector2d& lo, const Eigen::Vector2d& hi, double depthMm) {
  return {0.5 * (hi.x() - lo.x()), 0.5 * (hi.y() - lo.y()), 0.5 * depthMm};
}

Holding::Holding(const Scenario& sc) : sc_(sc) {
  std::size_t obstacles = 0;
  for (std::size_t i = 0; i < sc.instruments.size(); ++i) {
    const Instrument& ins = sc.instruments[i];
    if (!ins.contact && !ins.grasp)
      continue;
    Held h;
    h.instrument = i;
    if (ins.contact)
      h.obstacle = obstacles++;
    h.section.name = ins.name;
    h.section.type = ins.type;
    held_.push_back(std::move(h));
  }
}

void Holding::beforeStep(engine::Simulation& sim, double ta, double tb, RunReport& report) {
  for (Held& h : held_) {
    const Instrument& ins = sc_.instruments[h.instrument];
    if (!ins.grasp || !sim.solver())
      continue;
    const GraspDef& g = *ins.grasp;
    const bool open = h.grasping && g.openS && *g.openS < tb;
    const bool close = !h.grasping && !h.section.closedAtS && g.closeS < tb;
    if (!open && !close)
      continue;
    std::vector<engine::PinGroup> groups = sim.pins();
    if (open) {
      groups.erase(std::remove_if(groups.begin(), groups.end(),
                                  [&](const engine::PinGroup& p) { return p.name == graspGroup(ins.name); }),
                   groups.end());
      h.grasping = false;
      h.section.openedAtS = tb;
    } else {
      // The particles between the jaws where the tissue is now, each anchored in the jaws'
      // frame at the step's start.
      const engine::ObstaclePose pose = instrumentBoxPose(ins, g.lo, g.hi, ta);
      const Eigen::Vector3d half = instrumentBoxHalfExtents(g.lo, g.hi, g.depthMm);
      engine::PinGroup grasp;
      grasp.name = graspGroup(ins.name);
      const std::vector<Eigen::Vector3d>& x = sim.positions();
      const std::vector<double>& masses = sim.map().body().masses;
      for (std::uint32_t p = 0; p < x.size(); ++p) {
        const Eigen::Vector3d local = pose.axes.transpose() * (x[p] - pose.centre);
        if (masses[p] > 0.0 && (local.cwiseAbs() - half).maxCoeff() <= 0.0) {
          grasp.particles.push_back(p);
          grasp.anchors.push_back(local);
        }
      }
      h.section.closedAtS = tb;
      h.section.graspedParticles = grasp.particles.size();
      if (grasp.particles.empty()) {
        report.warnings.push_back(ins.name + " (forceps) closed at t = " + seconds(tb) +
                                  " on no tissue: move its trajectory or grasp.jaws onto the tissue");
        continue;
      }
      const Instrument* inst = &ins;
      const GraspDef* def = &g;
      grasp.frame = [inst, def](double t) { return instrumentBoxPose(*inst, def->lo, def->hi, t); };
      groups.push_back(std::move(grasp));
      h.grasping = true;
    }
    try {
      sim.setPins(std::move(groups));
    } catch (const InputError&) { // the jaws and the pins would hold every particle
      report.warnings.push_back(ins.name + " (forceps) closed at t = " + seconds(tb) +
                                " on all the tissue that is not pinned; nothing would move, so it holds nothing: "
                                "make grasp.jaws smaller");
      h.grasping = false;
      h.section.graspedParticles = 0;
    }
  }
}

void Holding::afterStep(const engine::Simulation& sim, const engine::StepResult& step, double tb) {
  if (!sim.solver())
    return;
  for (Held& h : held_) {
    Eigen::Vector3d f = Eigen::Vector3d::Zero();
    if (h.obstacle && *h.obstacle < step.obstacleForces.size())
      f += step.obstacleForces[*h.obstacle];
    if (h.grasping) {
      const std::string name = graspGroup(sc_.instruments[h.instrument].name);
      const std::vector<engine::PinGroup>& groups = sim.pins();
      for (std::size_t k = 0; k < groups.size() && k < step.pinForces.size(); ++k)
        if (groups[k].name == name)
          f += step.pinForces[k];
    }
    f *= kMicroNewton;
    h.section.timeS.push_back(tb);
    h.section.forceN.push_back({f.x(), f.y(), f.z()});
  }
}

std::vector<InstrumentForceSection> Holding::sections() const {
  std::vector<InstrumentForceSection> out;
  for (const Held& h : held_) {
    InstrumentForceSection s = h.section;
    double sum = 0;
    for (std::size_t k = 0; k < s.forceN.size(); ++k) {
      const double n = Eigen::Vector3d(s.forceN[k][0], s.forceN[k][1], s.forceN[k][2]).norm();
      sum += n;
      if (n > s.peakN) {
        s.peakN = n;
        s.peakAtS = s.timeS[k];
      }
    }
    s.meanN = s.forceN.empty() ? 0.0 : sum / double(s.forceN.size());
    out.push_back(std::move(s));
  }
  return out;
}

} // namespace incise::scenarios
