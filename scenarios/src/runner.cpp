#include "incise/scenarios/runner.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <set>

#include <Eigen/Dense>
#include <tbb/global_control.h>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/engine/cutter.h"
#include "incise/engine/mesh_io.h"
#include "incise/engine/simulation.h"
#include "incise/engine/solver.h"
#include "incise/engine/tissue_map.h"
#include "incise/scenarios/scoring.h"
#include "incise/volumes/field.h"
#include "incise/volumes/volume.h"
#include "render_stage.h"

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

/// A number for JSON: null when not finite.
nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

/// Records whether each stage ran and why not.
struct StagePlan {
  nlohmann::json list = nlohmann::json::array();
  std::map<std::string, double> ms;
  void add(const std::string& name, bool ran, const std::string& reason = "") {
    nlohmann::json s = {{"name", name}, {"ran", ran}};
    if (!reason.empty())
      s["reason"] = reason;
    list.push_back(s);
  }
};

/// Trilinear lookup in a sampled field (world mm), outsideValue beyond it.
struct FieldSampler {
  const volumes::SampledField& f;
  Eigen::Matrix3d inv;
  Eigen::Vector3d offset;
  explicit FieldSampler(const volumes::SampledField& field) : f(field) {
    Eigen::Matrix3d m;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        m(r, c) = field.indexToWorld[r * 4 + c];
      offset[r] = field.indexToWorld[r * 4 + 3];
    }
    inv = m.inverse();
  }
  float at(const Eigen::Vector3d& world) const {
    const Eigen::Vector3d g = inv * (world - offset);
    const int x0 = int(std::floor(g.x())), y0 = int(std::floor(g.y())), z0 = int(std::floor(g.z()));
    if (x0 < 0 || y0 < 0 || z0 < 0 || x0 + 1 >= f.dims[0] || y0 + 1 >= f.dims[1] || z0 + 1 >= f.dims[2])
      return f.outsideValue;
    const double fx = g.x() - x0, fy = g.y() - y0, fz = g.z() - z0;
    auto v = [&](int dx, int dy, int dz) {
      return double(f.values[std::size_t(x0 + dx) + std::size_t(f.dims[0]) * (std::size_t(y0 + dy) + std::size_t(f.dims[1]) * std::size_t(z0 + dz))]);
    };
    const double c00 = v(0, 0, 0) * (1 - fx) + v(1, 0, 0) * fx, c10 = v(0, 1, 0) * (1 - fx) + v(1, 1, 0) * fx;
    const double c01 = v(0, 0, 1) * (1 - fx) + v(1, 0, 1) * fx, c11 = v(0, 1, 1) * (1 - fx) + v(1, 1, 1) * fx;
    return float((c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz);
  }
};

/// The part of the swept surface inside the tissue: each triangle subdivided to edges of at
/// most @p maxEdge and the pieces whose centroid lies inside kept.
TriangleSoup sweptInsideTissue(const std::vector<engine::SweptTriangle>& swept,
                               const FieldSampler& field, float iso, double maxEdge) {
  TriangleSoup out;
  for (const auto& t : swept) {
    const double longest = std::max({(t[1] - t[0]).norm(), (t[2] - t[1]).norm(), (t[0] - t[2]).norm()});
    const int n = std::clamp(int(std::ceil(longest / maxEdge)), 1, 64);
    auto point = [&](int i, int j) { return t[0] + (t[1] - t[0]) * (double(i) / n) + (t[2] - t[0]) * (double(j) / n); };
    auto emit = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
      if (field.at((a + b + c) / 3.0) <= iso)
        return;
      const std::uint32_t base = std::uint32_t(out.vertices.size());
      out.vertices.insert(out.vertices.end(), {a, b, c});
      out.triangles.push_back({base, base + 1, base + 2});
    };
    for (int i = 0; i < n; ++i)
      for (int j = 0; i + j < n; ++j) {
        emit(point(i, j), point(i + 1, j), point(i, j + 1));
        if (i + j + 1 < n)
          emit(point(i + 1, j), point(i + 1, j + 1), point(i, j + 1));
      }
  }
  return out;
}

