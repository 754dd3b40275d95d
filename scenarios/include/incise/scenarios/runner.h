// The run loop: plans the stages a scenario needs, runs them step by step and writes the
// report. What a run writes, all under the output directory and all at once (the directory
// is built under a temporary name and renamed into place, so a failed run leaves nothing):
//
//   report.json            metrics, timing, topology, stability counters, stages
//   report.html            the same as a page (unless report.html is false)
//   meshes/cut_walls.vtp   the achieved cut (one side of each cut wall), rest coordinates
//   meshes/swept.vtp       the blade's swept surface
//   meshes/planned.vtp     the planned incision (with a target)
//   meshes/surface_final.vtp  the tissue boundary at the end (deformed when physics ran)
//   frames/frame_NNNNN.png with a render section
//   state/particles.bin    with RunOptions::writeState: every particle's rest and final
//                          position ("INCISEST", u64 count, then count x 6 float64, mm)
//   state/surface_final.ply  with writeState: the final surface (binary PLY)
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "incise/scenarios/report.h"
#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

/// A scene read, sampled and meshed once, for runs of one scenario that differ only in their
/// instruments (`incise score-class`: every trainee on the same mesh). Made by
/// prepareSharedScene; a run given one takes its mesh, so each is used by one run (a process
/// that forks after preparing it gives every child its own copy).
struct SharedScene;
struct SharedSceneDeleter {
  void operator()(SharedScene* scene) const;
};
using SharedScenePtr = std::unique_ptr<SharedScene, SharedSceneDeleter>;

/// Reads, crops, samples and meshes @p scenario's scene as a run would. The crop must not
/// depend on the instruments (volume.crop a box or none), or runs with other instruments would
/// need another mesh. Throws InputError as runScenario does.
SharedScenePtr prepareSharedScene(const Scenario& scenario);

/// Milliseconds prepareSharedScene took (read, classify and mesh).
double sharedSceneMs(const SharedScene& scene);

struct RunOptions {
  std::string outDir;   ///< output directory (created)
  bool force = false;   ///< replace an existing output directory
  int threads = -1;     ///< worker threads; -1: the scenario's simulation.threads
  bool progress = true; ///< show progress on a terminal (never when CI is set or not a TTY)
  bool writeState = false; ///< also write state/ (what a sweep compares runs by)
  bool ignoreMemoryEstimate = false; ///< run even when the scene's estimated memory exceeds what is available
  SharedScene* scene = nullptr; ///< set: the run uses this scene and takes its mesh instead of meshing its own
};

/// What a run ended with.
struct RunResult {
  RunReport report;      ///< what report.json says
  int exitCode = 0;      ///< 0 done, 3 stopped because the simulation became unstable
};

/// Runs @p scenario and writes its outputs. Throws InputError for problems found before the
/// run starts (unwritable or existing output directory, a target outside the volume, ...);
/// a run that becomes unstable still writes its report, with exitCode 3.
RunResult runScenario(const Scenario& scenario, const RunOptions& options);

} // namespace incise::scenarios
