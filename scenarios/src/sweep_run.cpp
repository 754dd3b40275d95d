// Sweeps: one process per point (posix_spawn, an argument vector, never a shell), up to
// --jobs at once, with each child's wall and CPU time and peak memory; the shard file; and the
// sweep and merge commands.
#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "output_dir.h"
#include "sweep_internal.h"

extern char** environ;

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

volatile std::sig_atomic_t g_stopSignal = 0;
void onStop(int sig) { g_stopSignal = sig; }

/// The last "error:" or "unstable:" line of a run's log (what it died of).
std::string lastErrorLine(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line))
    if (line.rfind("error:", 0) == 0 || line.rfind("unstable:", 0) == 0 || line.rfind("internal error:", 0) == 0)
      last = line;
  return last.substr(0, 400);
}

struct Running {
  std::size_t index;
  std::chrono::steady_clock::time_point start;
};

pid_t spawnPoint(const SweepSpec& spec, const SweepPoint& point, const fs::path& runsDir) {
  std::string threads;
  std::vector<std::string> args{spec.executable, "run", spec.scenario, "--out", (runsDir / point.id).string(),
                                "--state", "--quiet", "--force"};
  for (const auto& o : pointOverrides(spec, point, &threads)) {
    args.push_back("--set");
    args.push_back(o);
  }
  if (!threads.empty()) {
    args.push_back("--threads");
    args.push_back(threads);
  }
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  const std::string log = (runsDir / (point.id + ".log")).string();
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, spec.executable.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0)
    throw InputError(spec.executable + ": cannot start a run (" + std::string(std::strerror(rc)) + ")");
  return pid;
}

void showProgress(bool show, std::size_t done, std::size_t running, std::size_t total, double elapsedS) {
  if (!show) return;
  const double eta = done > 0 ? elapsedS / static_cast<double>(done) * static_cast<double>(total - done) : 0.0;
  std::fprintf(stderr, "\rsweep: %zu/%zu done, %zu running, ETA %.0f s   ", done, total, running, eta);
  if (done == total) std::fprintf(stderr, "\n");
}

} // namespace

nlohmann::json outcomeJson(const RunOutcome& o) {
  return {{"index", o.index}, {"exit_code", o.exitCode}, {"signal", o.signal}, {"wall_s", o.wallS},
          {"cpu_s", o.cpuS},   {"peak_mb", o.peakMb},     {"last_error", o.lastError}};
}

RunOutcome outcomeFromJson(const nlohmann::json& j) {
  RunOutcome o;
  o.index = j.at("index").get<std::size_t>();
  o.exitCode = j.at("exit_code").get<int>();
  o.signal = j.at("signal").get<int>();
  o.wallS = j.at("wall_s").get<double>();
  o.cpuS = j.at("cpu_s").get<double>();
  o.peakMb = j.at("peak_mb").get<double>();
  o.lastError = j.at("last_error").get<std::string>();
  return o;
}

