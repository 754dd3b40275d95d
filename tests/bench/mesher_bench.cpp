// Speed and accuracy of the mesher (marching cubes into the volumetric G-map).
//
//   BM_SphereAccuracy/H          the analytic sphere phantom (radius 20 mm, iso 500) meshed at
//                                cell size H (the argument is H in micrometres): relative area
//                                and volume errors against 4 pi r^2 and 4/3 pi r^3, and the
//                                build time: the error-against-run-time table printed at the end.
//   BM_MarchingCubesVsFlyingEdges/V/T
//                                TissueMap::fromLattice against VTK's vtkFlyingEdges3D on the same
//                                lattice, iso value and thread count T (both on TBB), in the same
//                                run. The reported time is ours; ratio = our time / flying-edges
//                                time. Also cells per second and heap bytes per cell of the map
//                                (allocator delta around one build, as `incise mesh` reports it).
//                                V: 0 phantom:skin-pad at 0.5 mm, 1 the head CT quarter.nhdr (skin
//                                500), 2 the abdomen CT example_ct_sm.nii.gz (skin -500); a real
//                                volume that is missing is skipped with a message.
// Flying edges only extracts a triangle surface; the mesher builds the whole volumetric map
// (every inside cube a 3-cell with darts, sewing, particles and masses), so a ratio well above
// 1 is expected: the figure tracks what the volumetric representation costs over the surface.
#include <malloc.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include "incise/engine/tissue_map.h"
#include "incise/scenarios/field_view.h"
#include "incise/volumes/field.h"
#include "incise/volumes/volume.h"

#ifdef INCISE_WITH_VTK
#include <vtkSMPTools.h>

#include "../reference/flying_edges_reference.h"
#endif

namespace {

using namespace incise;
using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

/// Bytes the allocator holds for the program (heap and mmapped blocks).
std::size_t heapBytes() {
  const struct mallinfo2 mi = mallinfo2();
  return mi.uordblks + mi.hblkhd;
}

/// A volume on its own voxel lattice, loaded once per process.
struct Field {
  volumes::SampledField field;
  engine::LatticeFieldView view() const { return scenarios::latticeView(field); }
  std::size_t cubes() const {
    return std::size_t(field.dims[0] - 1) * (field.dims[1] - 1) * (field.dims[2] - 1);
  }
};

const Field* loadField(const std::string& spec) {
  static std::map<std::string, std::unique_ptr<Field>> cache;
  auto& slot = cache[spec];
  if (!slot) {
    slot = std::make_unique<Field>();
    slot->field = volumes::sampleField(volumes::readVolume(spec), volumes::FieldOptions{});
  }
  return slot.get();
}

/// One line of the end-of-run tables.
struct Row {
  std::string text;
};
std::map<std::string, Row>& sphereRows() {
  static std::map<std::string, Row> rows;
  return rows;
}
std::map<std::string, Row>& peerRows() {
  static std::map<std::string, Row> rows;
  return rows;
}

void BM_SphereAccuracy(benchmark::State& state) {
  const double h = double(state.range(0)) / 1000.0; // mm
  const double r = 20.0;
  char spec[128];
  std::snprintf(spec, sizeof spec, "phantom:sphere?radius=%g&spacing=%g", r, h);
  const Field* f = loadField(spec);
  engine::MeshOptions mo;
  mo.iso = 500.0f;
  double seconds = 0;
  engine::TissueMap map;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    map = engine::TissueMap::fromLattice(f->view(), mo);
    const double s = secondsSince(t0);
    state.SetIterationTime(s);
    seconds += s;
    benchmark::DoNotOptimize(map.cellCount());
  }
  const engine::SurfaceMesh surface = map.boundary();
  const double area = surface.area(), volume = surface.enclosedVolume();
  const double exactArea = 4 * M_PI * r * r, exactVolume = 4.0 / 3.0 * M_PI * r * r * r;
  const double areaError = (area - exactArea) / exactArea, volumeError = (volume - exactVolume) / exactVolume;
  const double ms = 1000.0 * seconds / double(state.iterations());
  state.counters["area_error"] = areaError;
  state.counters["volume_error"] = volumeError;
  state.counters["build_ms"] = ms;
  state.counters["cells"] = double(map.cellCount());
  state.counters["triangles"] = double(surface.triangles.size());
  char line[256];
  std::snprintf(line, sizeof line, "%8.2f %10zu %12zu %+12.3e %+12.3e %10.1f", h, map.cellCount(),
                surface.triangles.size(), areaError, volumeError, ms);
  sphereRows()[std::to_string(100000 - state.range(0))] = Row{line};
}
BENCHMARK(BM_SphereAccuracy)->Arg(2000)->Arg(1000)->Arg(500)->UseManualTime()->Unit(benchmark::kMillisecond)->Iterations(3);

