// The solver's topology update after a cut: incremental against a whole-body rebuild.
//
// BM_TopologyUpdate/<cells along x>: a slab of 1 mm cells (44 x 28 x 14 cells, about 20k
// particles, or 88 x 56 x 28, about 147k particles) cut by a vertical blade 3 mm deep that
// advances 1 mm per step along y, each pass 2 mm further along x. Two solvers read the same map's body, one updating
// incrementally and one rebuilding the cell graph, MLS model and memberships of the whole body
// (SolverOptions::incrementalTopology = false); each cut step's TopologyChange goes to both.
// Only the incremental update is timed by the framework (manual time); the counters give both
// per-step means (ms) and full_over_incremental, their ratio measured in the same run.
#include <array>
#include <chrono>
#include <vector>

#include <benchmark/benchmark.h>

#include "incise/base/stopwatch.h"
#include "incise/engine/cutter.h"
#include "incise/engine/solver.h"
#include "incise/engine/tissue_map.h"

namespace {

using namespace incise::engine;
using incise::msSince;
using Clock = std::chrono::steady_clock;


TissueMap slab(const std::array<int, 3>& cells) {
  std::vector<float> values(std::size_t(cells[0] + 1) * (cells[1] + 1) * (cells[2] + 1), 1.0f);
  LatticeFieldView v;
  v.dims = {cells[0] + 1, cells[1] + 1, cells[2] + 1};
  v.values = values.data();
  return TissueMap::fromLattice(v, MeshOptions{});
}

void BM_TopologyUpdate(benchmark::State& state) {
  const int nx = int(state.range(0));
  const std::array<int, 3> cells{nx, nx * 56 / 88, nx * 28 / 88};
  TissueMap map = slab(cells);
  Cutter cutter(map, CutSettings{});
  SolverOptions options;
  options.clusters.radius = 3.0;
  Solver incremental(map.body(), options);
  options.incrementalTopology = false;
  Solver full(map.body(), options);
  const double top = cells[2] + 1.0, floor = cells[2] - 3.0;
  double x0 = 0.5 * cells[0] + 0.3; // each pass of the blade cuts a new sheet, 2 mm further on
  double y = -1.0, incMs = 0, fullMs = 0;
  std::size_t updates = 0, touched = 0;
  for (auto _ : state) {
    // One cut step (untimed), moving on until it changes the topology.
    TopologyChange change;
    do {
      const double ya = y, yb = y + 1.0;
      y = yb < cells[1] + 1.0 ? yb : -1.0;
      if (y < 0.0) x0 += 2.0;
      const CutChange cut = cutter.cut({{Eigen::Vector3d(x0, ya, top), Eigen::Vector3d(x0, ya, floor),
                                         Eigen::Vector3d(x0, yb, floor)},
                                        {Eigen::Vector3d(x0, ya, top), Eigen::Vector3d(x0, yb, floor),
                                         Eigen::Vector3d(x0, yb, top)}});
      change = cut.topology;
    } while (!change.changed());
    const auto t0 = Clock::now();
    incremental.applyTopologyChange(change);
    const double inc = msSince(t0);
    const auto t1 = Clock::now();
    full.applyTopologyChange(change);
    const double fl = msSince(t1);
    state.SetIterationTime(inc / 1000.0);
    incMs += inc;
    fullMs += fl;
    touched += change.touchedParticles.size();
    ++updates;
    if (incremental.stateHash() != full.stateHash() || incremental.clusterCount() != full.clusterCount())
      state.SkipWithError("the incremental update differs from the full rebuild");
  }
  state.counters["particles"] = double(map.body().particleCount());
  state.counters["touched_particles"] = double(touched) / double(updates);
  state.counters["incremental_ms"] = incMs / double(updates);
  state.counters["full_ms"] = fullMs / double(updates);
  state.counters["full_over_incremental"] = fullMs / incMs;
}
BENCHMARK(BM_TopologyUpdate)->Arg(44)->Iterations(30)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_TopologyUpdate)->Arg(88)->Iterations(12)->UseManualTime()->Unit(benchmark::kMillisecond);

} // namespace

BENCHMARK_MAIN();
