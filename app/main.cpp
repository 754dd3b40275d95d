// The incise command line: parses arguments and calls the modules.
//
// Exit codes: 0 success, 1 internal error, 2 bad input (file, value or option), 3 a
// simulation that could not be kept stable, 130 / 143 a run stopped by SIGINT / SIGTERM (its
// report, marked incomplete, is written).

#include <filesystem>
#include <iostream>
#include <tuple>
#include <string>

#include <CLI/CLI.hpp>

#include "incise/base/error.h"
#include "incise/scenarios/mesh_job.h"
#include "incise/scenarios/runner.h"
#include "incise/scenarios/scenario.h"
#include "incise/scenarios/score_class.h"
#include "incise/scenarios/sweep.h"
#include "incise/volumes/inspect.h"
#include "incise/volumes/volume.h"

namespace {

int runInspect(const std::string& volumePath, bool json, long long maxVoxels) {
  incise::volumes::ReadOptions ro;
  ro.maxVoxels = maxVoxels;
  const auto volume = incise::volumes::readVolume(volumePath, ro);
  const auto stats = incise::volumes::computeStats(volume);
  if (json)
    std::cout << incise::volumes::inspectJson(volume, stats).dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << '\n';
  else
    std::cout << incise::volumes::inspectText(volume, stats);
  return 0;
}

int runMesh(incise::scenarios::MeshJob job, const std::string& roi) {
  if (!roi.empty())
    job.roi = incise::scenarios::parseRoi(roi, "--roi");
  const auto stats = incise::scenarios::runMeshJob(job);
  std::cout << "cells " << stats["cells"] << ", darts " << stats["darts"] << ", vertices "
            << stats["vertices"] << ", boundary triangles " << stats["boundary_triangles"]
            << "\narea " << stats["area_mm2"].get<double>() << " mm^2, volume "
            << stats["volume_mm3"].get<double>() << " mm^3, mass "
            << stats["mass_g"].get<double>() << " g\n";
  if (stats.contains("valid"))
    std::cout << "valid " << stats["valid"] << ", closed " << stats["closed"] << ", manifold "
              << stats["manifold"] << '\n';
  std::cout << "mesh " << stats["timing_ms"]["mesh"].get<double>() << " ms ("
            << stats["cells_per_second"].get<double>() / 1000.0 << "k cells/s)\n";
  if (!job.outMesh.empty())
    std::cout << "wrote " << job.outMesh << '\n';
  const bool ok = !stats.contains("valid") ||
                  (stats["valid"].get<bool>() && stats["closed"].get<bool>() &&
                   stats["manifold"].get<bool>());
  return ok ? 0 : 1;
}

/// This program's own path, to start sweep runs with.
std::string selfExecutable() {
  std::error_code ec;
  const auto p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

std::string scenarioPath(const std::string& given) {
  return given.empty() ? incise::scenarios::builtinScenarioDir() + "/default.yaml" : given;
}

int runValidate(const std::string& path, const std::vector<std::string>& overrides) {
  incise::scenarios::ParseOptions po;
  po.overrides = overrides;
  const auto sc = incise::scenarios::parseScenarioFile(scenarioPath(path), po);
  // The volume too: the target against its bounds and the iso value against its data.
  const auto range = incise::scenarios::validateAgainstVolume(sc);
  std::cout << sc.sourceName << ": valid (" << sc.simulation.steps << " steps of " << sc.simulation.dt
            << " s, " << sc.tissues.size() << " tissues, " << sc.instruments.size()
            << " instruments; data in the cropped volume " << range.min << " to " << range.max << ")\n";
  for (const auto& w : sc.warnings)
    std::cout << "warning: " << w << '\n';
  return 0;
}

int runRun(const std::string& path, const std::vector<std::string>& overrides,
           const incise::scenarios::RunOptions& options) {
  incise::scenarios::ParseOptions po;
  po.overrides = overrides;
  const auto sc = incise::scenarios::parseScenarioFile(scenarioPath(path), po);
  const auto result = incise::scenarios::runScenario(sc, options);
  const incise::scenarios::RunReport& r = result.report;
  std::cout << "scenario " << sc.name << ": ";
  if (r.score)
    std::cout << "score " << *r.score << ", ";
  std::cout << "wall " << r.timing.wallS << " s\n";
  std::cout << "wrote " << options.outDir << "/report.json\n";
  for (const auto& w : r.warnings)
    std::cerr << "warning: " << w << '\n';
  if (!r.completeness.complete)
    std::cerr << "stopped after step " << r.completeness.stepsDone << " of " << r.completeness.stepsPlanned
              << "; the report covers the steps done\n";
  if (r.stability && r.stability->stopped)
    std::cerr << "unstable: " << r.stability->stopped->reason << '\n';
  return result.exitCode;
}

} // namespace

int main(int argc, char** argv) {
  CLI::App app{"incise: headless surgical-simulation training.\n"
               "Volumes are files (.nii, .nii.gz, .mha, .mhd, .nrrd, .nhdr, .vdb), DICOM "
               "directories or built-in phantoms (phantom:skin-pad, phantom:sphere?radius=20, "
               "phantom:torus, phantom:slab)."};
  app.require_subcommand(1);
  long long maxVoxels = 1'000'000'000;
  app.add_option("--max-voxels", maxVoxels, "refuse volumes with more voxels than this")
      ->capture_default_str();

  auto* inspect = app.add_subcommand("inspect", "describe a volume: size, spacing, orientation, "
                                                "value range, units and suggested iso values");
  std::string inspectVolume;
  bool inspectJson = false;
  inspect->add_option("VOLUME", inspectVolume, "volume file, DICOM directory or phantom")->required();
  inspect->add_flag("--json", inspectJson, "print JSON instead of text");

  auto* mesh = app.add_subcommand("mesh", "build the volumetric G-map of a volume and write its "
                                          "boundary mesh");
  incise::scenarios::MeshJob job;
  std::string roi;
  double spacing = 0;
  mesh->add_option("VOLUME", job.volume, "volume file, DICOM directory or phantom")->required();
  mesh->add_option("--iso", job.iso, "iso value: inside is above it (volume units)")->required();
  mesh->add_option("--spacing", spacing, "resample to this cell size (mm) first");
  mesh->add_option("--roi", roi, "region of interest X0,Y0,Z0,X1,Y1,Z1 in world mm");
  mesh->add_option("--out", job.outMesh, "boundary mesh (.vtp, .ply or .obj)")->required();
  mesh->add_option("--stats", job.statsPath, "statistics JSON file");
  bool noValidate = false;
  mesh->add_flag("--no-validate", noValidate, "skip the whole-map checks (faster)");

  auto* validate = app.add_subcommand("validate", "check a scenario file without running it");
  std::string validatePath;
  std::vector<std::string> overrides;
  validate->add_option("SCENARIO", validatePath, "scenario YAML (default: the built-in default)");
  validate->add_option("--set", overrides, "override a key: KEY=VALUE (repeatable)");

  auto* run = app.add_subcommand("run", "run a scenario and write its report");
  std::string runPath;
  incise::scenarios::RunOptions runOptions;
  run->add_option("SCENARIO", runPath, "scenario YAML (default: the built-in default)");
  run->add_option("--out", runOptions.outDir, "output directory")->required();
  run->add_option("--set", overrides, "override a key: KEY=VALUE (repeatable)");
  run->add_option("--threads", runOptions.threads, "worker threads (results do not depend on it)");
  run->add_flag("--force", runOptions.force, "replace an existing output directory");
  bool quiet = false;
  run->add_flag("--quiet", quiet, "no progress line");
  run->add_flag("--ignore-memory-estimate", runOptions.ignoreMemoryEstimate,
                "run even when the scene's estimated memory exceeds what is available");
  run->add_flag("--state", runOptions.writeState, "also write state/ (particles and final surface, read by sweeps)");

  auto* sweep = app.add_subcommand("sweep", "run a scenario over the product of some settings and compare every "
                                            "run with a reference run (error against run time)");
  incise::scenarios::SweepSpec sweepSpec;
  std::vector<std::string> varies, sweepSets;
  std::string sweepReference, sweepShard, sweepFile;
  sweep->add_option("SCENARIO", sweepSpec.scenario, "scenario YAML (default: the built-in default)");
  sweep->add_option("--file", sweepFile, "a sweep file (scenario, set, vary, reference), e.g. assets/sweeps/*.yaml");
  sweep->add_option("--vary", varies, "KEY=V1,V2,...: a scenario key (as --set takes it) or threads (repeatable)");
  sweep->add_option("--set", sweepSets, "override a key in every run: KEY=VALUE (repeatable)");
  sweep->add_option("--reference", sweepReference, "KEY=V,...: the run the others are compared with "
                                                   "(default: the finest value of each key)");
  sweep->add_option("--out", sweepSpec.outDir, "output directory")->required();
  sweep->add_option("--jobs", sweepSpec.jobs, "runs at once")->capture_default_str();
  sweep->add_option("--shard", sweepShard, "I/N: run every N-th point from I (N alone: the index from "
                                           "SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX)");
  sweep->add_flag("--dry-run", sweepSpec.dryRun, "list the runs; run nothing");
  sweep->add_flag("--force", sweepSpec.force, "replace an earlier sweep's folder");
  sweep->add_flag("--quiet", quiet, "no progress line");

  auto* merge = app.add_subcommand("sweep-merge", "join the shard folders of one sweep into one sweep");
  std::vector<std::string> shardDirs;
  std::string mergeOut;
  bool mergeForce = false;
  merge->add_option("SHARDS", shardDirs, "shard folders (every shard of the sweep)")->required();
  merge->add_option("--out", mergeOut, "output directory")->required();
  merge->add_flag("--force", mergeForce, "replace an earlier sweep's folder");

  auto* scoreClass = app.add_subcommand("score-class", "score every trainee's recorded trajectory on one scenario "
                                                      "(meshed once) and write a class report");
  incise::scenarios::ClassSpec classSpec;
  scoreClass->add_option("SCENARIO", classSpec.scenario, "scenario YAML; instruments[0] takes each trajectory")->required();
  scoreClass->add_option("TRAJECTORY", classSpec.trajectories, "recorded trajectories (.csv, .json) or folders of them")
      ->required();
  scoreClass->add_option("--out", classSpec.outDir, "output directory")->required();
  scoreClass->add_option("--set", classSpec.overrides, "override a key in every run: KEY=VALUE (repeatable)");
  scoreClass->add_option("--jobs", classSpec.jobs, "runs at once")->capture_default_str();
  scoreClass->add_option("--threads", classSpec.threads, "worker threads of each run (0: every core)")->capture_default_str();
  scoreClass->add_flag("--force", classSpec.force, "replace an earlier class folder");
  scoreClass->add_flag("--quiet", quiet, "no progress line");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }

