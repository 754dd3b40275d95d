// score-class: parse every trainee's scenario, mesh once, fork one run per trainee (up to
// --jobs at once), then write the class report.
#include "incise/scenarios/score_class.h"

#include <sys/resource.h>
#include <sys/wait.h>
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <new>

#include <oneapi/tbb/global_control.h>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/base/stopwatch.h"
#include "incise/scenarios/runner.h"
#include "incise/scenarios/scenario.h"
#include "output_dir.h"
#include "score_class_internal.h"

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

using Clock = std::chrono::steady_clock;

volatile std::sig_atomic_t gClassStop = 0;
extern "C" void onClassStop(int sig) { gClassStop = sig; }

struct Trainee {
  std::string name, file;
  Scenario scenario;
};

std::string yamlQuoted(const std::string& s) {
  std::string o = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\')
      o += '\\';
    o += c;
  }
  return o + "\"";
}

/// Every trainee's scenario (instrument 0 on the trainee's file), all problems at once, and one
/// crop box for all, so that one mesh serves every run.
std::vector<Trainee> parseTrainees(const ClassSpec& spec, const std::vector<std::string>& files) {
  ParseOptions baseOptions;
  baseOptions.overrides = spec.overrides;
  const Scenario base = parseScenarioFile(spec.scenario, baseOptions);
  if (base.instruments.empty())
    throw InputError(spec.scenario + ": instruments is empty; score-class puts each trajectory on instruments[0]");
  const bool recorded = !base.instruments[0].recordedFile.empty();
  std::vector<Trainee> out;
  std::string errors;
  for (const std::string& file : files) {
    ParseOptions po = baseOptions;
    const std::string abs = fs::absolute(file).lexically_normal().string();
    // A recorded instrument keeps its registration and units; a keyframed one is replaced.
    po.overrides.push_back(recorded ? "instruments[0].trajectory.file=" + yamlQuoted(abs)
                                    : "instruments[0].trajectory={file: " + yamlQuoted(abs) + "}");
    try {
      out.push_back({fs::path(file).stem().string(), file, parseScenarioFile(spec.scenario, po)});
    } catch (const InputError& e) {
      errors += (errors.empty() ? "" : "\n") + std::string(e.what());
    }
  }
  if (!errors.empty())
    throw InputError(errors);
  if (base.volume.crop == VolumeDef::Crop::Auto) {
    Aabb box = Aabb::empty();
    for (const Trainee& t : out)
      if (const std::optional<Aabb> b = cropRegion(t.scenario))
        box.extend(*b);
    for (Trainee& t : out) {
      t.scenario.volume.crop = box.isEmpty() ? VolumeDef::Crop::None : VolumeDef::Crop::Box;
      t.scenario.volume.box = box;
    }
  }
  return out;
}

/// The child: runs one trainee into @p dir with its output in @p log, and never returns.
[[noreturn]] void runChild(const Trainee& t, const fs::path& dir, const fs::path& log, SharedScene* scene, int threads) {
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd >= 0) {
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::close(fd);
  }
  int code = 1;
  try {
    RunOptions o;
    o.outDir = dir.string();
    o.force = true;
    o.threads = threads;
    o.progress = false;
    o.scene = scene;
    const RunResult r = runScenario(t.scenario, o);
    code = r.exitCode;
    if (code == 3 && r.report.stability && r.report.stability->stopped)
      std::fprintf(stderr, "unstable: %s\n", r.report.stability->stopped->reason.c_str());
    std::printf("%s: score %s\n", t.name.c_str(), r.report.score ? std::to_string(*r.report.score).c_str() : "none");
  } catch (const InputError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    code = 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "internal error: %s\n", e.what());
    code = 1;
  }
  std::fflush(stdout);
  std::fflush(stderr);
  ::_exit(code);
}

