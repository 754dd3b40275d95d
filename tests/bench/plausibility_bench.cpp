// The stiff and extreme matrix on the built-in scenarios, without rendering:
//   BM_Plausibility/case: each case runs the whole scenario once (incise run with the --set
//   edits named in kCases) and must end either stable and plausible (exit 0, every
//   plausibility check within its limit) or with exit 3 and a report marked unstable. The
//   benchmark fails (SkipWithError) on any other outcome.
//   Counters: exit (0 or 3), steps (steps done), peak of each check over its limit
//   (displacement, inverted_share, speed_limit_share, energy_gain; above 1 means failed),
//   inverted (inverted fits over the run), fits, speed_hits, score (-1: none).
// One run per case; the seconds are wall time on whatever the machine is doing.
#include <filesystem>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "incise/scenarios/runner.h"

namespace {

namespace fs = std::filesystem;
using namespace incise::scenarios;

struct Case {
  const char* name;
  const char* scenario; ///< built-in scenario file
  std::vector<std::string> overrides;
};

const std::vector<Case> kCases = {
    {"default", "default.yaml", {}},
    {"dt_1/15_one_substep", "default.yaml",
     {"simulation.dt=0.0666666666666667", "simulation.substeps=1", "simulation.steps=90"}},
    {"dt_0.1_gravity_x100", "default.yaml",
     {"simulation.dt=0.1", "simulation.gravity=[0, 0, -981000]", "simulation.steps=60"}},
    {"plastic_max_1.5", "default.yaml",
     {"tissues[1].material.plasticity={yield: 0, creep: 480, max: 1.5}",
      "tissues[2].material.plasticity={yield: 0, creep: 480, max: 1.5}"}},
    {"curved", "curved.yaml", {}},
    {"curved_4_iterations_4mm_clusters", "curved.yaml",
     {"simulation.substeps=1", "simulation.iterations=4", "simulation.physics.cluster_radius_mm=4"}},
    {"excision", "excision.yaml", {}},
    {"excision_4_iterations_4mm_clusters", "excision.yaml",
     {"simulation.substeps=1", "simulation.iterations=4", "simulation.physics.cluster_radius_mm=4"}},
};

void BM_Plausibility(benchmark::State& state) {
  const Case& c = kCases[static_cast<std::size_t>(state.range(0))];
  state.SetLabel(c.name);
  ParseOptions po;
  po.overrides = c.overrides;
  po.overrides.push_back("render=~");
  const Scenario sc = parseScenarioFile(builtinScenarioDir() + "/" + c.scenario, po);
  RunOptions ro;
  ro.outDir = (fs::temp_directory_path() / ("incise_plausibility_bench_" + std::to_string(state.range(0)))).string();
  ro.force = true;
  ro.progress = false;
  RunResult result;
  for (auto _ : state) result = runScenario(sc, ro);
  fs::remove_all(ro.outDir);
  const RunReport& r = result.report;
  if (!r.stability) {
    state.SkipWithError("no physics ran");
    return;
  }
  const StabilitySection& st = *r.stability;
  bool anyOver = false;
  for (const StabilitySection::Check& k : st.plausibility) {
    state.counters[k.name] = k.value / k.limit;
    anyOver = anyOver || k.value > k.limit;
  }
  const bool consistent = result.exitCode == 0
                              ? r.completeness.stable && r.completeness.complete && !anyOver
                              : result.exitCode == 3 && !r.completeness.stable && st.stopped;
  state.counters["exit"] = result.exitCode;
  state.counters["steps"] = static_cast<double>(r.completeness.stepsDone);
  state.counters["inverted"] = static_cast<double>(st.counters.invertedClusters);
  state.counters["fits"] = static_cast<double>(st.counters.clusterFits);
  state.counters["speed_hits"] = static_cast<double>(st.counters.speedLimitHits);
  state.counters["score"] = r.score ? *r.score : -1.0;
  if (!consistent) state.SkipWithError("neither stable and plausible nor exit 3 with an unstable report");
}

void cases(benchmark::internal::Benchmark* b) {
  for (std::size_t k = 0; k < kCases.size(); ++k) b->Arg(static_cast<long>(k));
}
BENCHMARK(BM_Plausibility)->Apply(cases)->Iterations(1)->Unit(benchmark::kSecond)->UseRealTime();

} // namespace

BENCHMARK_MAIN();
