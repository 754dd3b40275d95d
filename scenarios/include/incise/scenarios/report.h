// What a run reports, as one typed struct. The run fills it, toJson() is the only writer of
// report.json, and report.html and the command line read the struct, never JSON keys.
// Every number carries its unit in its name (mm, mm2, mm3, g, s, ms).
#pragma once

#include <array>
#include <cstddef>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "incise/engine/solver.h"
#include "incise/scenarios/criteria.h"
#include "incise/scenarios/kinematics.h"
#include "incise/scenarios/scoring.h"

namespace incise::scenarios {

/// The schema version of report.json; bump it when a key changes meaning.
constexpr int kReportSchemaVersion = 2;

/// One stage of the plan as executed (its time is in TimingSection::stageMs).
struct StageRecord {
  std::string name;            ///< "read", "mesh", "cut", ...
  bool ran = false;            ///< whether it ran
  std::string reason;          ///< why it did not run (empty when it ran)
};

struct ScenarioSection {
  std::string name, description;
  std::string file;    ///< the scenario file as named in messages
  std::string volume;  ///< the volume as written in the scenario
};

struct VolumeSection {
  std::array<int, 3> dims{0, 0, 0};            ///< voxels of the file
  std::array<double, 3> spacingMm{1, 1, 1};    ///< voxel spacing, mm
  std::string units;                           ///< "HU" or "raw"
  std::array<int, 3> lattice{0, 0, 0};         ///< samples of the simulation lattice
  double cellSizeMm = 0;                       ///< lattice cell size, mm
  std::optional<std::array<double, 6>> cropMm; ///< x0 y0 z0 x1 y1 z1, mm; unset: whole volume
};

struct CutSection {
  std::string mode = "split";          ///< "split" or "snap"
  std::size_t splitCells = 0;          ///< cells split by the blade
  std::size_t dissociatedFaces = 0;    ///< faces turned into pairs of cut walls
  std::size_t unsupportedCells = 0;    ///< crossed cells whose cut pattern is not supported
  std::size_t sliverCells = 0;         ///< cells too thin to split again, cut along their faces
  bool followTissue = false;           ///< the blade cut the tissue where it was each step (cut.follow_tissue)
  double restShiftMaxMm = 0;           ///< with followTissue: largest distance from a blade end to its rest place, mm
  std::size_t restUnsettled = 0;       ///< with followTissue: blade tips whose mapping did not settle
  double achievedAreaMm2 = 0;          ///< area of the cut walls (one side), mm^2
  double sweptAreaInTissueMm2 = 0;     ///< area of the swept surface inside tissue, mm^2
  std::optional<SurfaceDistance> fidelity; ///< achieved against swept (when either exists)
  std::optional<AccuracyResult> accuracy;  ///< achieved against the plan (with a target)
};

/// The swept surface inside tissue that the achieved cut missed: the part farther than the
/// fixed tolerance (SurfaceDistance::fixedToleranceMm, 0.25 mm) from every cut wall.
struct UncutArea {
  double areaMm2 = 0;   ///< mm^2
  double fraction = 0;  ///< of the swept area inside tissue, [0, 1]
};
UncutArea uncutArea(const SurfaceDistance& fidelity);

struct ExcisionSection {
  std::size_t removedCells = 0;
  double removedVolumeMm3 = 0;
  double removedMassG = 0; ///< density x volume of the removed cells
};

/// The boundary conditions the run applied. Each held particle is counted once, by the first
/// of: the scenario's pins, the crop faces, rigid tissue, the support.
struct BoundarySection {
  bool anatomical = true;               ///< crop faces and rigid tissue held by default
  std::size_t scenarioPinParticles = 0; ///< held by simulation.physics.pins
  std::size_t cropFaceParticles = 0;    ///< on a crop face where the volume goes on beyond it
  std::map<std::string, std::size_t> cropFaces; ///< per face ("x-", "x+", ... lattice axes)
  std::size_t rigidParticles = 0;       ///< of rigid tissue (bone), with the soft tissue attached to it
  std::size_t boneGapParticles = 0;     ///< facing tissue across a gap of unmeshed bone (bone_gap_mm)
  std::size_t supportParticles = 0;     ///< on or behind the support plane
  std::size_t heldParticles() const {
    return scenarioPinParticles + cropFaceParticles + rigidParticles + boneGapParticles + supportParticles;
  }
};

/// A piece the cuts freed from every held particle, removed so that it does not fall away.
struct FreedPiece {
  double timeS = 0;        ///< end of the step that freed it, s
  std::size_t cells = 0;
  double volumeMm3 = 0;
  double massG = 0;
  bool inExcision = false; ///< mostly inside cut.excise: counted in the excision instead
};

/// The wound's opening along the incision at the skin: at each station of the planned path,
/// the distance across the cut between the lips' deformed positions, along the direction
/// across the path (positive: open).
struct WoundSection {
  std::vector<double> arcMm;   ///< station arc length along the planned path, mm
  std::vector<double> gapeMm;  ///< NaN where the station has no lips on both sides
  double meanMm = 0;           ///< over the stations with a gape
  double maxMm = 0;
  double midMm = 0;            ///< at the station nearest the path's middle (NaN if none there)
  std::size_t stations = 0;    ///< stations with a gape
  /// Sag of the skin around the wound: displacement along the target's depth direction of the
  /// skin vertices 5 to 20 mm from the planned path (rest coordinates) that nothing holds, mm;
  /// positive sinks.
  double sagP95Mm = 0;         ///< 95th percentile of the sag (NaN without such vertices)
  double sagMaxMm = 0;         ///< largest sag
  std::size_t sagVertices = 0; ///< vertices measured
};

struct TopologySection {
  std::size_t cells = 0, darts = 0, particles = 0, edges = 0, boundaryFaces = 0, pieces = 0;
  bool valid = false;          ///< CGAL's validity check of the final map
  double massG = 0;            ///< final total mass, g
  double massInitialG = 0;     ///< total mass after meshing, g
  double massRelativeChange() const { return massInitialG > 0 ? (massG - massInitialG) / massInitialG : 0.0; }
};

/// What contact between the instruments' bodies and the tissue did (the collision stage).
struct CollisionSection {
  std::size_t steps = 0;            ///< steps the stage ran in
  std::size_t maxContacts = 0;      ///< most particles touching a box in one step
  std::size_t crossings = 0;        ///< particle paths caught passing through a box, summed over steps
  double maxPenetrationMm = 0;      ///< deepest a particle got into a box before it was resolved, mm
  std::size_t edgePushes = 0;       ///< cell edges pushed off a box's corner or edge, summed
  std::size_t trianglePushes = 0;   ///< boundary triangles pushed off a box's corner or edge, summed
  std::size_t wallContacts = 0;     ///< cut-wall vertices found behind the other wall and pushed back, summed over steps
  double wallMaxPenetrationMm = 0;  ///< the deepest of them before it was pushed back, mm
};

/// What one instrument that touches the tissue (a contact body, forceps' jaws or both)
/// applied to it: the force on the tissue at the end of every step of the physics, from the
/// momentum balance of the particles it holds (m dv/dt - m g - the tissue's elastic force).
struct InstrumentForceSection {
  std::string name;                       ///< the instrument's
  std::string type;                       ///< "scalpel", "retractor" or "forceps"
  std::vector<double> timeS;              ///< s, the end of each step
  std::vector<std::array<double, 3>> forceN; ///< N, world axes, on the tissue
  double peakN = 0;                       ///< the largest magnitude, N
  double peakAtS = 0;                     ///< when, s
  double meanN = 0;                       ///< the mean magnitude over the steps, N
  // Forceps:
  std::size_t graspedParticles = 0;       ///< particles the jaws closed on
  std::optional<double> closedAtS;        ///< s, the end of the step in which they closed
  std::optional<double> openedAtS;        ///< s, the same for opening
};

struct StabilitySection {
  engine::StabilityCounters counters;
  std::size_t clusters = 0;       ///< clusters at the end
  std::size_t memberships = 0;    ///< particle-cluster memberships at the end
  struct Stopped {
    std::size_t step = 0;
    std::string reason;
    std::string check;  ///< the plausibility check that failed ("" when the solver gave up)
    double value = 0;   ///< its value (dimensionless, see engine/plausibility.h)
    double limit = 0;   ///< its limit
    std::string fix;    ///< the settings to change
  };
  std::optional<Stopped> stopped; ///< set when the solver gave up or the physics failed a check
  /// One plausibility check's largest value over the run.
  struct Check {
    std::string name;       ///< "displacement", "inverted_share", "speed_limit_share", "energy_gain"
    double value = 0;       ///< dimensionless
    double limit = 0;       ///< above it the run stops (exit 3)
    std::size_t step = 0;   ///< the step it was reached at
  };
  std::vector<Check> plausibility; ///< every check, in evaluation order
};

struct KeyFrame {
  std::string label; ///< "first contact", "mid-cut", "final"
  int frame = 0;     ///< frame index (frames/frame_NNNNN.png)
};

struct RenderSection {
  int frames = 0, width = 0, height = 0;
  int topologyUploads = 0;          ///< boundary re-uploads after cuts
  std::string gl;                   ///< GL renderer string
  std::string colorMode = "tissue"; ///< "tissue" or "strain"
  std::optional<std::string> video; ///< frames/video.mp4 when one was encoded
  std::string videoNote;            ///< why there is no video
  std::vector<std::string> warnings;
  std::vector<KeyFrame> keyFrames;
};

struct TimingSection {
  double wallS = 0;                        ///< whole run, s
  std::map<std::string, double> stageMs;   ///< per stage, ms
  std::vector<double> stepMs;              ///< per step, ms (cut, topology and physics)
  std::vector<std::uint8_t> stepCut;       ///< per step: 1 when the cut changed the topology
  int threads = 0;                         ///< worker threads asked for (0: all cores)
  double renderFrameMsMean = 0;            ///< mean time to draw one frame, ms (render only)
  double pngFlushMs = 0;                   ///< wait for the PNG writer at the end, ms
};

/// Percentile statistics of a run's step times, derived from TimingSection.
struct StepTimeStats {
  double p50 = 0, p99 = 0;             ///< all steps, ms
  double p99Cut = 0, p99Plain = 0;     ///< steps that changed the topology / the others, ms
  std::size_t cutSteps = 0, plainSteps = 0;
};
StepTimeStats stepTimeStats(const TimingSection& timing);

/// Whether the run did every step it planned.
struct Completeness {
  bool complete = true;        ///< false when a signal or implausible physics stopped the run early
  bool stable = true;          ///< false when the solver gave up or the physics failed a check (exit 3)
  std::size_t stepsDone = 0;   ///< steps simulated
  std::size_t stepsPlanned = 0;
  int stopSignal = 0;          ///< SIGINT (2) or SIGTERM (15) when stopped early
};

struct RunReport {
  ScenarioSection scenario;
  Completeness completeness;
  VolumeSection volume;
  std::optional<double> score;       ///< 0..100 with a target
  CutSection cut;
  std::optional<ExcisionSection> excision;
  std::optional<CollisionSection> collision; ///< when the collision stage ran
  std::vector<InstrumentForceSection> instrumentForces; ///< with physics: instruments with contact or grasp
  std::optional<BoundarySection> boundary;   ///< when physics ran
  std::vector<FreedPiece> freedPieces;       ///< pieces removed during the run
  std::optional<WoundSection> wound;         ///< with a target and a cut
  TopologySection topology;
  std::optional<StabilitySection> stability; ///< when physics ran
  std::optional<RenderSection> render;       ///< when frames were drawn
  std::vector<StageRecord> stages;           ///< the plan as executed
  TimingSection timing;
  std::vector<std::string> warnings;
  std::vector<KinematicsSection> kinematics; ///< one per instrument, in scenario order
  std::optional<Verdict> verdict;            ///< with criteria in the scenario
};

/// The score formula as the report states it.
extern const char* const kScoreFormula;

/// report.json's content.
nlohmann::json toJson(const RunReport& report);

/// The HTML page of a report (self-contained: inline SVG plots, key frames as data URIs).
/// @param[in] report  the report
/// @param[in] outDir  where frames/ are, for the key frames
std::string reportHtml(const RunReport& report, const std::string& outDir);

} // namespace incise::scenarios
