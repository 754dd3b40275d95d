// The cut: what its accuracy costs, and how its per-step cost scales.
//
// BM_ErrorVsRunTime: the default scenario's straight 40 mm x 4 mm incision on the skin pad,
// without physics or render, at cell sizes 2, 1 and 0.5 mm in snap and split mode. Counters:
// the fidelity error (achieved cut against the blade's sweep, HD95 and mean, mm) against the
// wall time of the cut stage and of the whole run (s). The pad is cropped to the blade's reach
// plus 5 mm (volume.crop auto), so the lattice holds the part of the pad the cut can touch.
//
// BM_CutStepVsTissueSize: the same blade path (a 20 mm straight cut, 3 mm deep, in 80 steps)
// on slabs of 40, 80 and 160 mm square, meshed at 1 mm. Only the Cutter::cut calls are timed.
// The blade crosses the same cells on every slab, so the per-step time should stay flat; the
// counter ratio_to_40mm is the per-step time over the 40 mm slab's, measured in the same run.
#include <algorithm>
#include <cfloat>
#include <chrono>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <unistd.h>

#include <benchmark/benchmark.h>

#include "incise/engine/cutter.h"
#include "incise/engine/tissue_map.h"
#include "incise/scenarios/field_view.h"
#include "incise/scenarios/runner.h"
#include "incise/scenarios/scenario.h"
#include "incise/volumes/field.h"
#include "incise/volumes/phantom.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

fs::path benchDir() {
  static const fs::path dir = [] {
    fs::path d = fs::temp_directory_path() / ("incise-cut-bench-" + std::to_string(::getpid()));
    fs::create_directories(d);
    return d;
  }();
  return dir;
}

double number(const nlohmann::json& j) { return j.is_number() ? j.get<double>() : -1.0; }

