// Stage planning: decided once from the scenario, with a reason for each stage left out.
#include "incise/scenarios/plan.h"

#include <gtest/gtest.h>

using namespace incise::scenarios;

namespace {

Scenario builtin(const std::vector<std::string>& overrides) {
  ParseOptions po;
  po.overrides = overrides;
  return parseScenarioFile(builtinScenarioDir() + "/default.yaml", po);
}

const PlannedStage& find(const StagePlan& p, Stage s) {
  for (const PlannedStage& e : p.stages)
    if (e.stage == s)
      return e;
  throw std::runtime_error("stage missing");
}

} // namespace

TEST(StagePlan, EveryStageIsListedOnceInOrder) {
  const StagePlan p = makePlan(builtin({}));
  ASSERT_EQ(p.stages.size(), 13u);
  for (std::size_t i = 0; i < p.stages.size(); ++i)
    EXPECT_EQ(int(p.stages[i].stage), int(i));
  for (const PlannedStage& s : p.stages)
    EXPECT_EQ(s.run, s.reason.empty()) << stageName(s.stage);
}

TEST(StagePlan, NoPhysicsLeavesOutPhysicsAndPlasticity) {
  const StagePlan p = makePlan(builtin({"simulation.physics=~"}));
  EXPECT_FALSE(p.runs(Stage::Physics));
  EXPECT_FALSE(p.runs(Stage::Plasticity));
  EXPECT_NE(find(p, Stage::Physics).reason.find("rigid"), std::string::npos);
}

TEST(StagePlan, NoRenderSectionLeavesOutRender) {
  const StagePlan with = makePlan(builtin({}));
  const StagePlan without = makePlan(builtin({"render=~"}));
  EXPECT_TRUE(with.runs(Stage::Render));
  EXPECT_FALSE(without.runs(Stage::Render));
  EXPECT_NE(find(without, Stage::Render).reason.find("GL"), std::string::npos);
}

TEST(StagePlan, NoInstrumentsLeavesOutTheCut) {
  Scenario sc = builtin({});
  sc.instruments.clear(); // a meshing-only scene, as a program may build one
  const StagePlan p = makePlan(sc);
  EXPECT_FALSE(p.runs(Stage::Cut));
  EXPECT_TRUE(p.runs(Stage::Mesh));
}

TEST(StagePlan, CreepTurnsPlasticityOn) {
  const StagePlan p = makePlan(builtin({"tissues[2].material.plasticity.creep=0.1"}));
  EXPECT_TRUE(p.runs(Stage::Physics));
  EXPECT_TRUE(p.runs(Stage::Plasticity));
}

TEST(StagePlan, CollisionRunsOnlyWithAContactBodyAndPhysics) {
  const StagePlan plain = makePlan(builtin({}));
  const PlannedStage& none = find(plain, Stage::Collision);
  EXPECT_FALSE(none.run);
  EXPECT_NE(none.reason.find("no instrument has a contact section"), std::string::npos) << none.reason;
  const std::string body = "instruments[0].contact.body=[[-20, 0], [0, 6]]";
  EXPECT_TRUE(makePlan(builtin({body})).runs(Stage::Collision));
  const StagePlan still = makePlan(builtin({body, "simulation.physics=~"}));
  const PlannedStage& rigid = find(still, Stage::Collision);
  EXPECT_FALSE(rigid.run);
  EXPECT_NE(rigid.reason.find("rigid"), std::string::npos) << rigid.reason;
}
