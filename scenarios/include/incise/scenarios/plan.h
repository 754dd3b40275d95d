// The stages a scenario needs, decided once before anything runs. The run executes the plan:
// a stage that the plan leaves out never starts (no solver without physics, no GL context
// without a render section), and the report's `stages` is the plan as executed.
#pragma once

#include <string>
#include <vector>

#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

enum class Stage {
  Read, Crop, Classify, Mesh, Cut, Excise, Physics, Plasticity, Collision, Grasp, Render, Score, Report
};

/// The name of a stage in the report ("read", "crop", ...).
const char* stageName(Stage stage);

/// One stage: whether it runs and, when it does not, why.
struct PlannedStage {
  Stage stage = Stage::Read;
  bool run = false;
  std::string reason; ///< empty when the stage runs
};

/// Every stage in execution order.
struct StagePlan {
  std::vector<PlannedStage> stages;
  bool runs(Stage stage) const;
};

/// Decides the stages of @p scenario.
StagePlan makePlan(const Scenario& scenario);

} // namespace incise::scenarios