/// Runs every trainee, up to @p jobs at once; fills each outcome's exit code and times.
void runAll(const std::vector<Trainee>& trainees, const fs::path& dir, SharedScene* scene, const ClassSpec& spec,
            std::vector<TraineeOutcome>& outcomes) {
  struct Running {
    std::size_t index;
    Clock::time_point start;
  };
  std::map<pid_t, Running> running;
  std::size_t next = 0, done = 0;
  const bool progress = spec.progress && ::isatty(2) && !std::getenv("CI");
  while ((next < trainees.size() && !gClassStop) || !running.empty()) {
    while (next < trainees.size() && !gClassStop && running.size() < std::size_t(spec.jobs)) {
      std::fflush(stdout);
      std::fflush(stderr);
      const pid_t pid = ::fork();
      if (pid < 0)
        throw std::runtime_error("score-class: cannot start a run (fork failed)");
      if (pid == 0)
        runChild(trainees[next], dir / trainees[next].name, dir / (trainees[next].name + ".log"), scene, spec.threads);
      running[pid] = {next++, Clock::now()};
    }
    int status = 0;
    struct rusage usage {};
    const pid_t pid = ::wait4(-1, &status, 0, &usage);
    if (pid < 0) {
      if (errno == EINTR)
        continue;
      break;
    }
    const auto it = running.find(pid);
    if (it == running.end())
      continue;
    TraineeOutcome& o = outcomes[it->second.index];
    o.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    o.wallS = std::chrono::duration<double>(Clock::now() - it->second.start).count();
    o.cpuS = double(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) + 1e-6 * double(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
    running.erase(it);
    ++done;
    if (progress) {
      std::fprintf(stderr, "\r  trainees %zu/%zu scored", done, trainees.size());
      std::fflush(stderr);
    }
  }
  if (progress)
    std::fprintf(stderr, "\n");
}

/// While the class runs, SIGINT and SIGTERM stop it from starting more runs (the running ones
/// get the signal too and stop after their step); the previous handlers come back after.
class ClassSignals {
public:
  using Handler = void (*)(int);
  ClassSignals() : int_(std::signal(SIGINT, onClassStop)), term_(std::signal(SIGTERM, onClassStop)) {}
  ~ClassSignals() {
    std::signal(SIGINT, int_);
    std::signal(SIGTERM, term_);
  }
  ClassSignals(const ClassSignals&) = delete;
  ClassSignals& operator=(const ClassSignals&) = delete;

private:
  Handler int_, term_;
};

} // namespace

std::vector<std::string> classTrajectoryFiles(const std::vector<std::string>& inputs) {
  std::vector<std::string> files;
  for (const std::string& in : inputs) {
    std::error_code ec;
    if (fs::is_directory(in, ec)) {
      std::vector<std::string> found;
      for (const auto& e : fs::directory_iterator(in))
        if (e.is_regular_file() && (e.path().extension() == ".csv" || e.path().extension() == ".json"))
          found.push_back(e.path().string());
      if (found.empty())
        throw InputError(in + ": the folder holds no .csv or .json trajectory");
      std::sort(found.begin(), found.end());
      files.insert(files.end(), found.begin(), found.end());
    } else if (fs::is_regular_file(in, ec)) {
      files.push_back(in);
    } else {
      throw InputError(in + ": no such trajectory file or folder");
    }
  }
  if (files.empty())
    throw InputError("score-class: give at least one trajectory file or folder");
  std::map<std::string, std::string> byName;
  for (const std::string& f : files) {
    const std::string name = fs::path(f).stem().string();
    if (byName.count(name))
      throw InputError(f + ": trainee '" + name + "' is also " + byName[name] +
                       "; each trainee's file needs its own name (the name is the file's stem)");
    byName[name] = f;
  }
  return files;
}

int scoreClass(const ClassSpec& spec) {
  if (spec.jobs < 1)
    throw InputError("--jobs must be at least 1, got " + std::to_string(spec.jobs));
  if (spec.threads < 0)
    throw InputError("--threads must be 0 (all cores) or more, got " + std::to_string(spec.threads));
  const auto wall0 = Clock::now();
  // Handle first, so the thread pool that meshing starts can be ended before forking.
  tbb::task_scheduler_handle pool{tbb::attach{}};
  const std::vector<Trainee> trainees = parseTrainees(spec, classTrajectoryFiles(spec.trajectories));
  OutputDir out(spec.outDir, spec.force);
  gClassStop = 0;
  const ClassSignals signals;
  const fs::path runs = out.staging() / "trainees";
  fs::create_directories(runs);

  SharedScenePtr scene = prepareSharedScene(trainees.front().scenario);
  const double meshMs = sharedSceneMs(*scene);
  // A forked child gets a copy of the mesh, but only the forking thread: end the pool's
  // workers first. If they cannot be ended, every child meshes its own scene.
  const bool shared = tbb::finalize(pool, std::nothrow);
  std::vector<TraineeOutcome> outcomes(trainees.size());
  runAll(trainees, runs, shared ? scene.get() : nullptr, spec, outcomes);
  if (gClassStop)
    return 128 + int(gClassStop);

  ClassRun run;
  run.scenario = spec.scenario;
  run.meshMs = meshMs;
  run.meshShared = shared;
  run.jobs = spec.jobs;
  for (std::size_t i = 0; i < trainees.size(); ++i) {
    run.names.push_back(trainees[i].name);
    run.files.push_back(trainees[i].file);
  }
  run.outcomes = outcomes;
  run.wallS = std::chrono::duration<double>(Clock::now() - wall0).count();
  const int code = writeClassReport(run, out.staging());
  out.publish();
  return code;
}

} // namespace incise::scenarios
