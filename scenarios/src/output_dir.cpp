#include "output_dir.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <fstream>
#include <set>

#include <cstring>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

/// The file that lists what incise wrote into an output folder, one name per line.
constexpr const char* kManifest = ".incise-output";

/// Why @p dir may not be replaced, or "" when incise may replace it: it is empty, or every
/// entry in it is one that incise wrote there (listed in its manifest).
std::string notReplaceable(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return "it is not a folder";
  if (fs::is_empty(dir, ec))
    return "";
  std::ifstream in(dir / kManifest);
  if (!in)
    return "it holds files and no list of what incise wrote there (" + std::string(kManifest) + ")";
  std::set<std::string> written;
  for (std::string line; std::getline(in, line);)
    if (!line.empty() && line[0] != '#')
      written.insert(line);
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name != kManifest && !written.count(name))
      return "it holds " + name + ", which incise did not write";
  }
  return ec ? "it cannot be read (" + ec.message() + ")" : "";
}

/// Lists the top-level entries of @p dir in its manifest (written last, so an interrupted
/// run's folder never has one).
void writeManifest(const fs::path& dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec))
    names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  writeFileAtomically(dir / kManifest, [&](std::ostream& o) {
    o << "# Written by incise: what it wrote in this folder. --force replaces the folder only\n"
         "# while it holds these and nothing else.\n";
    for (const std::string& n : names)
      if (n != kManifest)
        o << n << '\n';
  });
}

} // namespace

OutputDir::OutputDir(const std::string& outDir, bool force) {
  if (outDir.empty())
    throw InputError("run: no output directory given; pass --out DIR");
  out_ = fs::absolute(outDir).lexically_normal();
  if (out_.filename().empty()) // "out/" normalises to "out/" with an empty last part
    out_ = out_.parent_path();
  if (out_ == out_.root_path())
    throw InputError(outDir + ": cannot write a run into the root folder; choose another --out");
  std::error_code ec;
  if (fs::exists(out_, ec)) {
    if (!force)
      throw InputError(out_.string() + ": already exists; choose another --out directory or pass "
                       "--force to replace it");
    const std::string why = notReplaceable(out_);
    if (!why.empty())
      throw InputError(out_.string() + ": --force replaces only a folder that incise wrote or an "
                       "empty one, and " + why + ", so it is left alone. Choose another --out "
                       "directory");
  }
  // The highest folder this run creates, removed again if the run fails.
  for (fs::path p = out_.parent_path(); !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    createdTop_ = p;
    if (p == p.parent_path())
      break;
  }
  fs::create_directories(out_.parent_path(), ec);
  lock();
  removeStaleStaging();
  stage_ = out_;
  stage_ += ".partial-" + std::to_string(::getpid());
  fs::remove_all(stage_, ec);
  if (!fs::create_directories(stage_, ec) || ec)
    throw InputError(out_.string() + ": cannot create the output directory (" + ec.message() +
                     "); check that its parent is writable");
}

OutputDir::~OutputDir() {
  std::error_code e;
  if (lockFd_ >= 0) {
    fs::remove(lockPath_, e);
    ::close(lockFd_);
  }
  if (published_)
    return;
  fs::remove_all(stage_, e);
  if (createdTop_.empty())
    return;
  // Only folders this run made and left empty.
  for (auto it = fs::recursive_directory_iterator(createdTop_, e);
       !e && it != fs::recursive_directory_iterator(); ++it)
    if (!it->is_directory())
      return;
  fs::remove_all(createdTop_, e);
}

void OutputDir::lock() {
  lockPath_ = out_;
  lockPath_ += ".lock";
  lockFd_ = ::open(lockPath_.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lockFd_ < 0)
    throw InputError(out_.string() + ": cannot create the lock file " + lockPath_.string() + " (" +
                     std::strerror(errno) + "); check that the folder is writable");
  if (::flock(lockFd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(lockFd_);
    lockFd_ = -1; // the file belongs to the run that holds it
    throw InputError(out_.string() + ": another incise run is writing there now (it holds " +
                     lockPath_.string() + "); wait for it or choose another --out directory");
  }
}

void OutputDir::removeStaleStaging() const {
  // Only folders named <out>.partial-<pid>, whose process is gone: what a killed run left.
  const std::string prefix = out_.filename().string() + ".partial-";
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(out_.parent_path(), ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0)
      continue;
    const std::string digits = name.substr(prefix.size());
    if (digits.size() > 9 || digits.find_first_not_of("0123456789") != std::string::npos)
      continue;
    const pid_t pid = pid_t(std::stol(digits));
    if (pid > 0 && (::kill(pid, 0) == 0 || errno != ESRCH))
      continue; // still running (or not ours to judge)
    std::error_code e;
    if (entry.is_directory(e))
      fs::remove_all(entry.path(), e);
  }
}

void OutputDir::publish() {
  std::error_code ec;
  writeManifest(stage_);
  if (fs::exists(out_, ec)) {
    if (!notReplaceable(out_).empty()) {
      published_ = true; // keep the staging folder: it holds the finished run
      throw InputError(out_.string() + ": appeared during the run and holds other files; the "
                       "finished run is left in " + stage_.string());
    }
    fs::remove_all(out_, ec);
  }
  fs::rename(stage_, out_, ec);
  if (ec)
    throw InputError(out_.string() + ": cannot move the finished run into place: " + ec.message());
  published_ = true;
}

} // namespace incise::scenarios
