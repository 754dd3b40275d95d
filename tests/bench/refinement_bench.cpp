// Refinement study of the elastic solver: does the answer converge as the cells (and with them
// the clusters) shrink, at what observed order, and at what cost?
//
//   BM_CellRefinement/C: a 16 x 16 x 8 mm block of soft tissue (E 10 kPa, Poisson ratio 0.45,
//     1100 kg/m^3) on a pinned base, sagging under its own weight, at cell size C / 10 mm
//     (40, 20, 10, 5: 4, 2, 1, 0.5 mm), clusters 2 cells in radius (so the cells' gradients are used
//     and the discretisation passes the patch test). The Poisson ratio couples the sag to the
//     pinned base, so there is no closed-form answer: the error is measured against the finest
//     level, at the points of the coarsest lattice (every level has particles there).
//     The equilibrium is found by relaxation (0.5 s steps whose velocity is dropped), until
//     the top-centre sag changes by less than 1e-7 mm in a step.
//   Counters: sag_mm (top centre), rms_mm and max_mm (displacement error against the finest
//     level at the shared points), seconds, steps, particles, clusters, inverted.
// At the end the table of error against run time is printed with two observed orders:
// log2(e(2h) / e(h)) of the errors against the finest level (biased high for the level next
// to it, whose reference shares its own error), and Richardson's log2((s(4h) - s(2h)) /
// (s(2h) - s(h))) of the top sag over three successive levels. The benchmark's own time
// column counts every level in the first call (they run once, finest first): read `seconds`. Time steps and iterations are refined in
// solver_error_bench (substeps 1 to 8 and iterations 1 to 8 against 8 x 8).
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <vector>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "incise/engine/lattice_body.h"
#include "incise/engine/solver.h"

namespace {

using incise::engine::BodyDef;
using incise::engine::Solver;
using incise::engine::SolverOptions;

constexpr double kSizeX = 16.0, kSizeY = 16.0, kSizeZ = 8.0; // mm
constexpr double kCoarsest = 4.0;                            // mm: the shared points' spacing
constexpr int kMaxSteps = 2000;

struct Level {
  double cell = 0.0;
  std::vector<Eigen::Vector3d> shared; // displacement at the coarsest lattice's points, mm
  double sag = 0.0, seconds = 0.0;
  int steps = 0;
  std::size_t particles = 0, clusters = 0, inverted = 0;
};

std::array<int, 3> cellsAt(double cell) {
  return {static_cast<int>(std::lround(kSizeX / cell)), static_cast<int>(std::lround(kSizeY / cell)),
          static_cast<int>(std::lround(kSizeZ / cell))};
}

Level relaxBlock(double cell) {
  const std::array<int, 3> cells = cellsAt(cell);
  incise::engine::Material m;
  m.name = "soft";
  m.youngsModulus = 1e4;
  m.poissonRatio = 0.45;
  m.density = 1.1e-3;
  const BodyDef body = incise::engine::makeLatticeBody(cells, cell, m);
  SolverOptions o;
  o.clusters.radius = 2.0 * cell;
  o.dt = 0.5;
  o.iterations = 8;
  o.cgIterations = 30;
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  Solver s(body, o);
  std::vector<std::uint32_t> base;
  for (int j = 0; j <= cells[1]; ++j)
    for (int i = 0; i <= cells[0]; ++i) base.push_back(incise::engine::latticeParticleId(cells, i, j, 0));
  s.setPinned(base);
  const std::vector<Eigen::Vector3d> still(body.particleCount(), Eigen::Vector3d::Zero());
  const std::uint32_t top = incise::engine::latticeParticleId(cells, cells[0] / 2, cells[1] / 2, cells[2]);
  Level level;
  level.cell = cell;
  double last = 0.0;
  for (level.steps = 1; level.steps <= kMaxSteps; ++level.steps) {
    s.step();
    s.setState(s.positions(), still);
    const double sag = body.restPositions[top].z() - s.positions()[top].z();
    if (level.steps > 10 && std::abs(sag - last) < 1e-7) break;
    last = sag;
  }
  level.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  level.sag = body.restPositions[top].z() - s.positions()[top].z();
  level.particles = body.particleCount();
  level.clusters = s.clusterCount();
  level.inverted = s.counters().invertedClusters;
  const int stride = static_cast<int>(std::lround(kCoarsest / cell));
  const std::array<int, 3> coarse = cellsAt(kCoarsest);
  for (int k = 0; k <= coarse[2]; ++k)
    for (int j = 0; j <= coarse[1]; ++j)
      for (int i = 0; i <= coarse[0]; ++i) {
        const std::uint32_t p = incise::engine::latticeParticleId(cells, i * stride, j * stride, k * stride);
        level.shared.push_back(s.positions()[p] - body.restPositions[p]);
      }
  return level;
}

/// Every level once, finest first (it is the reference of the others).
const std::map<int, Level>& levels() {
  static const std::map<int, Level> all = [] {
    tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 2);
    std::map<int, Level> out;
    for (int c : {5, 10, 20, 40}) out.emplace(c, relaxBlock(0.1 * c));
    return out;
  }();
  return all;
}

