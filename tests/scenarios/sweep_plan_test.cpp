// Sweep planning: option parsing, the product's order, the reference point and the checks
// made before anything runs.
#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "incise/scenarios/scenario.h"
#include "incise/scenarios/sweep.h"

using namespace incise::scenarios;
using incise::InputError;

namespace {

SweepSpec twoAxes() {
  SweepSpec s;
  s.scenario = builtinScenarioDir() + "/default.yaml";
  s.axes = {parseSweepAxis("simulation.spacing_mm=2,1,0.5"), parseSweepAxis("cut.mode=snap,split")};
  return s;
}

} // namespace

TEST(SweepPlan, TheProductRunsTheFirstAxisSlowest) {
  const auto points = sweepPoints(twoAxes());
  ASSERT_EQ(points.size(), 6u);
  EXPECT_EQ(points[0].values[0].second, "2");
  EXPECT_EQ(points[0].values[1].second, "snap");
  EXPECT_EQ(points[1].values[1].second, "split");
  EXPECT_EQ(points[5].values[0].second, "0.5");
  EXPECT_EQ(points[5].id, "run-0005");
}

TEST(SweepPlan, TheDefaultReferenceIsTheFinestPoint) {
  SweepSpec s = twoAxes();
  const auto points = sweepPoints(s);
  EXPECT_EQ(referencePoint(s, points), 5u); // 0.5 mm, split
  s.axes = {parseSweepAxis("simulation.substeps=8,2,4"), parseSweepAxis("simulation.dt=0.01,0.02")};
  EXPECT_EQ(referencePoint(s, sweepPoints(s)), 0u); // 8 substeps, dt 0.01
  s.reference = parseSweepReference("simulation.substeps=2,simulation.dt=0.02");
  EXPECT_EQ(referencePoint(s, sweepPoints(s)), 3u);
}

TEST(SweepPlan, BadOptionsNameTheProblem) {
  EXPECT_THROW(parseSweepAxis("simulation.dt"), InputError);
  EXPECT_THROW(parseSweepAxis("simulation.dt="), InputError);
  EXPECT_THROW(parseSweepAxis("simulation.dt=0.1,,0.2"), InputError);
  EXPECT_THROW(parseSweepAxis("simulation.dt=0.1,0.1"), InputError);
  EXPECT_THROW(parseSweepReference("simulation.dt"), InputError);
  EXPECT_THROW(parseShard("3/3"), InputError);
  EXPECT_THROW(parseShard("a/3"), InputError);
  EXPECT_EQ(parseShard("1/3"), (std::pair<std::size_t, std::size_t>{1, 3}));
  SweepSpec s = twoAxes();
  s.reference = parseSweepReference("simulation.spacing_mm=0.25");
  EXPECT_THROW(referencePoint(s, sweepPoints(s)), InputError);
  s.reference = parseSweepReference("simulation.dt=0.1");
  EXPECT_THROW(referencePoint(s, sweepPoints(s)), InputError);
  s = twoAxes();
  s.axes.push_back(parseSweepAxis("cut.mode=split"));
  EXPECT_THROW(sweepPoints(s), InputError);
}

TEST(SweepPlan, TheShardIndexComesFromTheBatchEngine) {
  ::setenv("JOB_COMPLETION_INDEX", "2", 1);
  EXPECT_EQ(parseShard("4"), (std::pair<std::size_t, std::size_t>{2, 4}));
  ::setenv("SLURM_ARRAY_TASK_ID", "1", 1);
  EXPECT_EQ(parseShard("4"), (std::pair<std::size_t, std::size_t>{1, 4}));
  ::unsetenv("SLURM_ARRAY_TASK_ID");
  ::unsetenv("JOB_COMPLETION_INDEX");
  EXPECT_THROW(parseShard("4"), InputError);
}

TEST(SweepPlan, EveryPointIsCheckedBeforeAnythingRuns) {
  SweepSpec s = twoAxes();
  EXPECT_NO_THROW(checkSweep(s, sweepPoints(s)));
  s.axes.push_back(parseSweepAxis("simulation.spacingmm=1"));
  try {
    checkSweep(s, sweepPoints(s));
    FAIL() << "an unknown key was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("spacingmm"), std::string::npos) << e.what();
  }
  s = twoAxes();
  s.axes[0] = parseSweepAxis("simulation.spacing_mm=1,fine");
  EXPECT_THROW(checkSweep(s, sweepPoints(s)), InputError);
  s = twoAxes();
  s.axes.push_back(parseSweepAxis("threads=0"));
  EXPECT_THROW(checkSweep(s, sweepPoints(s)), InputError);
}
