// Clustered shape matching speed on lattice bodies, 2 threads.
//   BM_SolverStep/N: one step of an N^3-cell lattice (5k, 20k, 100k particles) with about
//     one cluster per 100 particles; counters: ms per step, ns per particle-cluster
//     membership per solver pass (compare: 23-32 ns for the authors' serial code on this
//     kind of machine, ALGORITHMS.md), memberships, clusters.
//   BM_ReclusterRatio: a step that starts (and, with a one-step fade, finishes) a
//     reclustering vs a plain step, same body, same run, medians; counter `ratio` (goal: <= 2).
#include <algorithm>
#include <chrono>
#include <vector>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "incise/engine/lattice_body.h"
#include "incise/engine/solver.h"

namespace {

using incise::engine::BodyDef;
using incise::engine::Solver;
using incise::engine::SolverOptions;

struct Scene {
  BodyDef body;
  SolverOptions options;
  std::vector<std::uint32_t> pins;
};

Scene makeScene(int n) {
  Scene s;
  const std::array<int, 3> cells{n, n, n};
  incise::engine::Material m;
  m.youngsModulus = 3e4;
  s.body = incise::engine::makeLatticeBody(cells, 1.0, m);
  s.options.clusters.count = s.body.particleCount() / 100;
  for (int k = 0; k <= n; ++k)
    for (int j = 0; j <= n; ++j) s.pins.push_back(incise::engine::latticeParticleId(cells, 0, j, k));
  return s;
}

void BM_SolverStep(benchmark::State& state) {
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 2);
  const Scene scene = makeScene(static_cast<int>(state.range(0)));
  Solver solver(scene.body, scene.options);
  solver.setPinned(scene.pins);
  for (int i = 0; i < 3; ++i) solver.step();
  using Clock = std::chrono::steady_clock;
  double seconds = 0.0;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    solver.step();
    seconds += std::chrono::duration<double>(Clock::now() - t0).count();
  }
  const double steps = static_cast<double>(state.iterations());
  const double work = static_cast<double>(solver.membershipCount() * solver.passesPerStep());
  state.counters["particles"] = static_cast<double>(scene.body.particleCount());
  state.counters["clusters"] = static_cast<double>(solver.clusterCount());
  state.counters["memberships"] = static_cast<double>(solver.membershipCount());
  state.counters["passes"] = static_cast<double>(solver.passesPerStep());
  state.counters["ms_per_step"] = 1e3 * seconds / steps;
  state.counters["ns_per_membership_pass"] = 1e9 * seconds / steps / work;
  state.counters["nan"] = static_cast<double>(solver.counters().nanCount);
}
BENCHMARK(BM_SolverStep)->Arg(16)->Arg(26)->Arg(45)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ReclusterRatio(benchmark::State& state) {
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 2);
  const Scene scene = makeScene(static_cast<int>(state.range(0)));
  SolverOptions options = scene.options;
  options.reclusterFadeSteps = 1;
  Solver solver(scene.body, options);
  solver.setPinned(scene.pins);
  for (int i = 0; i < 3; ++i) solver.step();
  using Clock = std::chrono::steady_clock;
  // Medians, not means: on a shared machine single steps stall for reasons of their own.
  std::vector<double> plain, recluster;
  std::size_t next = 0;
  for (auto _ : state) {
    auto t0 = Clock::now();
    solver.step();
    auto t1 = Clock::now();
    solver.forceRecluster(next++ % solver.clusterCount());
    solver.step();
    auto t2 = Clock::now();
    plain.push_back(std::chrono::duration<double>(t1 - t0).count());
    recluster.push_back(std::chrono::duration<double>(t2 - t1).count());
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
  };
  const double p = median(plain), r = median(recluster);
  state.counters["plain_ms"] = 1e3 * p;
  state.counters["recluster_ms"] = 1e3 * r;
  state.counters["ratio"] = p > 0.0 ? r / p : 0.0;
}
BENCHMARK(BM_ReclusterRatio)->Arg(26)->Arg(45)->Unit(benchmark::kMillisecond)->UseRealTime();

} // namespace

BENCHMARK_MAIN();
