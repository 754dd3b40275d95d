// Speed of the cut-scoring distances: a symmetric comparison of two ~100k-triangle soups
// (sampling, two trees, all nearest queries, HD95 sort), and the tree's nearest query against
// a brute-force scan of the same soup as the same-run reference.
#include <cmath>
#include <random>

#include <benchmark/benchmark.h>

#include "incise/scenarios/scoring.h"

namespace {

using incise::scenarios::TriangleSoup;

// A wavy height field over [0, size]^2 with n x n quads (2 n^2 triangles).
TriangleSoup wavySheet(int n, double size, double phase) {
  TriangleSoup s;
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      const double x = size * i / n, y = size * j / n;
      s.vertices.emplace_back(x, y, 0.5 * std::sin(0.3 * x + phase) * std::cos(0.2 * y));
    }
  auto id = [&](int i, int j) { return static_cast<std::uint32_t>(j * (n + 1) + i); };
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      s.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      s.triangles.push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  return s;
}

// 2 * 224^2 = 100,352 triangles each; 0.45 mm quads over a 100 mm square.
const TriangleSoup& sheetA() {
  static const TriangleSoup s = wavySheet(224, 100.0, 0.0);
  return s;
}
const TriangleSoup& sheetB() {
  static const TriangleSoup s = wavySheet(223, 100.0, 0.4);
  return s;
}

// Symmetric comparison; the argument is the sample spacing in 1/100 mm.
void BM_CompareSurfaces100k(benchmark::State& state) {
  incise::scenarios::DistanceOptions opt;
  opt.toleranceMm = 1.0;
  opt.spacingMm = static_cast<double>(state.range(0)) / 100.0;
  std::size_t samples = 0;
  for (auto _ : state) {
    const auto r = incise::scenarios::compareSurfaces(sheetA(), sheetB(), opt);
    samples = r.achievedToReference.sampleCount + r.referenceToAchieved.sampleCount;
    benchmark::DoNotOptimize(r.hausdorffMm);
  }
  state.counters["samples"] = static_cast<double>(samples);
}
BENCHMARK(BM_CompareSurfaces100k)->Arg(100)->Arg(25)->Unit(benchmark::kMillisecond);

std::vector<Eigen::Vector3d> queryPoints(int n) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(0.0, 100.0), Z(-2.0, 2.0);
  std::vector<Eigen::Vector3d> q;
  for (int i = 0; i < n; ++i)
    q.emplace_back(U(rng), U(rng), Z(rng));
  return q;
}

void BM_NearestBvh(benchmark::State& state) {
  const incise::scenarios::TriangleBvh bvh(sheetA());
  const auto q = queryPoints(256);
  for (auto _ : state)
    for (const auto& p : q)
      benchmark::DoNotOptimize(bvh.nearest(p).distanceMm);
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(q.size()));
}
BENCHMARK(BM_NearestBvh)->Unit(benchmark::kMicrosecond);

// The same-run reference: every query scans all triangles.
void BM_NearestBruteForce(benchmark::State& state) {
  const TriangleSoup& s = sheetA();
  const auto q = queryPoints(256);
  for (auto _ : state)
    for (const auto& p : q) {
      double best = std::numeric_limits<double>::infinity();
      for (const auto& t : s.triangles)
        best = std::min(best, incise::scenarios::pointTriangleDistance(
                                  p, s.vertices[t[0]], s.vertices[t[1]], s.vertices[t[2]]));
      benchmark::DoNotOptimize(best);
    }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(q.size()));
}
BENCHMARK(BM_NearestBruteForce)->Unit(benchmark::kMillisecond);

} // namespace

BENCHMARK_MAIN();
