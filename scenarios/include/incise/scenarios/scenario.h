// A surgery scenario as parsed and validated from YAML (the schema is in README.md, "Scenario schema").
//
// A Scenario is built once by the parser and then only read: every consumer (stage planning,
// the run loop, the scorer, the report) takes it as `const Scenario&`. All lengths are mm,
// times s, masses g, angles degrees unless a field says otherwise.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "incise/engine/body.h"
#include "incise/scenarios/criteria.h"
#include "incise/scenarios/trajectory.h"

namespace incise::volumes {
struct TissueRange;
struct WorldBox;
struct FieldOptions;
} // namespace incise::volumes

namespace incise::scenarios {

/// Where the simulation volume comes from and which part of it is used.
struct VolumeDef {
  enum class Crop {
    Auto, ///< the instruments' reach, the target and the excision, grown by marginMm
    None, ///< the whole volume
    Box   ///< the world box `box`
  };
  std::string source;            ///< resolved: absolute path, or a "phantom:..." spec
  std::string sourceAsWritten;   ///< as in the file (for messages)
  Crop crop = Crop::Auto;        ///< region of interest
  Aabb box;                      ///< mm; the crop box when crop == Box
  double marginMm = 10.0;        ///< mm added around the reach when crop == Auto (>= 0)
  std::int64_t maxVoxels = 1'000'000'000; ///< refuse larger volumes before allocating
};

/// One tissue class and its material.
struct Tissue {
  std::string name;              ///< unique, not empty
  float minValue = 0.0f;         ///< inclusive lower bound, volume units (HU or raw)
  float maxValue = 0.0f;         ///< inclusive upper bound (+FLT_MAX for an iso tissue)
  bool isIso = false;            ///< given as `iso: value` (everything >= value)
  engine::Material material;     ///< material.name == name
  bool noGo = false;             ///< touching it is scored as a violation
  bool rigid = false;            ///< bone: held in place, and holds the soft tissue attached to it
};

/// A region of the body whose particles are held in place (or moved) by the solver.
struct PinRegion {
  enum class Kind {
    Box,   ///< particles inside `box` (rest space)
    Plane, ///< particles on one side of the plane through `point` with `normal`
    Tissue ///< particles of tissue `tissue`
  };
  Kind kind = Kind::Box;
  Aabb box;                              ///< mm, Kind::Box
  Eigen::Vector3d point{0, 0, 0};        ///< mm, Kind::Plane
  Eigen::Vector3d normal{0, 0, 1};       ///< unit, Kind::Plane
  bool positiveSide = false;             ///< Kind::Plane: (x - point).normal >= 0 if true, <= 0 if false
  std::string tissue;                    ///< Kind::Tissue: a tissue name
  std::size_t tissueIndex = 0;           ///< Kind::Tissue: index into Scenario::tissues
  // Optional scripted motion: pinned particles sit at rest position + offset(t).
  Interpolation motionInterpolation = Interpolation::Linear;
  std::vector<double> motionTimes;       ///< s, strictly increasing; empty: no motion
  std::vector<Eigen::Vector3d> motionOffsets; ///< mm, one per time
  /// The offset (mm) at time @p t (s): zero without motion, clamped outside the keyframes.
  Eigen::Vector3d offsetAt(double t) const;
};

/// Solver settings; present only when the scenario has a `simulation.physics` section.
struct PhysicsDef {
  int clusters = 0;             ///< cluster count; 0 = use clusterRadiusMm
  double clusterRadiusMm = 0.0; ///< mm, cluster size when clusters == 0 (default 3 * spacing)
  std::vector<PinRegion> pins;  ///< pinned regions (may be empty)
  /// Anatomical boundary conditions (the default): tissue on the crop box's faces where the
  /// volume goes on beyond them, and rigid tissue, are held. `boundary: none` turns them off.
  bool anatomicalBoundary = true;
  /// How deep into the body from a crop face the held band reaches, mm (at least one cell).
  double cropHoldMm = 3.0;
  /// With the anatomical conditions: surface particles that face tissue again across a gap no
  /// wider than this (mm) are held, as the bone that fills such a gap holds them (a skull that
  /// every tissue's range leaves out, as the dark bone of a T1 MRI). 0: off.
  double boneGapMm = 0.0;
  /// In a scene with contact, keep the two walls of every cut from passing into each other
  /// (a wound pressed shut). Off by default for its cost on long open wounds.
  bool wallContact = false;
  /// A support plane (table, headrest): particles within half a cell of it or behind it (the
  /// side opposite `normal`) are held. Unset: none.
  struct Support {
    Eigen::Vector3d point{0, 0, 0};  ///< mm
    Eigen::Vector3d normal{0, 0, 1}; ///< unit, pointing from the support into the body
  };
  std::optional<Support> support;
};

/// Time stepping and discretisation.
struct SimulationDef {
  double spacingMm = 1.0;        ///< lattice cell size h, mm (> 0)
  double dt = 1.0 / 60.0;        ///< step, s, in [1e-6, 0.1]
  int steps = 120;               ///< number of steps (from `steps`, or round(duration / dt))
  double duration = 2.0;         ///< s, steps * dt
  int substeps = 1;              ///< solver substeps per step (>= 1)
  int iterations = 3;            ///< local-global iterations per substep (>= 1)
  int cgIterations = 4;          ///< conjugate-gradient iterations per global step (>= 1)
  Eigen::Vector3d gravity{0, 0, -9810}; ///< mm/s^2
  int threads = 0;               ///< worker threads; 0 = all cores (results do not depend on it)
  std::optional<PhysicsDef> physics; ///< unset: no solver stage (rigid tissue)
};

/// A scripted instrument.
/// The part of an instrument that pushes tissue: a box on the blade's plane. Its rectangle is
/// given in blade-local mm (a along the blade's direction, b across it in the blade's plane,
/// the same frame as blade.edge); it is thickness_mm thick along the blade's normal.
struct ContactBody {
  Eigen::Vector2d lo{-20.0, 0.0}; ///< blade-local mm, the rectangle's low corner
  Eigen::Vector2d hi{0.0, 6.0};   ///< blade-local mm, its high corner (above lo on both axes)
  double thicknessMm = 0.5;       ///< mm (> 0)
  double friction = 0.3;          ///< Coulomb coefficient against tissue (>= 0)
};

/// instruments[i].grasp (forceps): the jaws close at close_s on the tissue between them, a
/// box in blade-local mm like a contact body ([a_lo, b_lo] to [a_hi, b_hi], depth_mm along
/// the blade's normal), and hold it in the instrument's frame, so it moves with the
/// trajectory, until open_s.
struct GraspDef {
  Eigen::Vector2d lo{-2.0, -2.0}; ///< blade-local mm
  Eigen::Vector2d hi{2.0, 2.0};   ///< blade-local mm (above lo on both axes)
  double depthMm = 2.0;           ///< mm, the jaws' opening (> 0)
  double closeS = 0.0;            ///< s, when the jaws close (>= 0)
  std::optional<double> openS;    ///< s, when they open (> close_s); none: they stay closed
};

struct Instrument {
  std::string name = "scalpel";  ///< unique
  /// "scalpel": the edge cuts (and the contact body, when given, pushes); "retractor": it
  /// only pushes (contact is required, nothing is cut); "forceps": it grasps (grasp is
  /// required; a contact body, when given, pushes), nothing is cut.
  std::string type = "scalpel";
  std::optional<ContactBody> contact; ///< none: the instrument passes through tissue it does not cut
  std::optional<GraspDef> grasp;      ///< forceps only
  /// Whether its edge cuts (only a scalpel's does).
  bool cuts() const { return type == "scalpel"; }
  double bladeLengthMm = 20.0;   ///< mm, cutting-edge length (> 0)
  Trajectory trajectory;         ///< keyframes, interpolation and edge
  std::string recordedFile;      ///< a recorded trajectory's file as written ("" for keyframes)
  std::vector<std::size_t> recordedRows; ///< the file row of each keyframe of a recorded trajectory
};

/// The planned incision the trainee is scored against.
struct Target {
  std::vector<Eigen::Vector3d> path;    ///< mm, points on the skin surface (>= 2)
  std::vector<double> depthMm;          ///< mm, planned depth at each path point (> 0)
  Eigen::Vector3d depthDirection{0, 0, -1}; ///< unit direction in which depth is measured
  double toleranceMm = 1.0;             ///< mm, completeness/precision tolerance (> 0)
  std::vector<std::string> pointWhere;  ///< "file:line:col" of each path point, for messages
  /// The bottom of the planned cut under path point @p i: path[i] + depthMm[i] * depthDirection.
  Eigen::Vector3d bottom(std::size_t i) const { return path[i] + depthMm[i] * depthDirection; }
};

/// A volume to remove (excision).
struct ExciseDef {
  enum class Kind {
    Box, ///< everything inside `box`
    Loop ///< the prism under a closed surface loop, `depthMm` deep along the target's depth direction
  };
  Kind kind = Kind::Box;
  Aabb box;                          ///< mm, Kind::Box
  std::vector<Eigen::Vector3d> loop; ///< mm, Kind::Loop: >= 3 points, closed implicitly
  double depthMm = 0.0;              ///< mm, Kind::Loop (> 0)
};

/// How the swept surface is turned into a topological cut.
struct CutDef {
  enum class Mode {
    Split, ///< cells are split along the swept surface (accurate)
    Snap   ///< only faces between cells are dissociated (cheaper, O(h) staircase)
  };
  Mode mode = Mode::Split;
  std::optional<ExciseDef> excise; ///< unset: nothing is removed
  /// follow_tissue: the blade cuts the tissue where it is now (its edge mapped back to rest
  /// coordinates through the current displacement), not where it was at rest.
  bool followTissue = false;
};

/// The view.
struct CameraDef {
  enum class Kind {
    Auto,   ///< with a target: its centre along the skin normal; else the body from above and in front
    LookAt, ///< eye / target / up
    Orbit   ///< circle around `center`
  };
  Kind kind = Kind::Auto;
  Eigen::Vector3d eye{0, -150, 120};  ///< mm, LookAt
  Eigen::Vector3d target{0, 0, 0};    ///< mm, LookAt
  Eigen::Vector3d up{0, 0, 1};        ///< LookAt (normalised)
  double fovDeg = 40.0;               ///< vertical field of view, degrees, in (0, 180)
  Eigen::Vector3d center{0, 0, 0};    ///< mm, Orbit
  double radiusMm = 150.0;            ///< mm, Orbit (> 0)
  double elevationDeg = 30.0;         ///< degrees above the x-y plane, Orbit, in [-90, 90]
  double turns = 1.0;                 ///< full turns over the run, Orbit
};

/// A directional light.
struct LightDef {
  Eigen::Vector3d direction{-0.3, 0.5, -1.0}; ///< direction the light travels (normalised)
  Eigen::Vector3d color{1, 1, 1};             ///< linear RGB in [0, 1]
  double intensity = 1.0;                     ///< >= 0
};

/// Off-screen rendering; present only when the scenario has a `render` section.
struct RenderDef {
  enum class ColorMode { Tissue, Strain };
  int width = 640;                   ///< pixels, 1..16384
  int height = 480;                  ///< pixels, 1..16384
  int everySteps = 1;                ///< a frame every k steps (from every_steps or fps)
  CameraDef camera;
  std::vector<LightDef> lights;      ///< one default light when the file gives none
  bool lightsDefault = false;        ///< the file gave no lights (the default camera then lights its view)
  Eigen::Vector3d background{0.1, 0.1, 0.12}; ///< linear RGB in [0, 1]
  int samples = 1;                   ///< multisample count, 1..16
  ColorMode colorMode = ColorMode::Tissue;
};

/// Report options (a report is always written).
struct ReportDef {
  bool html = true;      ///< write report.html beside report.json
  bool keyFrames = true; ///< embed key frames in the HTML (needs a render section)
};

/// A validated scenario.
struct Scenario {
  std::string name;          ///< from the file, or the file's stem
  std::string description;
  std::string sourceName;    ///< the file name used in messages ("pad.yaml")
  std::string baseDir;       ///< directory relative paths are resolved against
  VolumeDef volume;
  std::vector<Tissue> tissues;   ///< classification order: the first listed range that holds a value wins
  std::size_t outerTissue = 0;   ///< index of the tissue whose lower bound is the outer surface
  SimulationDef simulation;
  std::vector<Instrument> instruments;
  std::optional<Target> target;  ///< unset: the report has no accuracy section
  CutDef cut;
  std::optional<RenderDef> render;
  ReportDef report;
  std::vector<Criterion> criteria; ///< pass criteria (empty: no verdict)
  std::vector<std::string> warnings; ///< non-fatal findings, "file:line:col: message"

