// Error against run time: a scenario run over the cross product of some settings, each run in
// its own process, every run compared with a reference run.
//
//   incise sweep SCENARIO --vary KEY=V1,V2 [--vary ...] [--reference KEY=V,...] --out DIR
//
// A sweep folder holds runs/<id>/ (each an ordinary run folder, with its state/ files) and
// shard.json (the points this process ran, with their wall and CPU seconds and peak memory).
// The assembly step (at the end of an unsharded sweep, or `incise sweep-merge` over shards)
// reads every run, compares it with the reference and writes sweep.json, sweep.csv and
// sweep.html. A failed or unstable run is a row with its reason.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace incise::scenarios {

/// One varied key and its values, in the order given.
struct SweepAxis {
  std::string key;                 ///< a scenario key (as --set takes it) or "threads"
  std::vector<std::string> values; ///< >= 1
};

struct SweepSpec {
  std::string scenario;                   ///< scenario file as given (built-in names allowed)
  std::vector<std::string> overrides;     ///< --set KEY=VALUE applied to every run
  std::vector<SweepAxis> axes;            ///< the product, first axis slowest
  /// The reference point, one value per axis; empty: the finest of each axis (the smallest
  /// cell size, dt and cluster radius, the most substeps and iterations, split over snap,
  /// else the last value listed).
  std::vector<std::pair<std::string, std::string>> reference;
  std::string outDir;
  int jobs = 1;                           ///< runs at once
  std::size_t shardIndex = 0, shardCount = 1;
  bool dryRun = false;                    ///< list the runs, run nothing
  bool force = false;                     ///< replace an existing sweep folder
  bool progress = true;                   ///< progress line on a terminal (never in CI)
  std::string executable;                 ///< the incise binary that runs each point
};

/// One point of the product.
struct SweepPoint {
  std::size_t index = 0;                                   ///< in the product
  std::string id;                                          ///< folder name under runs/
  std::vector<std::pair<std::string, std::string>> values; ///< one per axis
};

/// Parses "KEY=V1,V2,..." (the --vary form). Throws InputError naming the option.
SweepAxis parseSweepAxis(const std::string& text);
/// Parses "KEY=V,KEY=V" (the --reference form).
std::vector<std::pair<std::string, std::string>> parseSweepReference(const std::string& text);
/// Parses "I/N" or "N" (the --shard form; with N alone the index comes from
/// SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX). Returns {index, count}.
std::pair<std::size_t, std::size_t> parseShard(const std::string& text);
/// Reads a sweep file (assets/sweeps/*.yaml): scenario, set, vary, reference.
SweepSpec readSweepFile(const std::string& path);

/// Every point of the product, in order. Throws InputError for an empty product or a
/// duplicated key.
std::vector<SweepPoint> sweepPoints(const SweepSpec& spec);
/// The reference point's index. Throws InputError when --reference is not in the product.
std::size_t referencePoint(const SweepSpec& spec, const std::vector<SweepPoint>& points);
/// Checks every point before anything runs: each parses as a scenario (unknown keys and
/// values of the wrong type are InputErrors naming the key), shards in range.
void checkSweep(const SweepSpec& spec, const std::vector<SweepPoint>& points);

/// Runs this shard's points and, when unsharded, assembles the sweep. Returns the exit code
/// (0, or 2 for bad input caught before any run). Throws InputError for bad input.
int runSweep(const SweepSpec& spec);
/// Joins shard folders (each written with the same spec) into @p outDir.
int mergeSweeps(const std::vector<std::string>& shardDirs, const std::string& outDir, bool force);

/// Compares a run folder with the reference run folder (both with state/): the final surface
/// (Hausdorff, mean), particle displacements at the reference's rest points (RMS, max) and the
/// surface's area and enclosed volume. Exposed for tests.
nlohmann::json compareRunStates(const std::string& runDir, const std::string& referenceDir);

} // namespace incise::scenarios
