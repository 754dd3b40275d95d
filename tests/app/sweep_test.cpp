// `incise sweep` and `incise sweep-merge` end to end, on a small slab cut with physics.
#include <string>

#include <gtest/gtest.h>

#include "app_test_util.h"

using namespace incise::apptest;

namespace {

fs::path slabScenario(const fs::path& dir) {
  SlabCut cut;
  cut.physics = true;
  cut.cutDepth = 3.3; // off the lattice at both cell sizes
  cut.plannedDepth = 3.3;
  return cut.write(dir / "slab.yaml");
}

/// A sweep.json row without what depends on timing.
nlohmann::json untimed(nlohmann::json row) {
  for (const char* k : {"wall_s", "cpu_s", "peak_mb", "pareto"}) row.erase(k);
  if (row["own"].is_object())
    for (const char* k : {"cut_ms_per_step", "step_ms_p50", "physics_ms"}) row["own"].erase(k);
  return row;
}

} // namespace

TEST(SweepCommand, FinerCellsComeCloserAndEveryRunIsARow) {
  const fs::path dir = testDir();
  const fs::path scenario = slabScenario(dir);
  const auto r = runIncise("sweep " + shellQuote(scenario.string()) +
                               " --vary simulation.spacing_mm=2,1 --vary cut.mode=split,snap --jobs 2 --out " +
                               shellQuote((dir / "sw").string()),
                           dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const nlohmann::json sweep = readJson(dir / "sw" / "sweep.json");
  const auto& rows = sweep["rows"];
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(sweep["reference"], "run-0002"); // 1 mm, split
  for (std::size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i]["id"], "run-000" + std::to_string(i));
    EXPECT_EQ(rows[i]["status"], "ok") << rows[i]["reason"];
    EXPECT_GT(rows[i]["cpu_s"].get<double>(), 0.0);
    EXPECT_GT(rows[i]["peak_mb"].get<double>(), 1.0);
  }
  EXPECT_EQ(rows[0]["values"]["simulation.spacing_mm"], "2");
  EXPECT_EQ(rows[1]["values"]["cut.mode"], "snap");
  // The coarse runs differ from the reference; the reference does not differ from itself.
  EXPECT_LT(rows[2]["vs_reference"]["surface_mean_mm"].get<double>(), 1e-9);
  EXPECT_EQ(rows[2]["vs_reference"]["displacement_rms_mm"].get<double>(), 0.0);
  EXPECT_GT(rows[0]["vs_reference"]["surface_mean_mm"].get<double>(), 0.0);
  EXPECT_GT(rows[0]["vs_reference"]["displacement_rms_mm"].get<double>(), 0.0);
  // Finer cells, a snapped cut closer to the blade; a split cut follows it at either size.
  auto hd95 = [&](std::size_t i) { return rows[i]["own"]["fidelity_hd95_mm"].get<double>(); };
  EXPECT_LT(hd95(3), hd95(1));
  EXPECT_LT(hd95(0), hd95(1));
  EXPECT_LT(hd95(2), hd95(3));
  EXPECT_FALSE(sweep["recommendation"]["text"].get<std::string>().empty());
  const std::string csv = readText(dir / "sw" / "sweep.csv");
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), 5);
  EXPECT_NE(readText(dir / "sw" / "sweep.html").find("<svg"), std::string::npos);
  EXPECT_TRUE(leftovers(dir / "sw").empty());
}

