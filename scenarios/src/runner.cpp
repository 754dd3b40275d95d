// The run: plan -> scene (read, crop, classify, mesh) -> simulate (cut, topology, physics,
// frames) -> excise -> score -> write. Each part is a function of its own; the report is one
// typed struct that they fill in turn.
#include "incise/scenarios/runner.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <map>
#include <set>

#include <Eigen/Dense>
#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/base/stopwatch.h"
#include "incise/engine/clusters.h"
#include "incise/engine/mesh_io.h"
#include "incise/engine/plausibility.h"
#include "incise/engine/simulation.h"
#include "incise/scenarios/field_view.h"
#include "incise/scenarios/plan.h"
#include "incise/scenarios/recorded_trajectory.h"
#include "incise/volumes/field.h"
#include "incise/volumes/volume.h"
#include "boundary.h"
#include "freed_pieces.h"
#include "holding.h"
#include "kinematics_run.h"
#include "memory_check.h"
#include "output_dir.h"
#include "render_stage.h"
#include "wound.h"

namespace fs = std::filesystem;

namespace incise::scenarios {

/// The sampled (cropped, resampled) volume a run meshes and scores on.
struct Scene {
  volumes::SampledField field;
  double cellSize = 1.0; ///< mm
  Aabb bounds;           ///< the volume's world bounds, mm
  LatticePlacement lattice; ///< for the anatomical boundary conditions
};

/// A scene and its mesh made once; the report sections meshing fills, to start each run's report.
struct SharedScene {
  Scene scene;
  std::optional<engine::TissueMap> map; ///< taken by the run that uses it
  RunReport prefix;                     ///< volume, warnings, stage times and initial mass
  std::vector<Stage> done;              ///< the stages preparing it ran
  double ms = 0;
};

void SharedSceneDeleter::operator()(SharedScene* scene) const { delete scene; }
double sharedSceneMs(const SharedScene& scene) { return scene.ms; }

namespace {

using Clock = std::chrono::steady_clock;

/// SIGINT and SIGTERM during a run: the first asks the loop to stop after the current step
/// (the run then writes what it has and exits 128 + the signal); a second one ends the
/// process as the signal normally would.
volatile std::sig_atomic_t gStopSignal = 0;

extern "C" void onStopSignal(int sig) {
  if (gStopSignal != 0) {
    ::signal(sig, SIG_DFL);
    ::raise(sig);
    return;
  }
  gStopSignal = sig;
}

/// Installs the stop handlers for the life of a run and restores the previous ones.
class StopSignals {
public:
  StopSignals() {
    gStopSignal = 0;
    struct sigaction sa {};
    sa.sa_handler = onStopSignal;
    sigemptyset(&sa.sa_mask);
    ::sigaction(SIGINT, &sa, &oldInt_);
    ::sigaction(SIGTERM, &sa, &oldTerm_);
  }
  ~StopSignals() {
    ::sigaction(SIGINT, &oldInt_, nullptr);
    ::sigaction(SIGTERM, &oldTerm_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;
  static int received() { return int(gStopSignal); }

private:
  struct sigaction oldInt_ {}, oldTerm_ {};
};

/// The stages that actually executed, so the report's stages are the plan as executed.
struct Executed {
  std::set<Stage> stages;
  void mark(Stage s) { stages.insert(s); }
};

// ---- scene: read, crop, classify, mesh ------------------------------------------------------

Scene prepareScene(const Scenario& sc, const StagePlan& plan, RunReport& report, Executed& done) {
  auto t0 = Clock::now();
  volumes::ReadOptions ro;
  ro.maxVoxels = sc.volume.maxVoxels;
  const volumes::Volume volume = volumes::readVolume(sc.volume.source, ro);
  for (const auto& w : volume.info.warnings)
    report.warnings.push_back(sc.volume.sourceAsWritten + ": " + w);
  report.timing.stageMs["read"] = msSince(t0);
  done.mark(Stage::Read);
  checkTargetInside(sc, volumes::worldBounds(volume));

  t0 = Clock::now();
  // The plan decides the crop; fieldOptions() gives the box it names.
  volumes::FieldOptions fo = fieldOptions(sc);
  const std::optional<Aabb> crop = plan.runs(Stage::Crop) ? cropRegion(sc) : std::nullopt;
  if (!crop)
    fo.roi.reset();
  else
    done.mark(Stage::Crop);
  Scene scene;
  const volumes::WorldBox wb = volumes::worldBounds(volume);
  scene.bounds.min = Eigen::Vector3d(wb.min[0], wb.min[1], wb.min[2]);
  scene.bounds.max = Eigen::Vector3d(wb.max[0], wb.max[1], wb.max[2]);
  scene.field = volumes::sampleField(volume, fo);
  scene.cellSize = scene.field.cellSize();
  checkIsoInRange(sc, scene.field.values, scene.field.dims);
  scene.lattice.indexToWorld = scene.field.indexToWorld;
  scene.lattice.dims = scene.field.dims;
  scene.lattice.cellSizeMm = scene.cellSize;
  const volumes::WorldBox bounds = volumes::worldBounds(volume);
  scene.lattice.volumeBounds = {bounds.min[0], bounds.min[1], bounds.min[2], bounds.max[0], bounds.max[1], bounds.max[2]};
  report.timing.stageMs["classify"] = msSince(t0);
  done.mark(Stage::Classify);

  VolumeSection& v = report.volume;
  v.dims = volume.info.dims;
  v.spacingMm = volume.info.spacing;
  v.units = volume.info.units;
  v.lattice = scene.field.dims;
  v.cellSizeMm = scene.cellSize;
  if (crop)
    v.cropMm = std::array<double, 6>{crop->min.x(), crop->min.y(), crop->min.z(),
                                     crop->max.x(), crop->max.y(), crop->max.z()};
  return scene;
}

/// Warns for each target path point farther than the target's tolerance from the tissue's
/// outer surface (the plan is meant to be drawn on the skin).
void checkTargetOnSurface(const Scenario& sc, const engine::SurfaceMesh& surface, RunReport& report) {
  if (!sc.target)
    return;
  TriangleSoup skin;
  skin.vertices = surface.positions;
  for (std::size_t t = 0; t < surface.triangles.size(); ++t)
    if (surface.triangleTag[t] == std::uint8_t(engine::FaceTag::Surface))
      skin.triangles.push_back(surface.triangles[t]);
  if (skin.empty())
    return;
  const TriangleBvh bvh(skin);
  const Target& target = *sc.target;
  for (std::size_t i = 0; i < target.path.size(); ++i) {
    const double d = bvh.nearest(target.path[i]).distanceMm;
    if (d <= target.toleranceMm)
      continue;
    const std::string where = i < target.pointWhere.size() ? target.pointWhere[i] : sc.sourceName;
    char buf[200];
    std::snprintf(buf, sizeof buf, "%.3g mm from the tissue surface, more than the target's tolerance (%.3g mm)",
                  d, target.toleranceMm);
    report.warnings.push_back(where + ": target.path[" + std::to_string(i) + "] lies " + buf +
                              "; move the point onto the skin");
  }
}

/// Refuses a scene whose map and solver will not fit in memory (cells estimated as the lattice
/// samples inside the outer surface).
void checkSceneFits(const Scenario& sc, const Scene& scene) {
  const float iso = sc.surfaceIso();
  std::size_t inside = 0;
  for (float v : scene.field.values) inside += v >= iso ? 1 : 0;
  checkRunFits(inside, scene.cellSize, availableMemoryBytes(), sc.sourceName + ": simulation.spacing_mm");
}

engine::TissueMap meshScene(const Scenario& sc, const Scene& scene, RunReport& report, Executed& done) {
  const auto t0 = Clock::now();
  engine::MeshOptions mo;
  mo.iso = sc.surfaceIso();
  mo.materials = sc.materials();
  engine::TissueMap map = engine::TissueMap::fromLattice(latticeView(scene.field), mo);
  report.timing.stageMs["mesh"] = msSince(t0);
  report.topology.massInitialG = map.totalMass();
  done.mark(Stage::Mesh);
  checkTargetOnSurface(sc, map.boundary(), report);
  return map;
}

// ---- simulation set-up -----------------------------------------------------------------------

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

/// The pin groups: the scenario's regions (the first region that holds a particle owns it),
/// then the anatomical holds (crop faces, rigid tissue, bone gaps, support), each one group.
std::vector<engine::PinGroup> pinGroups(const Scenario& sc, const engine::BodyDef& body, const LatticePlacement& lattice,
                                        const GapProbe* probe, RunReport& report) {
  const auto& pins = sc.simulation.physics->pins;
  std::vector<engine::PinGroup> groups(pins.size());
  std::vector<std::uint8_t> taken(body.particleCount(), 0);
  BoundarySection section;
  section.anatomical = sc.simulation.physics->anatomicalBoundary;
  for (std::size_t r = 0; r < pins.size(); ++r) {
    for (std::uint32_t p : pinnedParticles(pins[r], body))
      if (!taken[p]) {
        taken[p] = 1;
        groups[r].particles.push_back(p);
      }
    if (groups[r].particles.empty())
      report.warnings.push_back(sc.sourceName + ": simulation.physics.pins[" + std::to_string(r) +
                                "] holds no particle of the cropped body");
    section.scenarioPinParticles += groups[r].particles.size();
    const PinRegion* region = &pins[r];
    groups[r].offset = [region](double t) { return region->offsetAt(t); };
  }
  AnatomicalHolds holds = anatomicalHolds(sc, body, lattice, taken, probe);
  section.cropFaceParticles = holds.cropFaces.size();
  section.cropFaces = holds.perFace;
  section.rigidParticles = holds.rigid.size();
  section.boneGapParticles = holds.boneGap.size();
  section.supportParticles = holds.support.size();
  for (std::vector<std::uint32_t>* held : {&holds.cropFaces, &holds.rigid, &holds.boneGap, &holds.support})
    if (!held->empty()) {
      engine::PinGroup g;
      g.particles = std::move(*held);
      groups.push_back(std::move(g));
    }
  if (std::all_of(taken.begin(), taken.end(), [](std::uint8_t t) { return t != 0; }))
    throw InputError(sc.sourceName + ": simulation.physics.pins and the anatomical boundary conditions hold "
                     "every particle; nothing could move. Pin only the borders, enlarge volume.margin_mm or "
                     "set simulation.physics.boundary: none");
  if (section.heldParticles() == 0 && sc.simulation.gravity.norm() > 0)
    report.warnings.push_back(sc.sourceName + ": nothing holds the body (no pins, no crop face through tissue, "
                              "no rigid tissue, no support): it falls under gravity; add simulation.physics.support "
                              "or pins");
  report.boundary = section;
  return groups;
}

engine::SimulationOptions simulationOptions(const Scenario& sc, const StagePlan& plan) {
  engine::SimulationOptions o;
  o.cut.mode = sc.cut.mode == CutDef::Mode::Snap ? engine::CutMode::Snap : engine::CutMode::Split;
  o.cutWhereTissueIs = sc.cut.followTissue;
  if (plan.runs(Stage::Physics)) {
    engine::SolverOptions so;
    so.dt = sc.simulation.dt;
    so.substeps = sc.simulation.substeps;
    so.iterations = sc.simulation.iterations;
    so.cgIterations = sc.simulation.cgIterations;
    so.gravity = sc.simulation.gravity;
    so.clusters.count = std::size_t(std::max(0, sc.simulation.physics->clusters));
    so.clusters.radius = sc.simulation.physics->clusterRadiusMm;
    o.physics = so;
    o.selfCollision = sc.simulation.physics->wallContact;
  }
  return o;
}

/// Per cell, the gradient of the volume's values at its centroid (central differences a cell
/// apart): across the tissue's surfaces, for prestrain along the surface.
std::vector<Eigen::Vector3d> cellSurfaceNormals(const engine::BodyDef& body, const volumes::SampledField& field,
                                                double h) {
  std::vector<Eigen::Vector3d> out(body.cellCount(), Eigen::Vector3d::Zero());
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, out.size(), 256), [&](const auto& r) {
    for (std::size_t c = r.begin(); c != r.end(); ++c) {
      if (body.cellOffsets[c + 1] == body.cellOffsets[c]) continue;
      const Eigen::Vector3d x = engine::cellCentroid(body, static_cast<std::uint32_t>(c));
      for (int a = 0; a < 3; ++a) {
        Eigen::Vector3d lo = x, hi = x;
        lo[a] -= h;
        hi[a] += h;
        out[c][a] = double(volumes::sampleAt(field, {hi.x(), hi.y(), hi.z()})) -
                    double(volumes::sampleAt(field, {lo.x(), lo.y(), lo.z()}));
      }
    }
  });
  return out;
}

std::unique_ptr<engine::Simulation> makeSimulation(const Scenario& sc, const StagePlan& plan, const Scene& scene,
                                                   engine::TissueMap map, RunReport& report) {
  const auto t0 = Clock::now();
  engine::SimulationOptions options = simulationOptions(sc, plan);
  const auto& materials = map.body().materials;
  if (options.physics && std::any_of(materials.begin(), materials.end(),
                                     [](const engine::Material& m) { return m.prestrainAlongSurface > 0.0; }))
    options.physics->cellSurfaceNormals = cellSurfaceNormals(map.body(), scene.field, scene.cellSize);
  auto sim = std::make_unique<engine::Simulation>(std::move(map), options);
  if (const engine::Solver* solver = sim->solver()) {
    const PhysicsDef& physics = *sc.simulation.physics;
    const bool gaps = physics.anatomicalBoundary && physics.boneGapMm > 0;
    const engine::SurfaceMesh rest = gaps ? sim->map().boundary() : engine::SurfaceMesh{};
    const GapProbe probe{rest, scene.field};
    sim->setPins(pinGroups(sc, sim->map().body(), scene.lattice, gaps ? &probe : nullptr, report));
    for (const auto& w : solver->warnings())
      report.warnings.push_back("physics: " + w);
    report.timing.stageMs["physics_setup"] = msSince(t0);
  }
  return sim;
}

// ---- the step loop ---------------------------------------------------------------------------

/// What the loop learnt that later parts need.
struct LoopOutcome {
  std::string unstable;                     ///< why the solver gave up or the physics failed a check
  std::optional<engine::PlausibilityValue> implausible; ///< the check that failed, if one did
  std::vector<engine::PlausibilityValue> plausibility;  ///< each check's peak over the run
  double firstContact = -1;                 ///< s, first step the blade changed or entered a cell
  std::map<int, double> noGoFirst;          ///< tissue -> first time a cut touched it, s
  std::vector<std::pair<int, double>> frameTimes; ///< frame index, time
  bool surfaceStale = false;                ///< the boundary changed since the last frame
};

/// Draws frames of the current state on demand.
class FrameDrawer {
public:
  FrameDrawer(const Scenario& sc, RenderStage& renderer, const engine::Simulation& sim)
      : sc_(sc), renderer_(renderer), sim_(sim) {
    surface_ = sim.map().boundary();
    renderer_.setTopology(surface_);
    if (sc.target)
      anchorPlan(sc.target->path);
  }
  void topologyChanged() { stale_ = true; }
  double ms() const { return ms_; }

