// `incise score-class`: one scenario, many recorded trajectories (a course's trainees), one
// mesh. The scene is read and meshed once; each trainee's run is a child process forked after
// meshing (so it starts with its own copy of the mesh), up to `jobs` at once. What it writes,
// all at once (the folder is staged and renamed):
//
//   class.json   every trainee's row (score, accuracy, kinematics, no-go, verdict) and the
//                class distribution, the shared mesh's time and the runs' times
//   class.csv    the rows as a table
//   class.html   the table, the score distribution, each trainee's key frames (when the
//                scenario renders) and depth and deviation profiles
//   trainees/NAME/  each trainee's own run folder (report.json, report.html, meshes/, ...)
//   trainees/NAME.log  what the run printed
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace incise::scenarios {

struct ClassSpec {
  std::string scenario;                  ///< scenario YAML; instrument 0 gets each trajectory
  std::vector<std::string> trajectories; ///< .csv / .json files, or folders holding them
  std::vector<std::string> overrides;    ///< --set KEY=VALUE for every run
  std::string outDir;                    ///< class folder
  int jobs = 1;                          ///< runs at once (>= 1)
  int threads = 1;                       ///< worker threads of each run (>= 0, 0: all cores)
  bool force = false;                    ///< replace an earlier class folder
  bool progress = true;                  ///< a progress line on a terminal
};

/// The trajectory files of @p inputs: files as given, folders' .csv and .json files in name
/// order. Throws InputError for a missing path, an empty folder or two trainees of one name.
std::vector<std::string> classTrajectoryFiles(const std::vector<std::string>& inputs);

/// Scores the class. Returns the exit code: 0 when every trainee was scored (a failed
/// verdict is a result, not an error), 3 when a run's physics became unstable (its row says
/// so), 1 when a run failed otherwise. Throws InputError before anything runs when the
/// scenario or any trajectory file is bad (every problem listed).
int scoreClass(const ClassSpec& spec);

/// The class summary of trainee reports: @p names[i] is the trainee of @p reports[i] (null for
/// a run that wrote none), @p status[i] "ok", "unstable" or "failed". What class.json holds
/// under "trainees" and "distribution".
nlohmann::json classSummary(const std::vector<std::string>& names, const std::vector<nlohmann::json>& reports,
                            const std::vector<std::string>& status);

} // namespace incise::scenarios