std::pair<double, double> errorOf(const Level& level, const Level& reference) {
  double sum = 0.0, worst = 0.0;
  for (std::size_t k = 0; k < level.shared.size(); ++k) {
    const double e = (level.shared[k] - reference.shared[k]).norm();
    sum += e * e;
    worst = std::max(worst, e);
  }
  return {std::sqrt(sum / static_cast<double>(level.shared.size())), worst};
}

void BM_CellRefinement(benchmark::State& state) {
  const Level* level = nullptr;
  for (auto _ : state) level = &levels().at(static_cast<int>(state.range(0)));
  const Level& finest = levels().begin()->second;
  const auto [rms, worst] = errorOf(*level, finest);
  state.counters["cell_mm"] = level->cell;
  state.counters["sag_mm"] = level->sag;
  state.counters["rms_mm"] = rms;
  state.counters["max_mm"] = worst;
  state.counters["seconds"] = level->seconds;
  state.counters["steps"] = level->steps;
  state.counters["particles"] = static_cast<double>(level->particles);
  state.counters["clusters"] = static_cast<double>(level->clusters);
  state.counters["inverted"] = static_cast<double>(level->inverted);
}
BENCHMARK(BM_CellRefinement)->Arg(40)->Arg(20)->Arg(10)->Arg(5)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void printTable() {
  const std::map<int, Level>& all = levels();
  const Level& finest = all.begin()->second;
  std::printf("\nCell refinement (block sag, error against the %.1f mm level at %zu shared points):\n",
              finest.cell, finest.shared.size());
  std::printf("  cell mm  particles  clusters  steps  seconds  top sag mm  rms err mm  max err mm  order  sag order\n");
  double previous = 0.0;
  std::vector<double> sags;
  for (auto it = all.rbegin(); it != all.rend(); ++it) {
    const Level& l = it->second;
    const auto [rms, worst] = errorOf(l, finest);
    std::printf("  %7.2f  %9zu  %8zu  %5d  %7.2f  %10.5f  %10.2e  %10.2e", l.cell, l.particles, l.clusters, l.steps,
                l.seconds, l.sag, rms, worst);
    std::printf(previous > 0.0 && rms > 0.0 ? "  %5.2f" : "       ", std::log2(previous / std::max(rms, 1e-300)));
    // Richardson's estimate from this level and the two coarser ones (needs no exact answer):
    // log2((s(4h) - s(2h)) / (s(2h) - s(h))).
    sags.push_back(l.sag);
    const std::size_t n = sags.size();
    if (n >= 3 && sags[n - 2] != sags[n - 1])
      std::printf("  %9.2f", std::log2(std::abs((sags[n - 3] - sags[n - 2]) / (sags[n - 2] - sags[n - 1]))));
    std::printf("\n");
    previous = rms;
  }
}

} // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  printTable();
  benchmark::Shutdown();
  return 0;
}