/// Cut-wall triangles of the boundary, one side of each wall (the two sides coincide in rest
/// space), optionally only those in one tissue.
TriangleSoup cutWalls(const engine::SurfaceMesh& s, int tissue = -1) {
  TriangleSoup out;
  std::vector<std::int64_t> compact(s.positions.size(), -1);
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    if (s.triangleTag[t] != std::uint8_t(engine::FaceTag::CutWall))
      continue;
    if (tissue >= 0 && s.triangleTissue[t] != tissue)
      continue;
    std::array<std::uint32_t, 3> tri;
    for (int c = 0; c < 3; ++c) {
      const std::uint32_t v = s.triangles[t][c];
      if (compact[v] < 0) {
        compact[v] = std::int64_t(out.vertices.size());
        out.vertices.push_back(s.positions[v]);
      }
      tri[c] = std::uint32_t(compact[v]);
    }
    out.triangles.push_back(tri);
  }
  return out;
}

engine::SurfaceMesh soupToMesh(const TriangleSoup& soup, std::uint8_t tag) {
  engine::SurfaceMesh m;
  m.positions = soup.vertices;
  m.vertexParticle.assign(soup.vertices.size(), 0);
  m.triangles = soup.triangles;
  m.triangleTissue.assign(soup.triangles.size(), 0);
  m.triangleTag.assign(soup.triangles.size(), tag);
  return m;
}

double percentile(std::vector<double> v, double p) {
  if (v.empty())
    return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i = std::min(v.size() - 1, std::size_t(std::ceil(p * double(v.size())) - 1));
  return v[i];
}

bool showProgress(const RunOptions& o) {
  return o.progress && ::isatty(2) && !std::getenv("CI");
}

/// Particles of a pin region, in rest space.
std::vector<std::uint32_t> pinnedParticles(const PinRegion& pin, const engine::BodyDef& body) {
  std::vector<std::uint32_t> out;
  if (pin.kind == PinRegion::Kind::Tissue) {
    std::set<std::uint32_t> s;
    for (std::size_t c = 0; c < body.cellCount(); ++c)
      if (body.cellTissue[c] == pin.tissueIndex)
        for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
          s.insert(body.cellParticles[k]);
    return {s.begin(), s.end()};
  }
  for (std::uint32_t p = 0; p < body.particleCount(); ++p) {
    const Eigen::Vector3d& r = body.restPositions[p];
    bool in = false;
    if (pin.kind == PinRegion::Kind::Box)
      in = pin.box.contains(r);
    else {
      const double d = (r - pin.point).dot(pin.normal);
      in = pin.positiveSide ? d >= 0 : d <= 0;
    }
    if (in)
      out.push_back(p);
  }
  return out;
}

/// The output directory is built under this name and renamed at the end.
fs::path stagingDir(const fs::path& out) {
  fs::path s = out;
  s += ".partial-" + std::to_string(::getpid());
  return s;
}

} // namespace

