// Off-screen rendering speed at 1280x720 (llvmpipe without a GPU).
//
// BM_Draw: one frame of a height-field mesh (render + glFinish, no read-back).
// BM_Pipeline: what a simulation step pays per frame: updatePositions (CPU normals + upload),
// draw, read-back and handing the image to the PNG queue (compressed on its worker thread).
// Its counter pipeline_over_draw is the pipeline's time per frame over a bare draw (render +
// glFinish) of the same mesh, measured in alternating blocks in the same run; goal <= 1.3.
// An iteration's time is one round of 4 bare draws plus 4 pipeline frames.
// BM_Parts times the pieces one by one, to see where the difference goes.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <string>

#include "incise/base/stopwatch.h"
#include "incise/render/png_queue.h"
#include "incise/render/renderer.h"

namespace {

using namespace incise::render;
using incise::msSince;
using Clock = std::chrono::steady_clock;

// A smooth height field of n x n quads (2 n^2 triangles) over 200 x 200 mm; @p phase moves
// the waves, which is how the benchmark "deforms" the mesh between frames.
struct Grid {
  int n = 0;
  std::vector<float> positions;
  std::vector<std::uint32_t> triangles;
  std::vector<std::uint8_t> colors;

  explicit Grid(int quads) : n(quads) {
    positions.resize(3 * std::size_t(n + 1) * std::size_t(n + 1));
    fill(0.f, positions);
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const std::uint32_t a = std::uint32_t(j * (n + 1) + i), b = a + 1,
                            c = a + std::uint32_t(n + 1), d = c + 1;
        triangles.insert(triangles.end(), {a, b, d, a, d, c});
        colors.insert(colors.end(), 2, std::uint8_t((i / 16 + j / 16) % 2));
      }
  }
  void fill(float phase, std::vector<float>& out) const {
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        const float x = -100.f + 200.f * float(i) / float(n);
        const float y = -100.f + 200.f * float(j) / float(n);
        float* p = &out[3 * (std::size_t(j) * std::size_t(n + 1) + std::size_t(i))];
        p[0] = x;
        p[1] = y;
        p[2] = 8.f * std::sin(0.06f * x + phase) * std::cos(0.05f * y - phase);
      }
  }
  MeshView view() const {
    MeshView v;
    v.positions = positions.data();
    v.vertexCount = positions.size() / 3;
    v.triangles = triangles.data();
    v.triangleCount = triangles.size() / 3;
    v.triangleColorId = colors.data();
    return v;
  }
};

int quadsFor(std::int64_t triangles) { return int(std::lround(std::sqrt(triangles / 2.0))); }

RenderSettings settings720() {
  RenderSettings s;
  s.width = 1280;
  s.height = 720;
  s.samples = 0;
  return s;
}

Camera camera() {
  Camera c;
  c.eye = {0, -230, 170};
  c.target = {0, 0, 0};
  return c;
}

bool haveEgl(benchmark::State& state) {
  std::string why;
  if (eglAvailable(&why))
    return true;
  state.SkipWithError(("EGL not available: " + why).c_str());
  return false;
}

void BM_Draw(benchmark::State& state) {
  if (!haveEgl(state))
    return;
  const Grid grid(quadsFor(state.range(0)));
  Renderer r(settings720());
  r.setMesh(grid.view());
  r.draw(camera()); // warm-up: shader compilation, first-use allocations
  for (auto _ : state) {
    r.render(camera());
    r.finish();
  }
  state.counters["triangles"] = double(grid.triangles.size() / 3);
  state.SetLabel(r.glInfo());
}

void BM_Pipeline(benchmark::State& state) {
  if (!haveEgl(state))
    return;
  const Grid grid(quadsFor(state.range(0)));
  std::vector<float> frames[2] = {grid.positions, grid.positions};
  grid.fill(0.7f, frames[1]);
  Renderer r(settings720());
  r.setMesh(grid.view());
  r.draw(camera());

  const std::string dir = (std::filesystem::temp_directory_path() / "incise_render_bench").string();
  std::filesystem::create_directories(dir);
  PngWriterQueue queue(3, 1);
  // Each iteration is one round: a block of bare draws (the reference) and a block of full
  // pipeline frames, flushed before the round ends. Interleaving the two keeps a changing
  // machine load from favouring either; the flush charges the pipeline its last encodes.
  const int block = 4;
  double bareMs = 0, pipelineMs = 0;
  std::int64_t frame = 0;
  for (auto _ : state) {
    auto t0 = Clock::now();
    for (int i = 0; i < block; ++i) {
      r.render(camera());
      r.finish();
    }
    bareMs += msSince(t0);
    t0 = Clock::now();
    for (int i = 0; i < block; ++i, ++frame) {
      r.updatePositions(frames[frame & 1].data());
      Image image = r.draw(camera());
      queue.push(std::move(image), dir + "/frame_" + std::to_string(frame % 8) + ".png");
    }
    queue.flush();
    pipelineMs += msSince(t0);
  }
  const double count = double(state.iterations()) * block;
  state.counters["triangles"] = double(grid.triangles.size() / 3);
  state.counters["draw_ms"] = bareMs / count;
  state.counters["pipeline_ms"] = pipelineMs / count;
  state.counters["pipeline_over_draw"] = pipelineMs / bareMs;
}

void BM_Parts(benchmark::State& state) {
  if (!haveEgl(state))
    return;
  const Grid grid(quadsFor(state.range(0)));
  std::vector<float> moved = grid.positions;
  grid.fill(0.7f, moved);
  Renderer r(settings720());
  r.setMesh(grid.view());
  r.draw(camera());
  const std::string path =
      (std::filesystem::temp_directory_path() / "incise_render_bench_part.png").string();
  double update = 0, readBack = 0, png = 0;
  std::int64_t n = 0;
  for (auto _ : state) {
    auto t0 = Clock::now();
    r.updatePositions((n & 1) ? moved.data() : grid.positions.data());
    r.finish();
    update += msSince(t0);
    r.render(camera());
    r.finish();
    t0 = Clock::now();
    const Image image = r.readBack();
    readBack += msSince(t0);
    t0 = Clock::now();
    writePng(image, path, 1);
    png += msSince(t0);
    ++n;
  }
  state.counters["update_ms"] = update / double(n);
  state.counters["readback_ms"] = readBack / double(n);
  state.counters["png_level1_ms"] = png / double(n);
}

} // namespace

BENCHMARK(BM_Draw)->Arg(10000)->Arg(100000)->Arg(500000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Pipeline)->Arg(10000)->Arg(100000)->Arg(500000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Parts)->Arg(10000)->Arg(100000)->Arg(500000)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
