// The boundary hierarchy's costs, each against the reference it replaces, in the same run.
//
// BM_RefitAndSelfQuery: a slab whose boundary has about 20k or 100k triangles, twisted and
// bent; one refit of every box plus one self-collision query (pairs of triangles with no
// particle in common whose boxes, grown by 0.1 mm, overlap). Counters: the candidate pairs,
// and with the brute-force reference (every pair's boxes tested: O(n^2)) its time and the
// ratio brute / hierarchy. The two must find the same pairs; a difference is an error.
//
// BM_LocalUpdateAfterACut: a 20 mm oblique cut in 40 steps across the slab; after each step
// the hierarchy takes the step's CutChange (update) or is built again from the whole map
// (build). Counter ratio: full rebuilds' time over the local updates', over the same steps.
#include <chrono>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>
#include <benchmark/benchmark.h>

#include "incise/engine/cutter.h"
#include "incise/engine/surface_bvh.h"
#include "incise/engine/tissue_map.h"
#include "../engine/test_slab.h"

namespace {

using namespace incise::engine;
using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

using incise::engine::testing::slab;

/// A slab twisted about x and bent, so boxes overlap in ways a flat one's do not.
std::vector<Eigen::Vector3d> deform(const std::vector<Eigen::Vector3d>& rest, double length) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> noise(-0.05, 0.05);
  std::vector<Eigen::Vector3d> x;
  x.reserve(rest.size());
  for (const Eigen::Vector3d& p : rest) {
    const double s = p.x() / length;
    const Eigen::Vector3d q = Eigen::AngleAxisd(0.6 * s, Eigen::Vector3d::UnitX()) * p;
    x.push_back(q + Eigen::Vector3d(noise(rng), noise(rng), 3.0 * s * s + noise(rng)));
  }
  return x;
}

Aabb boxOf(const BoundaryTriangle& t, const std::vector<Eigen::Vector3d>& x) {
  Aabb b;
  for (std::uint32_t p : t.particles)
    b.add(x[p]);
  return b;
}

std::size_t bruteForcePairs(const std::vector<BoundaryTriangle>& tris, const std::vector<Eigen::Vector3d>& x,
                            double margin) {
  std::vector<Aabb> boxes;
  boxes.reserve(tris.size());
  for (const BoundaryTriangle& t : tris)
    boxes.push_back(boxOf(t, x));
  std::size_t pairs = 0;
  for (std::size_t i = 0; i < tris.size(); ++i) {
    const Aabb grown = boxes[i].inflated(margin);
    for (std::size_t j = i + 1; j < tris.size(); ++j) {
      if (!grown.overlaps(boxes[j]))
        continue;
      bool shared = false;
      for (std::uint32_t p : tris[i].particles)
        for (std::uint32_t q : tris[j].particles)
          shared = shared || p == q;
      pairs += !shared;
    }
  }
  return pairs;
}

// Argument: about how many thousand boundary triangles (20 or 100).
void BM_RefitAndSelfQuery(benchmark::State& state) {
  const int n = state.range(0) == 20 ? 60 : 140, nz = state.range(0) == 20 ? 10 : 20;
  const TissueMap map = slab(n, n, nz);
  SurfaceBvh bvh;
  bvh.build(map, map.body().restPositions);
  const std::vector<Eigen::Vector3d> x = deform(map.body().restPositions, n);
  const double margin = 0.1;
  std::size_t pairs = 0;
  for (auto _ : state) {
    bvh.refit(x);
    pairs = bvh.selfCandidates(x, margin).size();
    benchmark::DoNotOptimize(pairs);
  }
  const auto t0 = Clock::now();
  bvh.refit(x);
  const std::size_t again = bvh.selfCandidates(x, margin).size();
  const double tree = secondsSince(t0);
  const auto t1 = Clock::now();
  const std::size_t brute = bruteForcePairs(bvh.triangles(), x, margin);
  const double bruteS = secondsSince(t1);
  if (brute != again)
    state.SkipWithError("the hierarchy and brute force found different pairs");
  state.counters["triangles"] = double(bvh.triangleCount());
  state.counters["pairs"] = double(pairs);
  state.counters["tree_s"] = tree;
  state.counters["brute_s"] = bruteS;
  state.counters["ratio"] = bruteS / tree;
}
BENCHMARK(BM_RefitAndSelfQuery)->Arg(20)->Arg(100)->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_LocalUpdateAfterACut(benchmark::State& state) {
  double local = 0, full = 0;
  std::size_t steps = 0;
  for (auto _ : state) {
    TissueMap map = slab(60, 60, 10);
    Cutter cutter(map, CutSettings{CutMode::Split});
    SurfaceBvh bvh;
    bvh.build(map, map.body().restPositions);
    const Eigen::Vector3d down(0.3, -0.2, -4.6);
    for (int s = 0; s < 40; ++s) {
      const Eigen::Vector3d a(20.0 + 0.41 * s, 20.3 + 0.29 * s, 10.6), b = a + Eigen::Vector3d(0.41, 0.29, 0);
      const CutChange ch = cutter.cut({{a, a + down, b + down}, {a, b + down, b}});
      const auto t0 = Clock::now();
      bvh.update(map, ch.topology.boundaryCells, map.body().restPositions);
      local += secondsSince(t0);
      const auto t1 = Clock::now();
      SurfaceBvh fresh;
      fresh.build(map, map.body().restPositions);
      full += secondsSince(t1);
      benchmark::DoNotOptimize(fresh.leafCount());
      if (fresh.triangleCount() != bvh.triangleCount())
        state.SkipWithError("the updated hierarchy holds another boundary than a fresh one");
      ++steps;
    }
  }
  state.counters["update_ms_per_step"] = 1e3 * local / double(steps);
  state.counters["build_ms_per_step"] = 1e3 * full / double(steps);
  state.counters["ratio"] = full / local;
}
BENCHMARK(BM_LocalUpdateAfterACut)->Unit(benchmark::kMillisecond)->Iterations(1);

} // namespace

BENCHMARK_MAIN();