  void draw(double t, LoopOutcome& outcome) {
    const auto r0 = Clock::now();
    if (stale_) {
      surface_ = sim_.map().boundary();
      stale_ = false;
      renderer_.setTopology(surface_);
    }
    std::vector<BladePose> blades;
    std::vector<InstrumentBox> boxes;
    for (const auto& ins : sc_.instruments) {
      if (ins.cuts())
        blades.push_back(ins.trajectory.poseAt(t));
      if (const auto& b = ins.contact) {
        const engine::ObstaclePose pose = instrumentBoxPose(ins, b->lo, b->hi, t);
        boxes.push_back({pose.centre, pose.axes, instrumentBoxHalfExtents(b->lo, b->hi, b->thicknessMm)});
      }
      if (const auto& g = ins.grasp) { // the jaws: two thin plates either side of what they hold
        const engine::ObstaclePose pose = instrumentBoxPose(ins, g->lo, g->hi, t);
        const double plate = 0.3;
        for (double side : {-1.0, 1.0})
          boxes.push_back({pose.centre + side * (0.5 * g->depthMm + plate) * pose.axes.col(2), pose.axes,
                           instrumentBoxHalfExtents(g->lo, g->hi, 2 * plate)});
      }
    }
    const std::vector<Eigen::Vector3d>& x = sim_.positions();
    std::vector<float> pos(surface_.positions.size() * 3);
    for (std::size_t i = 0; i < surface_.positions.size(); ++i)
      for (int a = 0; a < 3; ++a)
        pos[3 * i + a] = float(x[surface_.vertexParticle[i]][a]);
    std::vector<float> strain;
    if (sim_.solver() && renderer_.wantsStrain()) {
      const std::vector<double> perParticle = sim_.solver()->strain();
      strain.reserve(surface_.vertexParticle.size());
      for (std::uint32_t p : surface_.vertexParticle)
        strain.push_back(p < perParticle.size() ? float(perParticle[p]) : 0.0f);
    }
    if (!planAnchors_.empty()) {
      std::vector<Eigen::Vector3d> plan;
      for (const PlanAnchor& a : planAnchors_)
        plan.push_back(0.5 * (x[a.particles[0]] + x[a.particles[1]]) + a.offset);
      renderer_.setPlanLine(plan);
    }
    renderer_.frame(index_, t, pos, blades, boxes, strain);
    outcome.frameTimes.push_back({index_, t});
    ++index_;
    ms_ += msSince(r0);
  }

private:
  /// Each point of the plan line (every 0.5 mm) follows the middle of the nearest skin vertex
  /// on either side of the planned cut (one vertex where a side has none), so the line stays
  /// between the lips as the wound opens, and on the skin where no cut runs.
  void anchorPlan(const std::vector<Eigen::Vector3d>& path) {
    std::vector<std::uint32_t> skin;
    for (std::size_t t = 0; t < surface_.triangles.size(); ++t)
      if (surface_.triangleTag[t] == std::uint8_t(engine::FaceTag::Surface))
        skin.insert(skin.end(), surface_.triangles[t].begin(), surface_.triangles[t].end());
    std::sort(skin.begin(), skin.end());
    skin.erase(std::unique(skin.begin(), skin.end()), skin.end());
    if (skin.empty())
      return;
    const Eigen::Vector3d down = sc_.target->depthDirection;
    for (std::size_t i = 0; i + 1 < path.size(); ++i) {
      const Eigen::Vector3d across = (path[i + 1] - path[i]).cross(down).normalized();
      const int n = std::max(1, int(std::ceil((path[i + 1] - path[i]).norm() / 0.5)));
      for (int k = 0; k <= n; ++k) {
        if (k == n && i + 2 < path.size())
          continue; // the next segment starts here
        const Eigen::Vector3d p = path[i] + (path[i + 1] - path[i]) * (double(k) / n);
        std::array<std::uint32_t, 2> best{kNoVertex, kNoVertex}; // nearest on the - and + side
        for (std::uint32_t v : skin) {
          // A vertex within a tenth of a cell of the planned cut may be taken onto the cut
          // and end up on either lip: not a side's witness.
          const double side = (surface_.positions[v] - p).dot(across);
          if (std::abs(side) < 0.1 * sc_.simulation.spacingMm) continue;
          std::uint32_t& b = best[side >= 0 ? 1 : 0];
          if (b == kNoVertex || (surface_.positions[v] - p).squaredNorm() < (surface_.positions[b] - p).squaredNorm())
            b = v;
        }
        for (int side = 0; side < 2; ++side)
          if (best[side] == kNoVertex) best[side] = best[1 - side];
        const Eigen::Vector3d mid = 0.5 * (surface_.positions[best[0]] + surface_.positions[best[1]]);
        // A fifth of a millimetre outside the skin, so that the surface does not hide it.
        planAnchors_.push_back({{surface_.vertexParticle[best[0]], surface_.vertexParticle[best[1]]},
                                p - 0.2 * down - mid});
      }
    }
  }

