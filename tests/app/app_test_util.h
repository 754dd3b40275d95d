// Helpers for the end-to-end tests of the incise command line: running the binary, fresh
// temporary directories, small scenario files and reading what a run wrote.
#pragma once

#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace incise::apptest {

namespace fs = std::filesystem;

/// What one run of the binary gave.
struct CommandResult {
  int exitCode = -1; ///< the process's exit status (-1: killed by a signal)
  std::string out;   ///< stdout
  std::string err;   ///< stderr
};

/// @p text quoted for /bin/sh (single quotes, embedded ones escaped).
inline std::string shellQuote(const std::string& text) {
  std::string q = "'";
  for (char c : text)
    q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

inline std::string readText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

inline void writeText(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
}

inline nlohmann::json readJson(const fs::path& path) { return nlohmann::json::parse(readText(path)); }

/// A fresh, empty directory for the running test: INCISE_TEST_TMP/app/<suite>.<test>. Tests
/// run in parallel under ctest, so each gets its own.
inline fs::path testDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = std::string(info->test_suite_name()) + "." + info->name();
  for (char& c : name)
    if (c == '/')
      c = '_';
  const fs::path dir = fs::path(INCISE_TEST_TMP) / "app" / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

/// Runs the incise binary with @p args (already quoted where needed) and collects its exit
/// code and both output streams (through files beside the test's directory).
/// Runs incise with @p args; with @p inScratch, from inside the folder @p scratch.
inline CommandResult runIncise(const std::string& args, const fs::path& scratch, bool inScratch = false) {
  const fs::path outFile = scratch.string() + ".stdout", errFile = scratch.string() + ".stderr";
  // CI=1: no progress line on stderr, so stderr holds only messages.
  const std::string cd = inScratch ? "cd " + shellQuote(scratch.string()) + " && " : "";
  const std::string cmd = cd + "CI=1 " + shellQuote(INCISE_BIN) + " " + args + " >" +
                          shellQuote(outFile.string()) + " 2>" + shellQuote(errFile.string());
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = readText(outFile);
  r.err = readText(errFile);
  std::error_code ec;
  fs::remove(outFile, ec);
  fs::remove(errFile, ec);
  return r;
}

/// Names under @p dir (recursively) that look like unfinished output: "*.tmp-*" files of
/// writeFileAtomically and "*.partial-*" staging directories of the runner.
inline std::vector<std::string> leftovers(const fs::path& dir) {
  std::vector<std::string> found;
  if (!fs::exists(dir))
    return found;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n.find(".tmp-") != std::string::npos || n.find(".partial-") != std::string::npos)
      found.push_back(e.path().string());
  }
  return found;
}

/// A straight scalpel cut on phantom:slab, written as a scenario file. The blade is held
/// upright (edge straight down) with its plane normal along +y at y = planeY, plunges at x0
/// from `above` mm over the top to `cutDepth` below it, travels to x1 and is withdrawn.
struct SlabCut {
  std::string phantom = "phantom:slab?x=30&y=20&z=10&spacing=2"; ///< the volume
  double top = 5;              ///< mm, z of the slab's top face (half its z size)
  std::string crop = "none";   ///< volume.crop as YAML
  double spacing = 2;          ///< mm, simulation.spacing_mm
  double planeY = 0.3;         ///< mm, the blade plane y = planeY
  double x0 = -8, x1 = 8;      ///< mm, start and end of the cut along x
  double cutDepth = 3;         ///< mm below the top the tip travels
  double plannedDepth = 3;     ///< mm, target.depth_mm
  double above = 3;            ///< mm over the top where the tip starts and ends
  std::vector<double> times{0, 0.2, 0.8, 1.0}; ///< s: start, plunged, at x1, withdrawn
  double dt = 0.1;             ///< s
  int steps = 10;              ///< simulation steps
  bool physics = false;        ///< add a simulation.physics section (bottom pinned)
  /// Substep length with physics, s: one goal pass per substep holds the slab only while
  /// gravity's pull per substep (g h^2) is small against the cell size; longer substeps sag
  /// it beyond its size, which the run reports as implausible (exit 3).
  double substepS = 1.0 / 480.0;
  bool target = true;          ///< add the planned incision along the cut
  std::string mode = "split";  ///< cut.mode
  double bladeLength = 20;     ///< mm
  std::string moreInstruments; ///< YAML list items appended after the scalpel

  std::string yaml() const {
    std::ostringstream y;
    y.precision(17);
    const double tipZ = top - cutDepth, startZ = top + above;
    y << "name: slab-cut\n"
      << "volume:\n  source: \"" << phantom << "\"\n  crop: " << crop << "\n"
      << "tissues:\n  - {name: tissue, iso: 500}\n"
      << "simulation:\n  spacing_mm: " << spacing << "\n  dt: " << dt << "\n  steps: " << steps
      << "\n  gravity: [0, 0, -9810]\n";
    if (physics)
      y << "  substeps: " << std::max(1, int(std::ceil(dt / substepS - 1e-9))) << "\n  iterations: 1\n"
        << "  physics:\n    cluster_radius_mm: " << 2 * spacing
        << "\n    pins:\n      - {plane: {point: [0, 0, " << -top + spacing
        << "], normal: [0, 0, 1]}, side: negative}\n";
    y << "instruments:\n  - name: scalpel\n    blade: {length_mm: " << bladeLength << "}\n"
      << "    trajectory:\n      interpolation: linear\n      keyframes:\n"
      << "        - {t: " << times[0] << ", tip: [" << x0 << ", " << planeY << ", " << startZ
      << "], direction: [0, 0, -1], normal: [0, 1, 0]}\n"
      << "        - {t: " << times[1] << ", tip: [" << x0 << ", " << planeY << ", " << tipZ << "]}\n"
      << "        - {t: " << times[2] << ", tip: [" << x1 << ", " << planeY << ", " << tipZ << "]}\n"
      << "        - {t: " << times[3] << ", tip: [" << x1 << ", " << planeY << ", " << startZ << "]}\n"
      << moreInstruments;
    if (target)
      y << "target:\n  path: [[" << x0 << ", " << planeY << ", " << top << "], [" << x1 << ", "
        << planeY << ", " << top << "]]\n  depth_mm: " << plannedDepth << "\n  tolerance_mm: 1\n";
    y << "cut:\n  mode: " << mode << "\n"
      << "report:\n  html: false\n";
    return y.str();
  }

  /// Writes the scenario to @p path and returns the path.
  fs::path write(const fs::path& path) const {
    writeText(path, yaml());
    return path;
  }
};

/// @p report without what may differ between two runs of the same scenario: timing, and any
/// string that names the output directory.
inline nlohmann::json withoutTimingAndPaths(nlohmann::json report, const std::string& outDir) {
  report.erase("timing");
  std::vector<nlohmann::json*> stack{&report};
  while (!stack.empty()) {
    nlohmann::json* j = stack.back();
    stack.pop_back();
    if (j->is_object()) {
      for (auto it = j->begin(); it != j->end();) {
        if (it->is_string() && it->get<std::string>().find(outDir) != std::string::npos)
          it = j->erase(it);
        else {
          stack.push_back(&*it);
          ++it;
        }
      }
    } else if (j->is_array()) {
      for (auto& e : *j)
        stack.push_back(&e);
    }
  }
  return report;
}

} // namespace incise::apptest