#ifdef INCISE_WITH_VTK
struct PeerCase {
  const char* name;
  std::string spec;
  float iso;
};

PeerCase peerCase(int v) {
  const std::string data = INCISE_SHARED_DATA;
  switch (v) {
  case 0: return {"skin-pad 0.5 mm", "phantom:skin-pad?spacing=0.5", -500.0f};
  case 1: return {"quarter.nhdr skin", data + "/ct-head-vtk-headsq/quarter.nhdr", 500.0f};
  default: return {"example_ct_sm skin", data + "/ct-abdomen-totalsegmentator/example_ct_sm.nii.gz", -500.0f};
  }
}

void BM_MarchingCubesVsFlyingEdges(benchmark::State& state) {
  const PeerCase pc = peerCase(int(state.range(0)));
  const int threads = int(state.range(1));
  if (pc.spec.rfind("phantom:", 0) != 0 && !std::filesystem::exists(pc.spec)) {
    state.SkipWithError((pc.spec + " is missing").c_str());
    return;
  }
  const Field* f = loadField(pc.spec);
  // Both run on TBB: the global control caps our parallel loops, Initialize VTK's.
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, std::size_t(threads));
  vtkSMPTools::Initialize(threads);

  engine::MeshOptions mo;
  mo.iso = pc.iso;
  reference::FlyingEdgesRunner fe(f->view(), pc.iso);

  // Bytes per cell: the heap growth while one map is built and held.
  std::size_t cells = 0, bytes = 0;
  {
    const std::size_t before = heapBytes();
    engine::TissueMap map = engine::TissueMap::fromLattice(f->view(), mo);
    const std::size_t after = heapBytes();
    cells = map.cellCount();
    bytes = after > before ? after - before : 0;
  }
  vtkIdType feTriangles = fe.run(); // warm-up, and the output size

  double ours = 0, theirs = 0;
  for (auto _ : state) {
    auto t0 = Clock::now();
    {
      engine::TissueMap map = engine::TissueMap::fromLattice(f->view(), mo);
      benchmark::DoNotOptimize(map.cellCount());
      ours += secondsSince(t0);
      state.SetIterationTime(secondsSince(t0));
    } // the map's destruction is not timed
    t0 = Clock::now();
    feTriangles = fe.run();
    theirs += secondsSince(t0);
  }
  const double n = double(state.iterations());
  state.counters["ours_ms"] = 1000.0 * ours / n;
  state.counters["fe_ms"] = 1000.0 * theirs / n;
  state.counters["ratio"] = theirs > 0 ? ours / theirs : 0.0;
  state.counters["cells_per_s"] = ours > 0 ? double(cells) * n / ours : 0.0;
  state.counters["cubes_per_s"] = ours > 0 ? double(f->cubes()) * n / ours : 0.0;
  state.counters["bytes_per_cell"] = cells ? double(bytes) / double(cells) : 0.0;
  state.counters["cells"] = double(cells);
  state.counters["fe_triangles"] = double(feTriangles);
  state.counters["threads"] = threads;
  char line[320];
  std::snprintf(line, sizeof line, "%-20s %3d %10zu %10.1f %10.1f %8.2f %12.3e %10.0f", pc.name, threads, cells,
                1000.0 * ours / n, 1000.0 * theirs / n, theirs > 0 ? ours / theirs : 0.0,
                ours > 0 ? double(cells) * n / ours : 0.0, cells ? double(bytes) / double(cells) : 0.0);
  peerRows()[std::to_string(state.range(0)) + "/" + std::to_string(100 + threads)] = Row{line};
}
BENCHMARK(BM_MarchingCubesVsFlyingEdges)
    ->ArgsProduct({{0, 1, 2}, {1, 2}})
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);
#endif

} // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv))
    return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (!sphereRows().empty()) {
    std::printf("\nSphere r = 20 mm, iso 500: relative error against build time\n");
    std::printf("%8s %10s %12s %12s %12s %10s\n", "cell mm", "cells", "triangles", "area err", "volume err",
                "build ms");
    for (const auto& [key, row] : sphereRows())
      std::printf("%s\n", row.text.c_str());
  }
  if (!peerRows().empty()) {
    std::printf("\nMesher vs vtkFlyingEdges3D (same lattice, iso and thread count; ratio = ours / flying edges)\n");
    std::printf("%-20s %3s %10s %10s %10s %8s %12s %10s\n", "volume", "thr", "cells", "ours ms", "fe ms", "ratio",
                "cells/s", "bytes/cell");
    for (const auto& [key, row] : peerRows())
      std::printf("%s\n", row.text.c_str());
  }
  return 0;
}