  bool hasPhysics() const { return simulation.physics.has_value(); }
  bool hasRender() const { return render.has_value(); }
  /// True if any tissue flows plastically (creep > 0).
  bool hasPlasticity() const;
  /// The iso value (volume units) of the outer surface: the outer tissue's lower bound.
  float surfaceIso() const { return tissues.at(outerTissue).minValue; }
  /// The materials in tissue order (what engine::BodyDef::materials wants).
  std::vector<engine::Material> materials() const;
};

/// Parse options.
struct ParseOptions {
  /// "KEY=VALUE" edits applied to the YAML tree before validation, in order. KEY is a dotted
  /// path with list indices ("simulation.dt", "tissues[0].material.youngs_modulus_kpa"); VALUE is YAML
  /// ("0.01", "snap", "[0, 0, -9810]"). Missing maps on the path are created; an index equal
  /// to a list's size appends. Errors name the override ("--set KEY=VALUE: ...").
  std::vector<std::string> overrides;
};

/// Reads and validates the scenario file @p path. Relative paths in it resolve against its
/// directory. Throws incise::InputError listing every problem found, one per line, as
/// "file:line:column: key.path problem" (1-based positions).
Scenario parseScenarioFile(const std::string& path, const ParseOptions& options = {});

/// Same as parseScenarioFile for YAML text @p yaml; @p displayName names it in messages and
/// @p baseDir is where relative paths resolve.
Scenario parseScenarioString(const std::string& yaml, const std::string& displayName,
                             const std::string& baseDir, const ParseOptions& options = {});

/// The directory of the built-in scenarios (assets/scenarios).
std::string builtinScenarioDir();

/// The world box (mm) to crop the volume to, or nothing for the whole volume. For Crop::Auto:
/// the union of the instruments' reach boxes, the target's path and bottoms and the excision,
/// grown by volume.marginMm.
std::optional<Aabb> cropRegion(const Scenario& scenario);

/// The tissues as classification ranges, in order (an iso tissue ends at +FLT_MAX).
std::vector<volumes::TissueRange> tissueRanges(const Scenario& scenario);

/// Throws incise::InputError if a target path point or its planned bottom lies outside
/// @p bounds (world mm; the loaded volume's bounds), naming the point's position in the file.
/// Does nothing without a target.
void checkTargetInside(const Scenario& scenario, const volumes::WorldBox& bounds);

/// How the run samples the volume: the simulation spacing, the crop box (cropRegion) and the
/// tissue ranges.
volumes::FieldOptions fieldOptions(const Scenario& scenario);

/// Throws incise::InputError when the outer surface's iso value leaves no sample, or every
/// sample, of @p field (the cropped, resampled volume; its one-sample border excluded) inside
/// the tissue, naming the scenario file, the tissue's key and the data's range there.
struct SampledFieldRange {
  float min = 0, max = 0; ///< volume units
};
SampledFieldRange checkIsoInRange(const Scenario& scenario, const std::vector<float>& values,
                                  const std::array<int, 3>& dims);

/// What `incise validate` checks beyond the file itself: reads the volume, checks the target
/// against its bounds, and samples the cropped field to check the iso value. Returns the
/// lattice dims and the data's range there.
/// @throws InputError as the run would, before any meshing
SampledFieldRange validateAgainstVolume(const Scenario& scenario);

} // namespace incise::scenarios
