// What the sweep's translation units share: the spec as JSON (shard.json), the overrides of
// one point, the outcome of one run, and the assembly of a finished sweep folder.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "incise/scenarios/sweep.h"

namespace incise::scenarios {

/// The spec's content that defines the sweep (not where or how it runs): shards of one sweep
/// carry equal specs.
nlohmann::json specJson(const SweepSpec& spec);
SweepSpec specFromJson(const nlohmann::json& j);

/// The --set overrides of @p point (the spec's, then the point's), and its thread count
/// (empty: not varied).
std::vector<std::string> pointOverrides(const SweepSpec& spec, const SweepPoint& point, std::string* outThreads);

/// How one point's process ended.
struct RunOutcome {
  std::size_t index = 0;
  int exitCode = -1;      ///< -1: not run (stopped)
  int signal = 0;         ///< the signal that ended it, 0 when it exited
  double wallS = 0, cpuS = 0, peakMb = 0;
  std::string lastError;  ///< the last "error:" or "unstable:" line of its log
};
nlohmann::json outcomeJson(const RunOutcome& o);
RunOutcome outcomeFromJson(const nlohmann::json& j);

/// Runs @p points (this shard's) under @p runsDir, up to spec.jobs at once.
std::vector<RunOutcome> runPoints(const SweepSpec& spec, const std::vector<SweepPoint>& points,
                                  const std::string& runsDir);

/// Reads every run under @p runsDir, compares each with the reference and writes sweep.json,
/// sweep.csv and sweep.html into @p outDir.
void assembleSweep(const SweepSpec& spec, const std::vector<SweepPoint>& points, std::size_t reference,
                   const std::vector<RunOutcome>& outcomes, const std::string& runsDir, const std::string& outDir);

/// sweep.html from the rows of sweep.json.
std::string sweepHtml(const nlohmann::json& sweep);
/// sweep.csv from the rows of sweep.json.
std::string sweepCsv(const nlohmann::json& sweep);

} // namespace incise::scenarios
