#include "output_dir.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>

#include <cstring>

#include "incise/base/error.h"

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

/// True when @p dir is a folder that incise may replace: empty, or holding one of @p markers.
bool replaceable(const fs::path& dir, const std::vector<std::string>& markers) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return false;
  if (fs::is_empty(dir, ec))
    return true;
  for (const auto& m : markers)
    if (fs::is_regular_file(dir / m, ec)) return true;
  return false;
}

std::string joined(const std::vector<std::string>& markers) {
  std::string s;
  for (const auto& m : markers) s += (s.empty() ? "" : " or ") + m;
  return s;
}

} // namespace

OutputDir::OutputDir(const std::string& outDir, bool force, const std::vector<std::string>& markers)
    : markers_(markers) {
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
    if (!replaceable(out_, markers))
      throw InputError(out_.string() + ": --force replaces only a folder that holds an earlier "
                       "run (" + joined(markers) + ") or nothing; this one holds other files, so it "
                       "is left alone. Choose another --out directory");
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
  if (fs::exists(out_, ec)) {
    if (!replaceable(out_, markers_)) {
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