std::vector<RunOutcome> runPoints(const SweepSpec& spec, const std::vector<SweepPoint>& points,
                                  const std::string& runsDirText) {
  const fs::path runsDir(runsDirText);
  fs::create_directories(runsDir);
  std::vector<RunOutcome> outcomes(points.size());
  std::map<pid_t, Running> running;
  const bool show = spec.progress && ::isatty(2) && !std::getenv("CI");
  const auto t0 = std::chrono::steady_clock::now();
  std::size_t next = 0, done = 0;
  for (std::size_t k = 0; k < points.size(); ++k) outcomes[k].index = points[k].index;
  while (done < points.size()) {
    while (!g_stopSignal && next < points.size() && running.size() < static_cast<std::size_t>(spec.jobs)) {
      const pid_t pid = spawnPoint(spec, points[next], runsDir);
      running[pid] = {next, std::chrono::steady_clock::now()};
      ++next;
    }
    if (running.empty()) break; // stopped before every point started
    int status = 0;
    struct rusage usage {};
    const pid_t pid = ::wait4(-1, &status, 0, &usage);
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    auto it = running.find(pid);
    if (it == running.end()) continue;
    RunOutcome& o = outcomes[it->second.index];
    o.wallS = std::chrono::duration<double>(std::chrono::steady_clock::now() - it->second.start).count();
    o.cpuS = static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
             1e-6 * static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
    o.peakMb = static_cast<double>(usage.ru_maxrss) / 1024.0;
    o.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    o.signal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
    o.lastError = lastErrorLine(runsDir / (points[it->second.index].id + ".log"));
    running.erase(it);
    ++done;
    showProgress(show, done, running.size(), points.size(),
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return outcomes;
}

int runSweep(const SweepSpec& spec) {
  const std::vector<SweepPoint> points = sweepPoints(spec);
  checkSweep(spec, points);
  const std::size_t reference = referencePoint(spec, points);
  std::vector<SweepPoint> mine;
  for (const auto& p : points)
    if (p.index % spec.shardCount == spec.shardIndex) mine.push_back(p);
  if (spec.dryRun) {
    for (const auto& p : mine) {
      std::cout << p.id << (p.index == reference ? " (reference)" : "");
      for (const auto& [k, v] : p.values) std::cout << ' ' << k << '=' << v;
      std::cout << '\n';
    }
    std::cout << mine.size() << " of " << points.size() << " runs in this shard; nothing was run\n";
    return 0;
  }
  if (spec.executable.empty() || !fs::exists(spec.executable))
    throw InputError("sweep: cannot find the incise executable to run each point ('" + spec.executable + "')");
  OutputDir out(spec.outDir, spec.force);
  g_stopSignal = 0;
  auto oldInt = std::signal(SIGINT, onStop), oldTerm = std::signal(SIGTERM, onStop);
  const std::vector<RunOutcome> outcomes = runPoints(spec, mine, (out.staging() / "runs").string());
  std::signal(SIGINT, oldInt);
  std::signal(SIGTERM, oldTerm);
  nlohmann::json shard = {{"spec", specJson(spec)},
                          {"shard", {{"index", spec.shardIndex}, {"count", spec.shardCount}}},
                          {"points", points.size()},
                          {"stopped_by", g_stopSignal ? nlohmann::json(g_stopSignal == SIGINT ? "SIGINT" : "SIGTERM") : nlohmann::json()},
                          {"runs", nlohmann::json::array()}};
  for (const auto& o : outcomes) shard["runs"].push_back(outcomeJson(o));
  writeFileAtomically(out.staging() / "shard.json", [&](std::ostream& o) { o << shard.dump(2) << '\n'; });
  if (spec.shardCount == 1)
    assembleSweep(spec, points, reference, outcomes, (out.staging() / "runs").string(), out.staging().string());
  out.publish();
  std::cout << "sweep: " << outcomes.size() << " runs" << (spec.shardCount > 1 ? " (shard " + std::to_string(spec.shardIndex) + " of " + std::to_string(spec.shardCount) + ")" : "")
            << "; wrote " << out.destination().string() << '\n';
  if (g_stopSignal) return 128 + g_stopSignal;
  return 0;
}

int mergeSweeps(const std::vector<std::string>& shardDirs, const std::string& outDir, bool force) {
  if (shardDirs.empty()) throw InputError("sweep-merge: give the shard folders to merge");
  nlohmann::json spec;
  std::size_t count = 0, points = 0;
  std::map<std::size_t, std::pair<RunOutcome, fs::path>> byIndex;
  std::set<std::size_t> shardsSeen;
  for (const auto& dir : shardDirs) {
    const fs::path file = fs::path(dir) / "shard.json";
    std::ifstream in(file);
    if (!in) throw InputError(file.string() + ": not a sweep shard folder (no shard.json)");
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(in);
      const auto& sh = j.at("shard");
      if (spec.is_null()) {
        spec = j.at("spec");
        count = sh.at("count").get<std::size_t>();
        points = j.at("points").get<std::size_t>();
      } else if (j.at("spec") != spec || sh.at("count").get<std::size_t>() != count) {
        throw InputError(file.string() + ": this shard belongs to another sweep (its scenario, keys, values or shard "
                         "count differ from " + shardDirs.front() + "'s)");
      }
      if (!shardsSeen.insert(sh.at("index").get<std::size_t>()).second)
        throw InputError(file.string() + ": shard " + std::to_string(sh.at("index").get<std::size_t>()) + " is given twice");
      for (const auto& r : j.at("runs")) {
        RunOutcome o = outcomeFromJson(r);
        byIndex[o.index] = {o, fs::path(dir) / "runs"};
      }
    } catch (const nlohmann::json::exception& e) {
      throw InputError(file.string() + ": unreadable shard file (" + e.what() + ")");
    }
  }
  if (shardsSeen.size() != count)
    throw InputError("sweep-merge: " + std::to_string(shardsSeen.size()) + " of " + std::to_string(count) +
                     " shards given; pass every shard folder");
  if (byIndex.size() != points) throw InputError("sweep-merge: the shards do not cover every run of the sweep");
  const SweepSpec s = specFromJson(spec);
  const std::vector<SweepPoint> all = sweepPoints(s);
  const std::size_t reference = referencePoint(s, all);
  OutputDir out(outDir, force);
  // The runs are linked (copied where links cannot be made) into one runs/ folder.
  const fs::path runs = out.staging() / "runs";
  fs::create_directories(runs);
  std::vector<RunOutcome> outcomes;
  for (const auto& p : all) {
    const auto& [o, from] = byIndex.at(p.index);
    std::error_code ec;
    if (fs::exists(from / p.id))
      fs::copy(from / p.id, runs / p.id, fs::copy_options::recursive | fs::copy_options::create_hard_links, ec);
    if (ec) fs::copy(from / p.id, runs / p.id, fs::copy_options::recursive);
    if (fs::exists(from / (p.id + ".log"))) fs::copy_file(from / (p.id + ".log"), runs / (p.id + ".log"));
    outcomes.push_back(o);
  }
  assembleSweep(s, all, reference, outcomes, runs.string(), out.staging().string());
  out.publish();
  std::cout << "sweep-merge: " << all.size() << " runs from " << count << " shards; wrote "
            << out.destination().string() << '\n';
  return 0;
}

} // namespace incise::scenarios
