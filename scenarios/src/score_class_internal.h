// score-class's runs and its report writer.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace incise::scenarios {

/// How one trainee's run ended.
struct TraineeOutcome {
  int exitCode = -1;   ///< the run's exit code (-1: not run)
  double wallS = 0;    ///< s
  double cpuS = 0;     ///< user + system, s
};

/// What the class runs did, for the class report.
struct ClassRun {
  std::string scenario;
  std::vector<std::string> names, files;
  std::vector<TraineeOutcome> outcomes;
  double meshMs = 0;      ///< reading and meshing the shared scene, ms
  bool meshShared = true; ///< false: each run meshed its own scene
  int jobs = 1;
  double wallS = 0;       ///< the class so far, s
};

/// Reads each trainee's report (staging/trainees/NAME/report.json) and log and writes
/// class.json, class.csv and class.html into @p staging. Returns the class's exit code.
int writeClassReport(const ClassRun& run, const std::filesystem::path& staging);

} // namespace incise::scenarios