RunResult runScenario(const Scenario& sc, const RunOptions& options) {
  const auto wall0 = Clock::now();
  if (options.outDir.empty())
    throw InputError("run: no output directory given; pass --out DIR");
  const fs::path out = fs::absolute(options.outDir);
  if (fs::exists(out) && !options.force)
    throw InputError(out.string() + ": already exists; choose another --out directory or pass "
                     "--force to replace it");
  std::error_code ec;
  // The highest folder this run creates, removed again if the run fails.
  fs::path createdTop;
  for (fs::path p = out.parent_path(); !p.empty() && !fs::exists(p); p = p.parent_path()) {
    createdTop = p;
    if (p == p.parent_path())
      break;
  }
  fs::create_directories(out.parent_path(), ec);
  const fs::path stage = stagingDir(out);
  fs::remove_all(stage, ec);
  if (!fs::create_directories(stage / "meshes", ec) || ec)
    throw InputError(out.string() + ": cannot create the output directory (" + ec.message() +
                     "); check that its parent is writable");
  struct Cleanup {
    fs::path p, createdTop;
    bool keep = false;
    ~Cleanup() {
      if (keep)
        return;
      std::error_code e;
      fs::remove_all(p, e);
      if (createdTop.empty())
        return;
      // Only folders this run made and left empty.
      for (auto it = fs::recursive_directory_iterator(createdTop, e); !e && it != fs::recursive_directory_iterator(); ++it)
        if (!it->is_directory())
          return;
      fs::remove_all(createdTop, e);
    }
  } cleanup{stage, createdTop};

  const int threads = options.threads >= 0 ? options.threads : sc.simulation.threads;
  std::unique_ptr<tbb::global_control> threadLimit;
  if (threads > 0)
    threadLimit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, threads);
  const bool progress = showProgress(options);

  nlohmann::json report;
  report["schema_version"] = kReportSchemaVersion;
  report["scenario"] = {{"name", sc.name}, {"description", sc.description}, {"file", sc.sourceName},
                        {"volume", sc.volume.sourceAsWritten}};
  nlohmann::json warnings = sc.warnings;
  StagePlan plan;

  // ---- plan -------------------------------------------------------------------------------
  const std::optional<Aabb> crop = cropRegion(sc);
  const bool hasCut = !sc.instruments.empty();
  plan.add("read", true);
  plan.add("crop", crop.has_value(), crop ? "" : "volume.crop is none: the whole volume is used");
  plan.add("classify", true);
  plan.add("mesh", true);
  plan.add("cut", hasCut, hasCut ? "" : "no instruments");
  plan.add("excise", sc.cut.excise.has_value(), sc.cut.excise ? "" : "no cut.excise section");
  plan.add("physics", sc.hasPhysics(), sc.hasPhysics() ? "" : "no simulation.physics section: the tissue is rigid");
  const bool plastic = sc.hasPhysics() && sc.hasPlasticity();
  plan.add("plasticity", plastic,
           plastic ? "" : (sc.hasPhysics() ? "no tissue has creep > 0" : "no physics"));
  plan.add("collision", false, "instrument-tissue contact is not simulated yet: the blade only cuts");
  plan.add("render", sc.hasRender(), sc.hasRender() ? "" : "no render section: no GL context was created");
  plan.add("score", true, "");
  plan.add("report", true);

  // ---- volume -----------------------------------------------------------------------------
  auto t0 = Clock::now();
  volumes::ReadOptions ro;
  ro.maxVoxels = sc.volume.maxVoxels;
  const volumes::Volume volume = volumes::readVolume(sc.volume.source, ro);
  for (const auto& w : volume.info.warnings)
    warnings.push_back(sc.volume.sourceAsWritten + ": " + w);
  plan.ms["read"] = msSince(t0);
  checkTargetInside(sc, volumes::worldBounds(volume));

  t0 = Clock::now();
  volumes::FieldOptions fo;
  fo.spacingMm = sc.simulation.spacingMm;
  if (crop) {
    volumes::WorldBox box;
    for (int a = 0; a < 3; ++a) {
      box.min[a] = crop->min[a];
      box.max[a] = crop->max[a];
    }
    fo.roi = box;
  }
  fo.tissues = tissueRanges(sc);
  volumes::SampledField field = volumes::sampleField(volume, fo);
  plan.ms["classify"] = msSince(t0);
  report["volume"] = {{"dims", volume.info.dims},
                      {"spacing_mm", volume.info.spacing},
                      {"units", volume.info.units},
                      {"lattice", field.dims},
                      {"cell_size_mm", field.cellSize()}};
  if (crop)
    report["volume"]["crop_mm"] = {crop->min.x(), crop->min.y(), crop->min.z(),
                                   crop->max.x(), crop->max.y(), crop->max.z()};

  // ---- mesh -------------------------------------------------------------------------------
  t0 = Clock::now();
  engine::LatticeFieldView view;
  view.dims = field.dims;
  view.indexToWorld = field.indexToWorld;
  view.values = field.values.data();
  view.labels = field.labels.empty() ? nullptr : field.labels.data();
  engine::MeshOptions mo;
  mo.iso = sc.surfaceIso();
  mo.materials = sc.materials();
  engine::TissueMap meshed = engine::TissueMap::fromLattice(view, mo);
  plan.ms["mesh"] = msSince(t0);
  const double mass0 = meshed.totalMass();
  const engine::SurfaceMesh surface0 = meshed.boundary();

  engine::SimulationOptions simOptions;
  simOptions.cut.mode = sc.cut.mode == CutDef::Mode::Snap ? engine::CutMode::Snap : engine::CutMode::Split;

  // ---- physics ----------------------------------------------------------------------------
  t0 = Clock::now();
  if (sc.hasPhysics()) {
    engine::SolverOptions so;
    so.dt = sc.simulation.dt;
    so.substeps = sc.simulation.substeps;
    so.iterations = sc.simulation.iterations;
    so.gravity = sc.simulation.gravity;
    so.clusters.count = std::size_t(std::max(0, sc.simulation.physics->clusters));
    so.clusters.radius = sc.simulation.physics->clusterRadiusMm;
    simOptions.physics = so;
  }
  engine::Simulation sim(std::move(meshed), simOptions);
  const engine::TissueMap& map = sim.map();
  const engine::Cutter& cutter = sim.cutter();
  const engine::Solver* solver = sim.solver();
  if (solver) {
    const engine::BodyDef& body = map.body();
    std::map<std::uint32_t, std::size_t> region;
    for (std::size_t r = 0; r < sc.simulation.physics->pins.size(); ++r)
      for (std::uint32_t p : pinnedParticles(sc.simulation.physics->pins[r], body))
        region.emplace(p, r);
    if (region.size() == body.particleCount())
      throw InputError(sc.sourceName + ": simulation.physics.pins hold every particle; nothing "
                       "could move. Pin only the borders");
    for (std::size_t r = 0; r < sc.simulation.physics->pins.size(); ++r) {
      bool any = false;
      for (const auto& [p, rr] : region)
        any |= rr == r;
      if (!any)
        warnings.push_back(sc.sourceName + ": simulation.physics.pins[" + std::to_string(r) +
                           "] holds no particle of the cropped body");
    }
    const auto& pins = sc.simulation.physics->pins;
    std::vector<engine::PinGroup> groups(pins.size());
    for (std::size_t r = 0; r < pins.size(); ++r)
      groups[r].offset = [&pins, r](double t) { return pins[r].offsetAt(t); };
    for (const auto& [p, r] : region)
      groups[r].particles.push_back(p);
    sim.setPins(std::move(groups));
    for (const auto& w : solver->warnings())
      warnings.push_back("physics: " + w);
    plan.ms["physics_setup"] = msSince(t0);
  }

  // ---- render -----------------------------------------------------------------------------
  std::unique_ptr<RenderStage> renderer;
  if (sc.hasRender()) {
    fs::create_directories(stage / "frames");
    renderer = makeRenderStage(sc, (stage / "frames").string());
  }

  // ---- the loop ---------------------------------------------------------------------------
  const double dt = sc.simulation.dt;
  const int steps = sc.simulation.steps;
  const double h = field.cellSize();
  std::vector<double> stepMs;
  stepMs.reserve(steps);
  double cutMs = 0, physicsMs = 0, renderMs = 0, bodyMs = 0;
  std::size_t splitCells = 0, dissociated = 0, skipped = 0;
  std::map<int, double> noGoFirst; // tissue -> first time a cut touched it
  bool touchedTissue = false;
  std::string unstable;
  engine::SurfaceMesh surface = surface0;
  bool surfaceStale = false;
  int frameIndex = 0;
  std::vector<std::pair<int, double>> frameTimes; // frame index, time
  double firstContact = -1;

  auto currentPositions = [&](const engine::SurfaceMesh& s) {
    std::vector<float> pos(s.positions.size() * 3);
    for (std::size_t i = 0; i < s.positions.size(); ++i) {
      const Eigen::Vector3d p = solver ? solver->positions()[s.vertexParticle[i]] : s.positions[i];
      for (int a = 0; a < 3; ++a)
        pos[3 * i + a] = float(p[a]);
    }
    return pos;
  };
  auto renderFrame = [&](double t) {
    const auto r0 = Clock::now();
    if (surfaceStale) {
      surface = map.boundary();
      surfaceStale = false;
      renderer->setTopology(surface);
    }
    std::vector<BladePose> blades;
    for (const auto& ins : sc.instruments)
      blades.push_back(ins.trajectory.poseAt(t));
    std::vector<float> strain;
    if (solver && renderer->wantsStrain()) {
      const std::vector<double> perParticle = solver->strain();
      strain.reserve(surface.vertexParticle.size());
      for (std::uint32_t p : surface.vertexParticle)
        strain.push_back(p < perParticle.size() ? float(perParticle[p]) : 0.0f);
    }
    renderer->frame(frameIndex, t, currentPositions(surface), blades, strain);
    frameTimes.push_back({frameIndex, t});
    ++frameIndex;
    renderMs += msSince(r0);
  };
  if (renderer) {
    renderer->setTopology(surface);
    renderFrame(0.0);
  }

  for (int s = 0; s < steps && unstable.empty(); ++s) {
    const auto s0 = Clock::now();
    const double ta = s * dt, tb = (s + 1) * dt;
    const auto c0 = Clock::now();
    std::vector<engine::SweptTriangle> tris;
    if (hasCut)
      for (const auto& ins : sc.instruments)
        for (const EdgeQuad& q : ins.trajectory.sweep(ta, tb, 0.5 * h)) {
          tris.push_back({q.corners[0], q.corners[1], q.corners[2]});
          tris.push_back({q.corners[0], q.corners[2], q.corners[3]});
        }
    cutMs += msSince(c0);
    // Cut, topology change and physics, in that order.
    const engine::StepResult sr = sim.step(tb, tris);
    cutMs += sr.cutMs;
    bodyMs += sr.topologyMs;
    physicsMs += sr.physicsMs;
    if (!sr.unstable.empty())
      unstable = sr.unstable;
    if (hasCut) {
      const engine::CutChange& ch = sr.cut;
      splitCells += ch.splitCells;
      dissociated += ch.dissociatedFaces;
      skipped += ch.skippedCells;
      if (ch.topologyChanged() || ch.waitingCells > 0) {
        if (!touchedTissue)
          firstContact = tb;
        touchedTissue = true;
      }
      if (ch.topologyChanged()) {
        surfaceStale = true;
        const std::vector<std::uint8_t>& tissueOf = map.cellTissues();
        for (const auto* list : {&ch.changedCells, &ch.newCells})
          for (std::uint32_t c : *list)
            if (sc.tissues[tissueOf[c]].noGo && !noGoFirst.count(tissueOf[c]))
              noGoFirst[tissueOf[c]] = tb;
      }
    }
    stepMs.push_back(msSince(s0));
    if (renderer && unstable.empty() && ((s + 1) % sc.render->everySteps == 0 || s + 1 == steps))
      renderFrame(tb);
    if (progress && (s % 10 == 0 || s + 1 == steps)) {
      std::fprintf(stderr, "\r  step %d/%d  t = %.2f s  split cells %zu", s + 1, steps, tb, splitCells);
      std::fflush(stderr);
    }
  }
  if (progress)
    std::fprintf(stderr, "\n");
  plan.ms["cut"] = cutMs;
  plan.ms["physics"] = physicsMs + bodyMs;
  plan.ms["render"] = renderMs;
  if (hasCut && !touchedTissue)
    warnings.push_back("the blade never touched the tissue: check the trajectory against the "
                       "volume (its world bounds are in report.volume)");

  // Excision at the end of the cut: isolate the region and remove it.
  if (sc.cut.excise) {
    const auto e0 = Clock::now();
    const ExciseDef& ex = *sc.cut.excise;
    const Eigen::Vector3d down = sc.target ? sc.target->depthDirection : Eigen::Vector3d(0, 0, -1);
    auto inside = [&](const Eigen::Vector3d& c) {
      if (ex.kind == ExciseDef::Kind::Box)
        return ex.box.contains(c);
      // Prism under a closed loop: depth along `down`, inside the loop in the plane across it.
      const double top = ex.loop.front().dot(-down);
      const double depth = top - c.dot(-down);
      if (depth < 0 || depth > ex.depthMm)
        return false;
      Eigen::Vector3d u = down.unitOrthogonal(), v = down.cross(u);
      bool in = false;
      const double px = c.dot(u), py = c.dot(v);
      for (std::size_t i = 0, j = ex.loop.size() - 1; i < ex.loop.size(); j = i++) {
        const double xi = ex.loop[i].dot(u), yi = ex.loop[i].dot(v), xj = ex.loop[j].dot(u), yj = ex.loop[j].dot(v);
        if ((yi > py) != (yj > py) && px < (xj - xi) * (py - yi) / (yj - yi) + xi)
          in = !in;
      }
      return in;
    };
    // Remove the pieces the cuts freed that lie in the region (by volume), never the largest.
    const std::vector<int> piece = cutter.pieceOfCells();
    std::map<int, std::pair<double, double>> volumeInOut; // piece -> (inside, total) mm^3
    const std::vector<double>& cellVolume = map.cellVolumes();
    for (std::uint32_t c = 0; c < piece.size(); ++c) {
      if (piece[c] < 0)
        continue;
      auto& [in, all] = volumeInOut[piece[c]];
      all += cellVolume[c];
      if (inside(cutter.cellCentroid(c)))
        in += cellVolume[c];
    }
    int largest = -1;
    for (const auto& [p, v] : volumeInOut)
      if (largest < 0 || v.second > volumeInOut[largest].second)
        largest = p;
    std::vector<std::uint32_t> doomed;
    double removedVolume = 0;
    for (std::uint32_t c = 0; c < piece.size(); ++c)
      if (piece[c] >= 0 && piece[c] != largest && volumeInOut[piece[c]].first > 0.5 * volumeInOut[piece[c]].second) {
        doomed.push_back(c);
        removedVolume += cellVolume[c];
      }
    const engine::CutChange ch = sim.excise(doomed);
    report["excision"] = {{"removed_cells", ch.removedCells.size()}, {"removed_volume_mm3", removedVolume}};
    if (doomed.empty())
      warnings.push_back("cut.excise: no piece inside the region was cut free, so nothing was removed");
    surfaceStale = true;
    plan.ms["excise"] = msSince(e0);
  }

  // ---- score ------------------------------------------------------------------------------
  t0 = Clock::now();
  if (surfaceStale) {
    surface = map.boundary();
    surfaceStale = false;
  }
  const TriangleSoup achieved = cutWalls(surface);
  const FieldSampler sampler(field);
  const TriangleSoup swept = sweptInsideTissue(cutter.sweptSurface(), sampler, sc.surfaceIso(), 0.5 * h);
  const double tolerance = sc.target ? sc.target->toleranceMm : 1.0;
  nlohmann::json cut;
  cut["mode"] = sc.cut.mode == CutDef::Mode::Snap ? "snap" : "split";
  cut["split_cells"] = splitCells;
  cut["dissociated_faces"] = dissociated;
  cut["unsupported_cells"] = skipped;
  cut["achieved_area_mm2"] = soupArea(achieved);
  cut["swept_area_in_tissue_mm2"] = soupArea(swept);
  if (!achieved.empty() || !swept.empty()) {
    DistanceOptions d;
    d.toleranceMm = tolerance;
    d.spacingMm = std::min(tolerance, h) / 4;
    cut["fidelity"] = toJson(scoreFidelity(achieved, swept, d));
  }
  double score = 0;
  if (sc.target) {
    PlannedIncision pi;
    pi.path = sc.target->path;
    pi.depthMm = sc.target->depthMm;
    pi.toleranceMm = sc.target->toleranceMm;
    pi.defaultInward = sc.target->depthDirection;
    std::vector<NoGoFaces> noGo;
    for (std::size_t i = 0; i < sc.tissues.size(); ++i)
      if (sc.tissues[i].noGo) {
        NoGoFaces f;
        f.name = sc.tissues[i].name;
        f.faces = cutWalls(surface, int(i));
        const double first = noGoFirst.count(int(i)) ? noGoFirst[int(i)] : (f.faces.empty() ? INFINITY : sc.simulation.duration);
        f.creationTimesS.assign(f.faces.triangles.size(), first);
        noGo.push_back(f);
      }
    const AccuracyResult acc = scoreAccuracy(achieved, pi, noGo);
    cut["accuracy"] = toJson(acc);
    score = acc.score;
    report["score"] = score;
    report["score_formula"] = "100*(0.30*completeness + 0.20*precision + 0.20*(1-min(1,mean/tol)) + "
                              "0.20*(1-min(1,mean|depth error|/tol)) + 0.10*(1-min(1,damage/planned area))); "
                              "0 for no cut; at most 40 if a no-go structure was touched";
    engine::writeSurfaceMesh(soupToMesh(buildPlannedSurface(pi), 0), (stage / "meshes" / "planned.vtp").string());
  } else {
    report["score"] = nullptr;
  }
  report["cut"] = cut;
  plan.ms["score"] = msSince(t0);

  // ---- meshes, topology, timing -----------------------------------------------------------
  t0 = Clock::now();
  engine::writeSurfaceMesh(soupToMesh(achieved, std::uint8_t(engine::FaceTag::CutWall)),
                           (stage / "meshes" / "cut_walls.vtp").string());
  {
    TriangleSoup all;
    for (const auto& t : cutter.sweptSurface()) {
      const std::uint32_t b = std::uint32_t(all.vertices.size());
      all.vertices.insert(all.vertices.end(), {t[0], t[1], t[2]});
      all.triangles.push_back({b, b + 1, b + 2});
    }
    engine::writeSurfaceMesh(soupToMesh(all, 0), (stage / "meshes" / "swept.vtp").string());
  }
  engine::SurfaceMesh final = surface;
  if (solver)
    for (std::size_t i = 0; i < final.positions.size(); ++i)
      final.positions[i] = solver->positions()[final.vertexParticle[i]];
  std::vector<engine::PointScalars> scalars;
  if (solver) {
    const std::vector<double> strain = solver->strain();
    engine::PointScalars ps{"strain", {}};
    for (std::uint32_t p : final.vertexParticle)
      ps.values.push_back(p < strain.size() ? float(strain[p]) : 0.0f);
    scalars.push_back(ps);
  }
  engine::writeSurfaceMesh(final, (stage / "meshes" / "surface_final.vtp").string(), scalars);

  const engine::MapCounts counts = map.counts();
  const bool valid = map.cgalValid();
  report["topology"] = {{"cells", counts.cells},
                        {"darts", counts.darts},
                        {"particles", counts.vertices},
                        {"edges", counts.edges},
                        {"boundary_faces", counts.boundaryFaces},
                        {"pieces", cutter.countPieces()},
                        {"valid", valid},
                        {"mass_g", map.totalMass()},
                        {"mass_initial_g", mass0},
                        {"mass_relative_change", mass0 > 0 ? (map.totalMass() - mass0) / mass0 : 0.0}};
  plan.ms["report"] = msSince(t0);

  if (solver) {
    const auto& c = solver->counters();
    report["stability"] = {{"nan_count", c.nanCount},
                           {"inverted_clusters", c.invertedClusters},
                           {"degenerate_clusters", c.degenerateClusters},
                           {"pseudo_inverse_clamps", c.pseudoInverseClamps},
                           {"speed_limit_hits", c.speedLimitHits},
                           {"max_speed_mm_s", num(c.maxSpeed)},
                           {"kinetic_energy_g_mm2_s2", num(c.kineticEnergy)},
                           {"energy_drift_g_mm2_s2", num(c.energyDrift)},
                           {"steps_rerun", c.stepsRerun},
                           {"reclusterings", c.reclusterings},
                           {"clusters", solver->clusterCount()},
                           {"memberships", solver->membershipCount()},
                           {"plastic_stage_ran", c.plasticStageRan}};
    if (!unstable.empty())
      report["stability"]["stopped"] = {{"step", solver->stepIndex()}, {"reason", unstable}};
  }
  if (renderer) {
    const nlohmann::json r = renderer->finish();
    report["render"] = r;
    nlohmann::json keys = nlohmann::json::array();
    if (!frameTimes.empty()) {
      auto frameAt = [&](double t) {
        int best = frameTimes.front().first;
        double bestD = INFINITY;
        for (const auto& [i, ft] : frameTimes)
          if (std::abs(ft - t) < bestD) {
            bestD = std::abs(ft - t);
            best = i;
          }
        return best;
      };
      const double end = frameTimes.back().second;
      const double contact = firstContact >= 0 ? firstContact : 0.0;
      keys.push_back({{"label", "first contact"}, {"frame", frameAt(contact)}});
      keys.push_back({{"label", "mid-cut"}, {"frame", frameAt(0.5 * (contact + end))}});
      keys.push_back({{"label", "final"}, {"frame", frameTimes.back().first}});
    }
    report["render"]["key_frames"] = keys;
  }

  report["stages"] = plan.list;
  nlohmann::json timing;
  timing["wall_s"] = std::chrono::duration<double>(Clock::now() - wall0).count();
  for (const auto& [k, v] : plan.ms)
    timing["stage_ms"][k] = v;
  timing["steps"] = stepMs.size();
  timing["step_ms_p50"] = percentile(stepMs, 0.5);
  timing["step_ms_p99"] = percentile(stepMs, 0.99);
  timing["step_ms"] = stepMs;
  timing["threads"] = threads;
  report["timing"] = timing;
  report["warnings"] = warnings;

  writeFileAtomically(stage / "report.json", [&](std::ostream& o) { o << report.dump(2) << '\n'; });
  if (sc.report.html)
    writeFileAtomically(stage / "report.html", [&](std::ostream& o) { o << reportHtml(report, stage.string()); });

  // Publish the directory in one rename.
  if (fs::exists(out))
    fs::remove_all(out);
  fs::rename(stage, out, ec);
  if (ec)
    throw InputError(out.string() + ": cannot move the finished run into place: " + ec.message());
  cleanup.keep = true;

  RunResult result;
  result.report = report;
  result.exitCode = unstable.empty() ? 0 : 3;
  return result;
}

} // namespace incise::scenarios