  static constexpr std::uint32_t kNoVertex = 0xffffffffu;
  struct PlanAnchor {
    std::array<std::uint32_t, 2> particles; ///< followed: the line point is their middle
    Eigen::Vector3d offset;                 ///< from that middle at rest, mm
  };
  const Scenario& sc_;
  RenderStage& renderer_;
  const engine::Simulation& sim_;
  std::vector<PlanAnchor> planAnchors_;
  engine::SurfaceMesh surface_;
  bool stale_ = false;
  int index_ = 0;
  double ms_ = 0;
};

/// The instruments' cutting edges over [ta, tb], sampled so no edge end moves more than
/// @p maxStep mm between poses.
std::vector<engine::InstrumentMotion> instrumentMotion(const Scenario& sc, double ta, double tb,
                                                       double maxStep) {
  std::vector<engine::InstrumentMotion> out;
  for (const auto& ins : sc.instruments) {
    engine::InstrumentMotion m;
    if (!ins.cuts()) { // it only pushes: no edge sweeps anything
      out.push_back(std::move(m));
      continue;
    }
    for (const EdgeQuad& q : ins.trajectory.sweep(ta, tb, maxStep)) {
      if (m.poses.empty())
        m.poses.push_back({q.corners[0], q.corners[1]});
      m.poses.push_back({q.corners[3], q.corners[2]});
    }
    out.push_back(std::move(m));
  }
  return out;
}

/// The contact bodies of the instruments that have one, posed at @p ta and @p tb.
std::vector<engine::Obstacle> instrumentObstacles(const Scenario& sc, double ta, double tb) {
  std::vector<engine::Obstacle> out;
  for (const auto& ins : sc.instruments) {
    if (!ins.contact)
      continue;
    const ContactBody& b = *ins.contact;
    engine::Obstacle o;
    o.halfExtents = instrumentBoxHalfExtents(b.lo, b.hi, b.thicknessMm);
    o.friction = b.friction;
    o.start = instrumentBoxPose(ins, b.lo, b.hi, ta);
    o.end = instrumentBoxPose(ins, b.lo, b.hi, tb);
    out.push_back(o);
  }
  return out;
}

/// Adds one step's contacts to the report's collision section.
void addContact(const engine::StepResult& r, RunReport& report) {
  CollisionSection& k = report.collision ? *report.collision : report.collision.emplace();
  ++k.steps;
  k.maxContacts = std::max(k.maxContacts, r.contact.contacts);
  k.crossings += r.contact.crossings;
  k.maxPenetrationMm = std::max(k.maxPenetrationMm, r.contact.maxPenetrationMm);
  k.edgePushes += r.contact.edgeContacts;
  k.trianglePushes += r.contact.triangleContacts;
  k.wallContacts += r.selfContact.contacts;
  k.wallMaxPenetrationMm = std::max(k.wallMaxPenetrationMm, r.selfContact.maxPenetrationMm);
  report.timing.stageMs["collision"] += r.collisionMs;
}

bool insideExcision(const ExciseDef& ex, const Eigen::Vector3d& down, const Eigen::Vector3d& c);

/// Removes the pieces the step cut free of everything that holds the body (they would fall for
/// ever); those inside cut.excise count as the excision. Returns whether it removed any.
bool dropFreedPieces(const Scenario& sc, engine::Simulation& sim, double t, RunReport& report) {
  std::function<bool(const Eigen::Vector3d&)> reserved;
  if (sc.cut.excise) {
    const ExciseDef* ex = &*sc.cut.excise;
    const Eigen::Vector3d down = sc.target ? sc.target->depthDirection : Eigen::Vector3d(0, 0, -1);
    reserved = [ex, down](const Eigen::Vector3d& c) { return insideExcision(*ex, down, c); };
  }
  const std::vector<FreedPiece> freed = removeFreedPieces(sim, t, reserved);
  for (const FreedPiece& f : freed) {
    if (!f.inExcision) {
      report.freedPieces.push_back(f);
      continue;
    }
    ExcisionSection& e = report.excision ? *report.excision : report.excision.emplace();
    e.removedCells += f.cells;
    e.removedVolumeMm3 += f.volumeMm3;
    e.removedMassG += f.massG;
  }
  return !freed.empty();
}

/// One warning for all the pieces removed as they came free.
void warnFreedPieces(RunReport& report) {
  if (report.freedPieces.empty())
    return;
  double volume = 0, mass = 0;
  for (const FreedPiece& f : report.freedPieces) {
    volume += f.volumeMm3;
    mass += f.massG;
  }
  char buf[320];
  std::snprintf(buf, sizeof buf, "%zu piece(s) cut free of everything that holds the body (%.4g mm^3, %.4g g; the "
                "first at t = %.4g s) were removed as excised so that they do not fall away (pieces_removed)",
                report.freedPieces.size(), volume, mass, report.freedPieces.front().timeS);
  report.warnings.push_back(buf);
}

bool showProgress(const RunOptions& o) { return o.progress && ::isatty(2) && !std::getenv("CI"); }

LoopOutcome simulate(const Scenario& sc, const StagePlan& plan, engine::Simulation& sim,
                     RenderStage* renderer, const RunOptions& options, RunReport& report,
                     Executed& done) {
  LoopOutcome out;
  std::optional<FrameDrawer> frames;
  if (renderer) {
    frames.emplace(sc, *renderer, sim);
    frames->draw(0.0, out);
    done.mark(Stage::Render);
  }
  const bool cutting = plan.runs(Stage::Cut), progress = showProgress(options);
  const bool colliding = plan.runs(Stage::Collision);
  const double dt = sc.simulation.dt, h = report.volume.cellSizeMm;
  const int steps = sc.simulation.steps;
  TimingSection& timing = report.timing;
  double cutMs = 0, physicsMs = 0;
  // Checked after every step: the solver's safety nets keep values finite, not plausible.
  std::optional<engine::PlausibilityMonitor> monitor;
  if (sim.solver())
    monitor.emplace(*sim.solver());
  Holding holding(sc);
  for (int s = 0; s < steps && out.unstable.empty() && !StopSignals::received(); ++s) {
    const auto s0 = Clock::now();
    const double ta = s * dt, tb = (s + 1) * dt;
    holding.beforeStep(sim, ta, tb, report);
    const engine::StepResult r =
        sim.step(tb, cutting ? instrumentMotion(sc, ta, tb, 0.5 * h) : std::vector<engine::InstrumentMotion>{},
                 colliding ? instrumentObstacles(sc, ta, tb) : std::vector<engine::Obstacle>{});
    if (r.collided)
      addContact(r, report);
    if (out.unstable.empty() && r.unstable.empty())
      holding.afterStep(sim, r, tb);
    cutMs += r.cutMs;
    physicsMs += r.topologyMs + r.physicsMs;
    report.cut.splitCells += r.cut.splitCells;
    report.cut.dissociatedFaces += r.cut.dissociatedFaces;
    report.cut.unsupportedCells += r.cut.skippedCells;
    report.cut.sliverCells += r.cut.sliverCells;
    report.cut.restShiftMaxMm = std::max(report.cut.restShiftMaxMm, r.restShiftMm);
    report.cut.restUnsettled += r.restUnsettled;
    if (r.touchedTissue && out.firstContact < 0)
      out.firstContact = tb;
    if (r.cut.topologyChanged()) {
      out.surfaceStale = true;
      if (frames)
        frames->topologyChanged();
      const std::vector<std::uint8_t>& tissueOf = sim.map().cellTissues();
      for (const auto* list : {&r.cut.changedCells, &r.cut.newCells})
        for (std::uint32_t c : *list)
          if (sc.tissues[tissueOf[c]].noGo && !out.noGoFirst.count(tissueOf[c]))
            out.noGoFirst[tissueOf[c]] = tb;
      if (sim.solver())
        dropFreedPieces(sc, sim, tb, report);
    }
    out.unstable = r.unstable;
    if (monitor && out.unstable.empty())
      if (const auto failure = monitor->check(*sim.solver())) {
        out.unstable = failure->message;
        out.implausible = failure->value;
      }
    timing.stepMs.push_back(msSince(s0));
    timing.stepCut.push_back(r.cut.topologyChanged() ? 1 : 0);
    if (frames && out.unstable.empty() && ((s + 1) % sc.render->everySteps == 0 || s + 1 == steps))
      frames->draw(tb, out);
    if (progress && (s % 10 == 0 || s + 1 == steps)) {
      std::fprintf(stderr, "\r  step %d/%d  t = %.2f s  split cells %zu", s + 1, steps, tb,
                   report.cut.splitCells);
      std::fflush(stderr);
    }
  }
  if (progress)
    std::fprintf(stderr, "\n");
  warnFreedPieces(report);
  if (const int sig = StopSignals::received()) {
    report.completeness.complete = false;
    report.completeness.stopSignal = sig;
    report.warnings.push_back(std::string("the run was stopped by ") + (sig == SIGINT ? "SIGINT" : "SIGTERM") +
                              " after step " + std::to_string(timing.stepMs.size()) + " of " +
                              std::to_string(steps) + ": the results cover the steps done");
  }
  report.completeness.stepsPlanned = std::size_t(steps);
  report.completeness.stepsDone = timing.stepMs.size();
  if (!out.unstable.empty()) {
    report.completeness.complete = false;
    report.completeness.stable = false;
  }
  if (monitor) {
    out.plausibility.assign(monitor->peaks().begin(), monitor->peaks().end());
    if (out.unstable.empty())
      for (const std::string& w : monitor->nearMisses())
        report.warnings.push_back(w);
  }
  if (cutting) {
    timing.stageMs["cut"] = cutMs;
    done.mark(Stage::Cut);
  }
  if (report.collision)
    done.mark(Stage::Collision);
  if (sim.solver())
    report.instrumentForces = holding.sections();
  if (plan.runs(Stage::Grasp))
    done.mark(Stage::Grasp);
  if (sim.solver()) {
    timing.stageMs["physics"] = physicsMs;
    done.mark(Stage::Physics);
    if (sim.solver()->counters().plasticStageRan)
      done.mark(Stage::Plasticity);
  }
  if (frames)
    timing.stageMs["render"] = frames->ms();
  // A run that stopped for its physics may have stopped before the blade got there.
  if (cutting && out.firstContact < 0 && out.unstable.empty())
    report.warnings.push_back("the blade never touched the tissue: check the trajectory against "
                              "the volume (its world bounds are in report.volume)");
  return out;
}

// ---- excision --------------------------------------------------------------------------------

/// True when @p c (rest mm) lies in the excision region.
bool insideExcision(const ExciseDef& ex, const Eigen::Vector3d& down, const Eigen::Vector3d& c) {
  if (ex.kind == ExciseDef::Kind::Box)
    return ex.box.contains(c);
  // Prism under a closed loop: depth along `down`, inside the loop in the plane across it.
  const double depth = ex.loop.front().dot(-down) - c.dot(-down);
  if (depth < 0 || depth > ex.depthMm)
    return false;
  const Eigen::Vector3d u = down.unitOrthogonal(), v = down.cross(u);
  bool in = false;
  const double px = c.dot(u), py = c.dot(v);
  for (std::size_t i = 0, j = ex.loop.size() - 1; i < ex.loop.size(); j = i++) {
    const double xi = ex.loop[i].dot(u), yi = ex.loop[i].dot(v), xj = ex.loop[j].dot(u), yj = ex.loop[j].dot(v);
    if ((yi > py) != (yj > py) && px < (xj - xi) * (py - yi) / (yj - yi) + xi)
      in = !in;
  }
  return in;
}

/// Removes the pieces the cuts freed that lie (by volume) in the region, never the largest (with
/// physics they were removed as they came free; this takes what is left).
void exciseRegion(const Scenario& sc, engine::Simulation& sim, RunReport& report, LoopOutcome& loop) {
  const auto e0 = Clock::now();
  const ExciseDef& ex = *sc.cut.excise;
  const Eigen::Vector3d down = sc.target ? sc.target->depthDirection : Eigen::Vector3d(0, 0, -1);
  const engine::Cutter& cutter = sim.cutter();
  const std::vector<int> piece = cutter.pieceOfCells();
  std::map<int, std::pair<double, double>> volumeInOut; // piece -> (inside, total) mm^3
  const std::vector<double>& cellVolume = sim.map().cellVolumes();
  for (std::uint32_t c = 0; c < piece.size(); ++c) {
    if (piece[c] < 0)
      continue;
    auto& [in, all] = volumeInOut[piece[c]];
    all += cellVolume[c];
    if (insideExcision(ex, down, cutter.cellCentroid(c)))
      in += cellVolume[c];
  }
  int largest = -1;
  for (const auto& [p, v] : volumeInOut)
    if (largest < 0 || v.second > volumeInOut[largest].second)
      largest = p;
  std::vector<std::uint32_t> doomed;
  ExcisionSection section = report.excision.value_or(ExcisionSection{}); // pieces removed as they came free
  for (std::uint32_t c = 0; c < piece.size(); ++c)
    if (piece[c] >= 0 && piece[c] != largest &&
        volumeInOut[piece[c]].first > 0.5 * volumeInOut[piece[c]].second) {
      doomed.push_back(c);
      section.removedVolumeMm3 += cellVolume[c];
      section.removedMassG += sim.map().materials()[sim.map().cellTissues()[c]].density * cellVolume[c];
    }
  section.removedCells += sim.excise(doomed).removedCells.size();
  report.excision = section;
  if (section.removedCells == 0)
    report.warnings.push_back("cut.excise: no piece inside the region was cut free, so nothing was removed");
  loop.surfaceStale = true;
  report.timing.stageMs["excise"] = msSince(e0);
}

// ---- scoring ---------------------------------------------------------------------------------

/// The part of the swept surface inside the tissue: each triangle subdivided to edges of at
/// most @p maxEdge and the pieces whose centroid lies inside kept.
TriangleSoup sweptInsideTissue(const std::vector<engine::SweptTriangle>& swept,
                               const volumes::SampledField& field, float iso, double maxEdge) {
  TriangleSoup out;
  for (const auto& t : swept) {
    const double longest = std::max({(t[1] - t[0]).norm(), (t[2] - t[1]).norm(), (t[0] - t[2]).norm()});
    const int n = std::clamp(int(std::ceil(longest / maxEdge)), 1, 64);
    auto point = [&](int i, int j) { return t[0] + (t[1] - t[0]) * (double(i) / n) + (t[2] - t[0]) * (double(j) / n); };
    auto emit = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
      const Eigen::Vector3d m = (a + b + c) / 3.0;
      if (volumes::sampleAt(field, {m.x(), m.y(), m.z()}) <= iso)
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

TriangleSoup sweptSoup(const std::vector<engine::SweptTriangle>& swept) {
  TriangleSoup all;
  for (const auto& t : swept) {
    const std::uint32_t b = std::uint32_t(all.vertices.size());
    all.vertices.insert(all.vertices.end(), {t[0], t[1], t[2]});
    all.triangles.push_back({b, b + 1, b + 2});
  }
  return all;
}

PlannedIncision plannedIncision(const Target& target) {
  PlannedIncision pi;
  pi.path = target.path;
  pi.depthMm = target.depthMm;
  pi.toleranceMm = target.toleranceMm;
  pi.defaultInward = target.depthDirection;
  return pi;
}

/// The achieved cut's fidelity (against the sweep) and accuracy (against the plan).
void scoreCut(const Scenario& sc, const engine::Simulation& sim, const Scene& scene,
              const engine::SurfaceMesh& surface, const LoopOutcome& loop, RunReport& report) {
  const auto t0 = Clock::now();
  CutSection& cut = report.cut;
  cut.mode = sc.cut.mode == CutDef::Mode::Snap ? "snap" : "split";
  cut.followTissue = sc.cut.followTissue && sim.solver() != nullptr; // rigid tissue is where it was
  const double h = scene.cellSize;
  const TriangleSoup achieved = cutWalls(surface);
  const TriangleSoup swept = sweptInsideTissue(sim.cutter().sweptSurface(), scene.field, sc.surfaceIso(), 0.5 * h);
  const double tolerance = sc.target ? sc.target->toleranceMm : 1.0;
  cut.achievedAreaMm2 = soupArea(achieved);
  cut.sweptAreaInTissueMm2 = soupArea(swept);
  if (!achieved.empty() || !swept.empty()) {
    DistanceOptions d;
    d.toleranceMm = tolerance;
    d.spacingMm = std::min(tolerance, h) / 4;
    cut.fidelity = scoreFidelity(achieved, swept, d);
  }
  if (sc.target) {
    std::vector<NoGoFaces> noGo;
    for (std::size_t i = 0; i < sc.tissues.size(); ++i)
      if (sc.tissues[i].noGo) {
        NoGoFaces f;
        f.name = sc.tissues[i].name;
        f.faces = cutWalls(surface, int(i));
        const auto it = loop.noGoFirst.find(int(i));
        const double first = it != loop.noGoFirst.end() ? it->second
                             : (f.faces.empty() ? INFINITY : sc.simulation.duration);
        f.creationTimesS.assign(f.faces.triangles.size(), first);
        noGo.push_back(f);
      }
    cut.accuracy = scoreAccuracy(achieved, plannedIncision(*sc.target), noGo);
    report.score = cut.accuracy->score;
  }
  report.timing.stageMs["score"] = msSince(t0);
}

// ---- outputs ---------------------------------------------------------------------------------

engine::SurfaceMesh soupToMesh(const TriangleSoup& soup, std::uint8_t tag) {
  engine::SurfaceMesh m;
  m.positions = soup.vertices;
  m.vertexParticle.assign(soup.vertices.size(), 0);
  m.triangles = soup.triangles;
  m.triangleTissue.assign(soup.triangles.size(), 0);
  m.triangleTag.assign(soup.triangles.size(), tag);
  return m;
}

/// The boundary @p surface (rest coordinates) at the particles' current positions.
engine::SurfaceMesh deformedSurface(const engine::Simulation& sim, const engine::SurfaceMesh& surface) {
  engine::SurfaceMesh final = surface;
  const std::vector<Eigen::Vector3d>& x = sim.positions();
  for (std::size_t i = 0; i < final.positions.size(); ++i)
    final.positions[i] = x[final.vertexParticle[i]];
  return final;
}

/// meshes/*.vtp: the achieved cut, the sweep, the plan and the final (deformed) surface
/// @p final.
void writeMeshes(const Scenario& sc, const engine::Simulation& sim, const engine::SurfaceMesh& surface,
                 const engine::SurfaceMesh& final, const fs::path& dir) {
  fs::create_directories(dir);
  engine::writeSurfaceMesh(soupToMesh(cutWalls(surface), std::uint8_t(engine::FaceTag::CutWall)),
                           (dir / "cut_walls.vtp").string());
  engine::writeSurfaceMesh(soupToMesh(sweptSoup(sim.cutter().sweptSurface()), 0),
                           (dir / "swept.vtp").string());
  if (sc.target)
    engine::writeSurfaceMesh(soupToMesh(buildPlannedSurface(plannedIncision(*sc.target)), 0),
                             (dir / "planned.vtp").string());
  std::vector<engine::PointScalars> scalars;
  if (const engine::Solver* solver = sim.solver()) {
    const std::vector<double> strain = solver->strain();
    engine::PointScalars ps{"strain", {}};
    for (std::uint32_t p : final.vertexParticle)
      ps.values.push_back(p < strain.size() ? float(strain[p]) : 0.0f);
    scalars.push_back(ps);
  }
  engine::writeSurfaceMesh(final, (dir / "surface_final.vtp").string(), scalars);
}

/// state/: the particles' rest and final positions and the final surface @p final, for sweeps.
void writeState(const engine::Simulation& sim, const engine::SurfaceMesh& final, const fs::path& dir) {
  fs::create_directories(dir);
  const std::vector<Eigen::Vector3d>& rest = sim.map().body().restPositions;
  const std::vector<Eigen::Vector3d>& x = sim.positions();
  writeFileAtomically(dir / "particles.bin", [&](std::ostream& o) {
    const std::uint64_t n = rest.size();
    o.write("INCISEST", 8);
    o.write(reinterpret_cast<const char*>(&n), sizeof n);
    for (std::size_t p = 0; p < rest.size(); ++p) {
      const double v[6] = {rest[p].x(), rest[p].y(), rest[p].z(), x[p].x(), x[p].y(), x[p].z()};
      o.write(reinterpret_cast<const char*>(v), sizeof v);
    }
  }, true);
  engine::writeSurfaceMesh(final, (dir / "surface_final.ply").string());
}

void reportState(const engine::Simulation& sim, const LoopOutcome& loop, RunReport& report) {
  const engine::TissueMap& map = sim.map();
  const engine::MapCounts counts = map.counts();
  TopologySection& t = report.topology;
  t.cells = counts.cells;
  t.darts = counts.darts;
  t.particles = counts.vertices;
  t.edges = counts.edges;
  t.boundaryFaces = counts.boundaryFaces;
  t.pieces = sim.cutter().countPieces();
  t.valid = map.cgalValid();
  t.massG = map.totalMass();
  if (const engine::Solver* solver = sim.solver()) {
    StabilitySection s;
    s.counters = solver->counters();
    s.clusters = solver->clusterCount();
    s.memberships = solver->membershipCount();
    for (const engine::PlausibilityValue& p : loop.plausibility)
      s.plausibility.push_back({engine::plausibilityCheckName(p.check), p.value, p.limit, p.step});
    if (!loop.unstable.empty()) {
      StabilitySection::Stopped stop{solver->stepIndex(), loop.unstable, {}, 0.0, 0.0, {}};
      if (loop.implausible) {
        stop.check = engine::plausibilityCheckName(loop.implausible->check);
        stop.value = loop.implausible->value;
        stop.limit = loop.implausible->limit;
        stop.fix = engine::plausibilityCheckFix(loop.implausible->check);
      }
      s.stopped = stop;
    }
    report.stability = s;
  }
}

/// Key frames: first contact, mid-cut and the last frame.
std::vector<KeyFrame> keyFrames(const LoopOutcome& loop) {
  if (loop.frameTimes.empty())
    return {};
  auto frameAt = [&](double t) {
    int best = loop.frameTimes.front().first;
    double bestD = INFINITY;
    for (const auto& [i, ft] : loop.frameTimes)
      if (std::abs(ft - t) < bestD) {
        bestD = std::abs(ft - t);
        best = i;
      }
    return best;
  };
  const double end = loop.frameTimes.back().second;
  const double contact = loop.firstContact >= 0 ? loop.firstContact : 0.0;
  return {{"first contact", frameAt(contact)},
          {"mid-cut", frameAt(0.5 * (contact + end))},
          {"final", loop.frameTimes.back().first}};
}

/// The report's stages: the plan, with what actually ran.
std::vector<StageRecord> executedStages(const StagePlan& plan, const Executed& done) {
  std::vector<StageRecord> out;
  for (const PlannedStage& s : plan.stages) {
    StageRecord r{stageName(s.stage), s.run && done.stages.count(s.stage) > 0, s.reason};
    if (s.run && !r.ran)
      r.reason = "planned, but the run stopped before it (see stability.stopped and complete)";
    out.push_back(r);
  }
  return out;
}

RunReport startReport(const Scenario& sc) {
  RunReport r;
  r.scenario = {sc.name, sc.description, sc.sourceName, sc.volume.sourceAsWritten};
  r.warnings = sc.warnings;
  return r;
}

} // namespace

namespace {

SharedScenePtr prepareShared(const Scenario& sc, const StagePlan& plan, bool checkMemory) {
  const auto t0 = Clock::now();
  SharedScenePtr s(new SharedScene);
  Executed done;
  s->scene = prepareScene(sc, plan, s->prefix, done);
  if (checkMemory) checkSceneFits(sc, s->scene);
  s->map = meshScene(sc, s->scene, s->prefix, done);
  s->done.assign(done.stages.begin(), done.stages.end());
  s->ms = msSince(t0);
  return s;
}

/// Starts @p report from the shared scene's sections; throws when its mesh was taken.
const Scene& adoptShared(const Scenario& sc, const SharedScene& s, RunReport& report, Executed& done) {
  if (!s.map)
    throw std::logic_error("runScenario: the shared scene's mesh was already used by another run");
  report.volume = s.prefix.volume;
  report.topology.massInitialG = s.prefix.topology.massInitialG;
  for (const auto& [stage, ms] : s.prefix.timing.stageMs)
    report.timing.stageMs[stage] = ms;
  report.warnings.insert(report.warnings.end(), s.prefix.warnings.begin(), s.prefix.warnings.end());
  for (Stage st : s.done)
    done.mark(st);
  for (const Instrument& ins : sc.instruments)
    if (!ins.recordedFile.empty())
      for (const std::string& w : posesOutside(ins.trajectory, ins.recordedRows, ins.recordedFile,
                                                        s.scene.bounds.inflated(ins.bladeLengthMm)))
        report.warnings.push_back(w);
  return s.scene;
}

} // namespace

SharedScenePtr prepareSharedScene(const Scenario& sc) {
  if (sc.volume.crop == VolumeDef::Crop::Auto)
    throw std::logic_error("prepareSharedScene: the crop depends on the instruments; set a crop box first");
  return prepareShared(sc, makePlan(sc), true);
}

RunResult runScenario(const Scenario& sc, const RunOptions& options) {
  const auto wall0 = Clock::now();
  OutputDir out(options.outDir, options.force);
  const StopSignals stopSignals;
  const int threads = options.threads >= 0 ? options.threads : sc.simulation.threads;
  std::unique_ptr<tbb::global_control> threadLimit;
  if (threads > 0)
    threadLimit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, threads);

  const StagePlan plan = makePlan(sc);
  Executed done;
  RunReport report = startReport(sc);
  // The worker threads the run had: with 0 (every core), as many as the machine gives.
  report.timing.threads =
      int(tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism));