// Arguments: cell size in 1/10 mm, cut mode (0 snap, 1 split).
void BM_ErrorVsRunTime(benchmark::State& state) {
  const double h = double(state.range(0)) / 10.0;
  const bool split = state.range(1) == 1;
  incise::scenarios::ParseOptions po;
  po.overrides = {"simulation.spacing_mm=" + std::to_string(h),
                  std::string("cut.mode=") + (split ? "split" : "snap"),
                  "simulation.physics=~",
                  "render=~",
                  "report.html=false",
                  "volume.crop=auto",
                  "volume.margin_mm=5"};
  const auto sc = incise::scenarios::parseScenarioFile(
      incise::scenarios::builtinScenarioDir() + "/default.yaml", po);
  nlohmann::json report;
  for (auto _ : state) {
    incise::scenarios::RunOptions ro;
    ro.outDir = (benchDir() / "run").string();
    ro.force = true;
    ro.progress = false;
    const auto t0 = Clock::now();
    report = incise::scenarios::toJson(incise::scenarios::runScenario(sc, ro).report);
    state.SetIterationTime(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  fs::remove_all(benchDir() / "run");
  const auto& fid = report["cut"]["fidelity"];
  state.counters["cell_mm"] = h;
  state.counters["hd95_mm"] = number(fid["hd95_mm"]);
  state.counters["mean_mm"] = number(fid["mean_mm"]);
  state.counters["hausdorff_mm"] = number(fid["hausdorff_mm"]);
  state.counters["cut_s"] = number(report["timing"]["stage_ms"]["cut"]) / 1000.0;
  state.counters["run_s"] = number(report["timing"]["wall_s"]);
  state.counters["cells"] = number(report["topology"]["cells"]);
  state.counters["score"] = number(report["score"]);
  state.SetLabel(split ? "split" : "snap");
}
BENCHMARK(BM_ErrorVsRunTime)
    ->ArgsProduct({{20, 10, 5}, {0, 1}})
    ->ArgNames({"cell_x10", "split"})
    ->UseManualTime()
    ->Iterations(1)
    ->Unit(benchmark::kSecond);

// Per-step cut time (ms) of the 40 mm slab, for the ratio counters.
std::map<int, double>& perStepReference() {
  static std::map<int, double> m;
  return m;
}

// Arguments: slab size along x and y (mm), cut mode (0 snap, 1 split).
void BM_CutStepVsTissueSize(benchmark::State& state) {
  const int size = int(state.range(0));
  const bool split = state.range(1) == 1;
  // A slab 6 mm thick (top face at z = 3) at 1 mm cells.
  const std::string spec = "phantom:slab?x=" + std::to_string(size) + "&y=" + std::to_string(size) +
                           "&z=6&spacing=1";
  const incise::volumes::Volume volume = incise::volumes::makePhantom(spec);
  incise::volumes::FieldOptions fo;
  fo.spacingMm = 1.0;
  const incise::volumes::SampledField field = incise::volumes::sampleField(volume, fo);
  const incise::engine::LatticeFieldView view = incise::scenarios::latticeView(field);
  incise::engine::MeshOptions mo;
  mo.iso = 500.0f;

  // The blade upright in the plane y = 0.3 (off the lattice planes, so split mode splits
  // cells), tip 3 mm under the top (z = 0), heel 20 mm above it, moving from x = -10 to 10.
  const int steps = 80;
  const double y = 0.3, tipZ = 0.0, heelZ = 20.0, x0 = -10.0, x1 = 10.0;
  std::vector<std::vector<incise::engine::SweptTriangle>> perStep(steps);
  for (int s = 0; s < steps; ++s) {
    const double xa = x0 + (x1 - x0) * s / steps, xb = x0 + (x1 - x0) * (s + 1) / steps;
    const Eigen::Vector3d heel0(xa, y, heelZ), tip0(xa, y, tipZ), tip1(xb, y, tipZ), heel1(xb, y, heelZ);
    perStep[s] = {{heel0, tip0, tip1}, {heel0, tip1, heel1}};
  }

  std::vector<double> stepMs;
  std::size_t cells = 0, dissociated = 0;
  for (auto _ : state) {
    incise::engine::TissueMap map = incise::engine::TissueMap::fromLattice(view, mo);
    cells = map.cellCount();
    incise::engine::CutSettings cs;
    cs.mode = split ? incise::engine::CutMode::Split : incise::engine::CutMode::Snap;
    incise::engine::Cutter cutter(map, cs);
    stepMs.clear();
    dissociated = 0;
    double total = 0;
    for (const auto& tris : perStep) {
      const auto t0 = Clock::now();
      const incise::engine::CutChange change = cutter.cut(tris);
      const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      stepMs.push_back(ms);
      total += ms;
      dissociated += change.dissociatedFaces;
    }
    state.SetIterationTime(total / 1000.0);
  }
  std::vector<double> sorted = stepMs;
  std::sort(sorted.begin(), sorted.end());
  double mean = 0;
  for (double v : stepMs)
    mean += v / double(stepMs.size());
  const double median = sorted[sorted.size() / 2];
  state.counters["cells"] = double(cells);
  state.counters["dissociated_faces"] = double(dissociated);
  state.counters["step_ms_mean"] = mean;
  state.counters["step_ms_median"] = median;
  state.counters["step_ms_max"] = sorted.back();
  if (size == 40)
    perStepReference()[int(split)] = median;
  const auto ref = perStepReference().find(int(split));
  if (ref != perStepReference().end() && ref->second > 0)
    state.counters["ratio_to_40mm"] = median / ref->second;
  state.SetLabel(split ? "split" : "snap");
}
BENCHMARK(BM_CutStepVsTissueSize)
    ->ArgsProduct({{40, 80, 160}, {0, 1}})
    ->ArgNames({"size_mm", "split"})
    ->UseManualTime()
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

} // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv))
    return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  std::error_code ec;
  fs::remove_all(benchDir(), ec);
  return 0;
}
