// The typed report: its one JSON writer, the step-time statistics and the HTML page.
#include "incise/scenarios/report.h"

#include <gtest/gtest.h>

using namespace incise::scenarios;

namespace {

RunReport sampleReport() {
  RunReport r;
  r.scenario = {"pad", "a test", "pad.yaml", "phantom:skin-pad"};
  r.volume.dims = {10, 20, 30};
  r.volume.cellSizeMm = 1.5;
  r.volume.cropMm = std::array<double, 6>{0, 1, 2, 3, 4, 5};
  r.score = 87.5;
  r.cut.splitCells = 12;
  r.cut.fidelity = SurfaceDistance{};
  r.cut.fidelity->hd95Mm = 0.25;
  r.topology.massG = 2.0;
  r.topology.massInitialG = 1.0;
  StabilitySection st;
  st.counters.invertedClusters = 3;
  st.stopped = StabilitySection::Stopped{7, "NaN", "", 0.0, 0.0, ""};
  r.stability = st;
  r.stages = {{"read", true, ""}, {"render", false, "no render section"}};
  r.timing.stepMs = {1, 2, 3, 100, 4};
  r.timing.stepCut = {0, 0, 0, 1, 0};
  r.timing.stageMs["read"] = 12.5;
  r.warnings = {"careful"};
  return r;
}

} // namespace

TEST(RunReport, JsonHoldsEverySectionUnderItsDocumentedKeys) {
  const nlohmann::json j = toJson(sampleReport());
  EXPECT_EQ(j["schema_version"], kReportSchemaVersion);
  EXPECT_EQ(j["scenario"]["file"], "pad.yaml");
  EXPECT_EQ(j["volume"]["dims"], nlohmann::json({10, 20, 30}));
  EXPECT_EQ(j["volume"]["crop_mm"].size(), 6u);
  EXPECT_DOUBLE_EQ(j["score"].get<double>(), 87.5);
  EXPECT_TRUE(j.contains("score_formula"));
  EXPECT_EQ(j["cut"]["split_cells"], 12);
  EXPECT_DOUBLE_EQ(j["cut"]["fidelity"]["hd95_mm"].get<double>(), 0.25);
  EXPECT_FALSE(j["cut"].contains("accuracy"));
  EXPECT_DOUBLE_EQ(j["topology"]["mass_relative_change"].get<double>(), 1.0);
  EXPECT_EQ(j["stability"]["inverted_clusters"], 3);
  EXPECT_EQ(j["stability"]["stopped"]["step"], 7);
  EXPECT_FALSE(j["stability"]["stopped"].contains("check")); // the solver gave up: no check
  EXPECT_TRUE(j["stable"].get<bool>());
  EXPECT_FALSE(j.contains("render"));
  EXPECT_FALSE(j.contains("excision"));
  ASSERT_EQ(j["stages"].size(), 2u);
  EXPECT_FALSE(j["stages"][0].contains("reason"));
  EXPECT_EQ(j["stages"][1]["reason"], "no render section");
  EXPECT_DOUBLE_EQ(j["timing"]["stage_ms"]["read"].get<double>(), 12.5);
  EXPECT_EQ(j["timing"]["step_ms"].size(), 5u);
  EXPECT_EQ(j["timing"]["step_cut"].size(), 5u);
  EXPECT_EQ(j["timing"]["cut_steps"], 1);
  EXPECT_EQ(j["warnings"][0], "careful");
}

TEST(RunReport, NoScoreIsNullAndHasNoFormula) {
  RunReport r = sampleReport();
  r.score.reset();
  const nlohmann::json j = toJson(r);
  EXPECT_TRUE(j["score"].is_null());
  EXPECT_FALSE(j.contains("score_formula"));
}

TEST(StepTimeStats, SeparatesCutStepsFromPlainOnes) {
  const StepTimeStats s = stepTimeStats(sampleReport().timing);
  EXPECT_EQ(s.cutSteps, 1u);
  EXPECT_EQ(s.plainSteps, 4u);
  EXPECT_DOUBLE_EQ(s.p99Cut, 100.0);
  EXPECT_DOUBLE_EQ(s.p99Plain, 4.0);
  EXPECT_DOUBLE_EQ(s.p99, 100.0);
  EXPECT_DOUBLE_EQ(s.p50, 3.0);
}

TEST(StepTimeStats, EmptyTimingGivesZeros) {
  const StepTimeStats s = stepTimeStats(TimingSection{});
  EXPECT_EQ(s.cutSteps + s.plainSteps, 0u);
  EXPECT_EQ(s.p99, 0.0);
}

TEST(RunReport, AnImplausibleRunIsMarkedUnstableWithItsCheck) {
  RunReport r = sampleReport();
  r.completeness.complete = false;
  r.completeness.stable = false;
  r.stability->stopped = StabilitySection::Stopped{7, "implausible physics after step 7", "displacement",
                                                   0.8, 0.5, "lower simulation.dt"};
  r.stability->plausibility = {{"displacement", 0.8, 0.5, 7}, {"inverted_share", 0.01, 0.05, 3}};
  const nlohmann::json j = toJson(r);
  EXPECT_FALSE(j["complete"].get<bool>());
  EXPECT_FALSE(j["stable"].get<bool>());
  EXPECT_FALSE(j.contains("stopped_by")); // no signal
  const auto& stop = j["stability"]["stopped"];
  EXPECT_EQ(stop["check"], "displacement");
  EXPECT_DOUBLE_EQ(stop["value"].get<double>(), 0.8);
  EXPECT_DOUBLE_EQ(stop["limit"].get<double>(), 0.5);
  EXPECT_EQ(stop["fix"], "lower simulation.dt");
  EXPECT_DOUBLE_EQ(j["stability"]["plausibility"]["inverted_share"]["limit"].get<double>(), 0.05);
  EXPECT_EQ(j["stability"]["plausibility"]["displacement"]["step"], 7);
  const std::string html = reportHtml(r, "/nonexistent");
  EXPECT_NE(html.find("Unstable run"), std::string::npos);
  EXPECT_NE(html.find("implausible physics after step 7"), std::string::npos);
  EXPECT_EQ(html.find("Incomplete run"), std::string::npos);
}

TEST(ReportHtml, ShowsTheStructsFiguresAndEscapesText) {
  RunReport r = sampleReport();
  r.warnings = {"<script>"};
  const std::string html = reportHtml(r, "/nonexistent");
  EXPECT_NE(html.find("87.5"), std::string::npos);              // the score
  EXPECT_NE(html.find("stopped at step"), std::string::npos);   // the stability stop
  EXPECT_NE(html.find("no render section"), std::string::npos); // a skipped stage's reason
  EXPECT_NE(html.find("&lt;script&gt;"), std::string::npos);
  EXPECT_EQ(html.find("<script>"), std::string::npos);
}
