// Clustered shape matching: error against run time.
//   BM_SolverError/cell/iterations/substeps: a pad like the default scenario's (40 x 30 x
//     12 mm here, to keep the sweep short: E 100 kPa, prestrain 0.05 along the skin, viscosity 10 Pa s, 12 mm
//     clusters, sides and bottom pinned 2 mm deep, gravity, dt 1/60) runs 1 s; half way it is
//     cut through along the plane y = 0 (cutBodyAlongPlane). The final displacement of every
//     particle is compared with a reference run of the same body with 8 iterations and 8
//     substeps, sampled at the same rest points (the same particle ids: the lattice and the
//     cut are the same). cell is in tenths of a millimetre (20: 2 mm, 10: 1 mm).
//   Counters: rms_mm and max_mm (error against the reference), seconds (wall time of the
//     run, 2 threads), ms_per_step, sag_mm (reference: downward displacement of the top
//     centre), inverted (inverted fits over the run).
// One run per configuration; on a shared machine the seconds are noisy, the errors are not.
#include <chrono>
#include <cmath>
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

constexpr double kSizeX = 40.0, kSizeY = 30.0, kSizeZ = 12.0; // mm
constexpr int kSteps = 60;                                     // 1 s at dt 1/60

struct Pad {
  BodyDef body;
  std::vector<std::uint32_t> pins;
  std::uint32_t topCentre = 0;
};

Pad makePad(double cell) {
  Pad pad;
  const std::array<int, 3> cells{static_cast<int>(std::lround(kSizeX / cell)),
                                 static_cast<int>(std::lround(kSizeY / cell)),
                                 static_cast<int>(std::lround(kSizeZ / cell))};
  incise::engine::Material m;
  m.name = "skin";
  m.density = 1.1e-3;
  m.youngsModulus = 1e5;
  m.viscosity = 10.0;
  m.prestrain = Eigen::Vector3d(0.05, 0.05, 0.0);
  const Eigen::Vector3d origin(-kSizeX / 2, -kSizeY / 2, -kSizeZ);
  pad.body = incise::engine::makeLatticeBody(cells, cell, m, origin);
  const double border = 2.0 + 1e-9;
  for (std::size_t p = 0; p < pad.body.particleCount(); ++p) {
    const Eigen::Vector3d& r = pad.body.restPositions[p];
    if (r.z() <= -kSizeZ + border || std::abs(r.x()) >= kSizeX / 2 - border ||
        std::abs(r.y()) >= kSizeY / 2 - border)
      pad.pins.push_back(static_cast<std::uint32_t>(p));
  }
  pad.topCentre = incise::engine::latticeParticleId(cells, cells[0] / 2, cells[1] / 2, cells[2]);
  return pad;
}

struct Run {
  std::vector<Eigen::Vector3d> displacement; // mm, per particle of the cut body
  double seconds = 0.0;
  std::size_t inverted = 0;
};

Run runPad(const Pad& pad, int iterations, int substeps) {
  SolverOptions o;
  o.iterations = iterations;
  o.substeps = substeps;
  o.clusters.radius = 12.0;
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  BodyDef body = pad.body; // this run's copy: the cut below edits it in place
  Solver s(body, o);
  s.setPinned(pad.pins);
  for (int i = 0; i < kSteps; ++i) {
    if (i == kSteps / 2) {
      incise::engine::TopologyChange change;
      body = incise::engine::cutBodyAlongPlane(s.body(), Eigen::Vector3d::Zero(),
                                                            Eigen::Vector3d::UnitY(), &change);
      s.applyTopologyChange(change);
    }
    s.step();
  }
  Run run;
  run.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  run.inverted = s.counters().invertedClusters;
  run.displacement.resize(s.positions().size());
  for (std::size_t p = 0; p < run.displacement.size(); ++p)
    run.displacement[p] = s.positions()[p] - s.body().restPositions[p];
  return run;
}

void BM_SolverError(benchmark::State& state) {
  tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 2);
  const double cell = 0.1 * static_cast<double>(state.range(0));
  const int iterations = static_cast<int>(state.range(1));
  const int substeps = static_cast<int>(state.range(2));
  static std::map<std::int64_t, std::pair<Pad, Run>> references;
  auto found = references.find(state.range(0));
  if (found == references.end()) {
    Pad pad = makePad(cell);
    Run ref = runPad(pad, 8, 8);
    found = references.emplace(state.range(0), std::make_pair(std::move(pad), std::move(ref))).first;
  }
  const Pad& pad = found->second.first;
  const Run& ref = found->second.second;
  Run run;
  for (auto _ : state) run = runPad(pad, iterations, substeps);
  double sum = 0.0, worst = 0.0;
  for (std::size_t p = 0; p < run.displacement.size(); ++p) {
    const double e = (run.displacement[p] - ref.displacement[p]).norm();
    sum += e * e;
    worst = std::max(worst, e);
  }
  state.counters["particles"] = static_cast<double>(run.displacement.size());
  state.counters["rms_mm"] = std::sqrt(sum / static_cast<double>(run.displacement.size()));
  state.counters["max_mm"] = worst;
  state.counters["seconds"] = run.seconds;
  state.counters["ms_per_step"] = 1e3 * run.seconds / kSteps;
  state.counters["sag_mm"] = -run.displacement[pad.topCentre].z();
  state.counters["ref_sag_mm"] = -ref.displacement[pad.topCentre].z();
  state.counters["inverted"] = static_cast<double>(run.inverted);
}

void sweep(benchmark::internal::Benchmark* b) {
  for (int cell : {20, 10})
    for (int substeps : {1, 2, 4})
      for (int iterations : {1, 2, 4, 8}) b->Args({cell, iterations, substeps});
}
BENCHMARK(BM_SolverError)->Apply(sweep)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

} // namespace

BENCHMARK_MAIN();
