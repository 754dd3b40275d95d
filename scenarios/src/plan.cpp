#include "incise/scenarios/plan.h"

#include <algorithm>

namespace incise::scenarios {

const char* stageName(Stage s) {
  switch (s) {
  case Stage::Read: return "read";
  case Stage::Crop: return "crop";
  case Stage::Classify: return "classify";
  case Stage::Mesh: return "mesh";
  case Stage::Cut: return "cut";
  case Stage::Excise: return "excise";
  case Stage::Physics: return "physics";
  case Stage::Plasticity: return "plasticity";
  case Stage::Collision: return "collision";
  case Stage::Grasp: return "grasp";
  case Stage::Render: return "render";
  case Stage::Score: return "score";
  case Stage::Report: return "report";
  }
  return "?";
}

bool StagePlan::runs(Stage stage) const {
  for (const PlannedStage& s : stages)
    if (s.stage == stage)
      return s.run;
  return false;
}

StagePlan makePlan(const Scenario& sc) {
  StagePlan p;
  auto add = [&](Stage s, bool run, const char* reason) {
    p.stages.push_back({s, run, run ? std::string() : std::string(reason)});
  };
  const bool physics = sc.hasPhysics();
  add(Stage::Read, true, "");
  add(Stage::Crop, cropRegion(sc).has_value(), "volume.crop is none: the whole volume is used");
  add(Stage::Classify, true, "");
  add(Stage::Mesh, true, "");
  add(Stage::Cut, !sc.instruments.empty(), "no instruments");
  add(Stage::Excise, sc.cut.excise.has_value(), "no cut.excise section");
  add(Stage::Physics, physics, "no simulation.physics section: the tissue is rigid");
  add(Stage::Plasticity, physics && sc.hasPlasticity(),
      physics ? "no tissue has creep > 0" : "no physics");
  const bool contact = std::any_of(sc.instruments.begin(), sc.instruments.end(),
                                   [](const Instrument& i) { return i.contact.has_value(); });
  add(Stage::Collision, physics && contact,
      !contact ? "no instrument has a contact section: instruments only cut"
               : "no physics: rigid tissue is not pushed");
  const bool forceps = std::any_of(sc.instruments.begin(), sc.instruments.end(),
                                   [](const Instrument& i) { return i.grasp.has_value(); });
  add(Stage::Grasp, physics && forceps,
      !forceps ? "no forceps: nothing is grasped" : "no physics: rigid tissue cannot be lifted");
  add(Stage::Render, sc.hasRender(), "no render section: no GL context was created");
  add(Stage::Score, true, "");
  add(Stage::Report, true, "");
  return p;
}

} // namespace incise::scenarios