  SharedScenePtr own;
  SharedScene* shared = options.scene;
  if (!shared) {
    own = prepareShared(sc, plan, !options.ignoreMemoryEstimate);
    shared = own.get();
  }
  const Scene& scene = adoptShared(sc, *shared, report, done);
  std::unique_ptr<engine::Simulation> sim = makeSimulation(sc, plan, scene, std::move(*shared->map), report);
  shared->map.reset();
  std::unique_ptr<RenderStage> renderer;
  if (plan.runs(Stage::Render)) {
    fs::create_directories(out.staging() / "frames");
    renderer = makeRenderStage(sc, (out.staging() / "frames").string());
  }
  LoopOutcome loop = simulate(sc, plan, *sim, renderer.get(), options, report, done);
  if (plan.runs(Stage::Excise) && loop.unstable.empty() && report.completeness.complete) {
    exciseRegion(sc, *sim, report, loop);
    done.mark(Stage::Excise);
  }

  const engine::SurfaceMesh surface = sim->map().boundary();
  scoreCut(sc, *sim, scene, surface, loop, report);
  if (sc.target && report.cut.achievedAreaMm2 > 0)
    report.wound = measureWound(*sc.target, surface, sim->positions(), scene.cellSize,
                                sim->solver() ? sim->solver()->pinnedParticles() : std::vector<std::uint32_t>{});
  report.kinematics = measureInstruments(sc, surface, scene.field, double(report.completeness.stepsDone) * sc.simulation.dt);
  done.mark(Stage::Score);
  const auto w0 = Clock::now();
  const engine::SurfaceMesh final = deformedSurface(*sim, surface);
  writeMeshes(sc, *sim, surface, final, out.staging() / "meshes");
  if (options.writeState) writeState(*sim, final, out.staging() / "state");
  reportState(*sim, loop, report);
  report.timing.stageMs["report"] = msSince(w0);
  done.mark(Stage::Report);
  if (renderer) {
    report.render = renderer->finish(report.timing);
    report.render->keyFrames = keyFrames(loop);
  }
  report.stages = executedStages(plan, done);
  report.timing.wallS = std::chrono::duration<double>(Clock::now() - wall0).count();

  if (!sc.criteria.empty())
    report.verdict = evaluateCriteria(sc.criteria, toJson(report));
  const nlohmann::json json = toJson(report);
  writeFileAtomically(out.staging() / "report.json", [&](std::ostream& o) { o << json.dump(2) << '\n'; });
  if (sc.report.html)
    writeFileAtomically(out.staging() / "report.html",
                        [&](std::ostream& o) { o << reportHtml(report, out.staging().string()); });
  out.publish();

  RunResult result;
  result.report = std::move(report);
  result.exitCode = !loop.unstable.empty() ? 3 : report.completeness.complete ? 0 : 128 + report.completeness.stopSignal;
  return result;
}

} // namespace incise::scenarios