TEST(SweepCommand, ThreeShardsMergedEqualOneSweep) {
  const fs::path dir = testDir();
  const std::string scenario = shellQuote(slabScenario(dir).string());
  const std::string vary = " --vary simulation.spacing_mm=2,1.75,1.5 --set simulation.steps=6";
  ASSERT_EQ(runIncise("sweep " + scenario + vary + " --out " + shellQuote((dir / "one").string()), dir).exitCode, 0);
  std::string shards;
  for (int i = 0; i < 3; ++i) {
    const fs::path out = dir / ("shard" + std::to_string(i));
    const auto r = runIncise("sweep " + scenario + vary + " --shard " + std::to_string(i) + "/3 --out " +
                                 shellQuote(out.string()),
                             dir);
    ASSERT_EQ(r.exitCode, 0) << r.err;
    EXPECT_FALSE(fs::exists(out / "sweep.json")); // a shard only runs
    shards += " " + shellQuote(out.string());
  }
  const auto m = runIncise("sweep-merge" + shards + " --out " + shellQuote((dir / "merged").string()), dir);
  ASSERT_EQ(m.exitCode, 0) << m.err;
  const nlohmann::json a = readJson(dir / "one" / "sweep.json"), b = readJson(dir / "merged" / "sweep.json");
  ASSERT_EQ(a["rows"].size(), 3u);
  ASSERT_EQ(b["rows"].size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_EQ(untimed(a["rows"][i]), untimed(b["rows"][i])) << i;
  EXPECT_EQ(a["reference"], b["reference"]);
  // Shards of another sweep, or too few shards, are refused and nothing is written.
  const auto other = runIncise("sweep " + scenario + " --vary simulation.spacing_mm=2,1 --set simulation.steps=6 --shard 0/2 --out " +
                                   shellQuote((dir / "other").string()),
                               dir);
  ASSERT_EQ(other.exitCode, 0) << other.err;
  EXPECT_EQ(runIncise("sweep-merge " + shellQuote((dir / "shard0").string()) + " " + shellQuote((dir / "other").string()) +
                          " --out " + shellQuote((dir / "bad").string()),
                      dir)
                .exitCode,
            2);
  EXPECT_EQ(runIncise("sweep-merge " + shellQuote((dir / "shard0").string()) + " --out " + shellQuote((dir / "bad").string()), dir)
                .exitCode,
            2);
  EXPECT_FALSE(fs::exists(dir / "bad"));
}

TEST(SweepCommand, BadInputExitsTwoAndWritesNothing) {
  const fs::path dir = testDir();
  const std::string scenario = shellQuote(slabScenario(dir).string());
  const std::string out = " --out " + shellQuote((dir / "sw").string());
  for (const std::string& args : {std::string(" --vary simulation.spacingmm=1,2"), std::string(" --vary simulation.spacing_mm=1,big"),
                                  std::string(" --vary simulation.spacing_mm="), std::string(" --vary cut.mode=split --reference cut.mode=snap"),
                                  std::string(" --vary simulation.spacing_mm=2,1 --shard 2/2"),
                                  std::string(" --vary simulation.spacing_mm=2,1 --shard 2"), std::string(" --vary threads=0"),
                                  std::string(" --vary simulation.spacing_mm=2 --jobs 0")}) {
    const auto r = runIncise("sweep " + scenario + args + out, dir);
    EXPECT_EQ(r.exitCode, 2) << args << ": " << r.err;
    EXPECT_NE(r.err.find("error:"), std::string::npos) << args;
    EXPECT_FALSE(fs::exists(dir / "sw")) << args;
  }
  const auto dry = runIncise("sweep " + scenario + " --vary simulation.spacing_mm=2,1 --dry-run" + out, dir);
  EXPECT_EQ(dry.exitCode, 0) << dry.err;
  EXPECT_NE(dry.out.find("run-0001 (reference)"), std::string::npos) << dry.out;
  EXPECT_FALSE(fs::exists(dir / "sw"));
}

TEST(SweepCommand, ScalpMriAtTwoCellSizesAndBothModesRunsEveryPoint) {
  // Real anatomy (the MRI head of mricron-data): once, a sliver cell left a split particle a
  // round-off below zero mass at 1.5 mm and the run stopped with exit 2.
  const fs::path dir = testDir();
  const auto r = runIncise("sweep " + shellQuote(std::string(INCISE_ASSETS) + "/scenarios/scalp-mri.yaml") +
                               " --vary simulation.spacing_mm=1.5,1 --vary cut.mode=split,snap --set render=null --jobs 2 --out " +
                               shellQuote((dir / "sw").string()),
                           dir);
  ASSERT_EQ(r.exitCode, 0) << r.err;
  const nlohmann::json sweep = readJson(dir / "sw" / "sweep.json");
  for (const auto& row : sweep["rows"]) {
    EXPECT_EQ(row["status"], "ok") << row["id"] << ": " << row["reason"];
    if (row["values"]["cut.mode"] == "split") {
      EXPECT_GE(row["own"]["score"].get<double>(), 97.0) << row["id"];
    }
  }
}