  try {
    if (*inspect)
      return runInspect(inspectVolume, inspectJson, maxVoxels);
    if (*validate)
      return runValidate(validatePath, overrides);
    if (*run) {
      if (run->count("--threads") && (runOptions.threads < 0 || runOptions.threads > 4096))
        throw incise::InputError("--threads " + std::to_string(runOptions.threads) +
                                 ": give 1 to 4096 worker threads, or 0 for every core");
      runOptions.progress = !quiet;
      return runRun(runPath, overrides, runOptions);
    }
    if (*sweep) {
      if (!sweepFile.empty()) {
        incise::scenarios::SweepSpec fromFile = incise::scenarios::readSweepFile(sweepFile);
        if (!sweepSpec.scenario.empty()) fromFile.scenario = sweepSpec.scenario;
        fromFile.outDir = sweepSpec.outDir;
        fromFile.jobs = sweepSpec.jobs;
        fromFile.dryRun = sweepSpec.dryRun;
        fromFile.force = sweepSpec.force;
        sweepSpec = fromFile;
      }
      sweepSpec.scenario = scenarioPath(sweepSpec.scenario);
      for (const auto& v : varies) sweepSpec.axes.push_back(incise::scenarios::parseSweepAxis(v));
      sweepSpec.overrides.insert(sweepSpec.overrides.end(), sweepSets.begin(), sweepSets.end());
      if (!sweepReference.empty()) sweepSpec.reference = incise::scenarios::parseSweepReference(sweepReference);
      if (!sweepShard.empty()) std::tie(sweepSpec.shardIndex, sweepSpec.shardCount) = incise::scenarios::parseShard(sweepShard);
      sweepSpec.progress = !quiet;
      sweepSpec.executable = selfExecutable();
      return incise::scenarios::runSweep(sweepSpec);
    }
    if (*merge)
      return incise::scenarios::mergeSweeps(shardDirs, mergeOut, mergeForce);
    if (*scoreClass) {
      classSpec.scenario = scenarioPath(classSpec.scenario);
      classSpec.progress = !quiet;
      return incise::scenarios::scoreClass(classSpec);
    }
    if (*mesh) {
      job.maxVoxels = maxVoxels;
      if (mesh->count("--spacing")) {
        if (!(spacing > 0))
          throw incise::InputError("--spacing: must be a positive cell size in mm, got " +
                                   std::to_string(spacing));
        job.spacingMm = spacing;
      }
      job.validate = !noValidate;
      return runMesh(job, roi);
    }
  } catch (const incise::InputError& e) {
    std::cerr << "error: " << e.what() << '\n';
    return 2;
  } catch (const incise::UnstableError& e) {
    std::cerr << "unstable: " << e.what() << '\n';
    return 3;
  } catch (const std::exception& e) {
    std::cerr << "internal error: " << e.what() << '\n';
    return 1;
  }
  return 0;
}
