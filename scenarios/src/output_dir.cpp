#include "output_dir.h"

#include <unistd.h>

#include "incise/base/error.h"

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

/// True when @p dir is a folder that incise may replace: empty, or holding a run's report.
bool replaceable(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec))
    return false;
  return fs::is_empty(dir, ec) || fs::is_regular_file(dir / "report.json", ec);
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
    if (!replaceable(out_))
      throw InputError(out_.string() + ": --force replaces only a folder that holds an earlier "
                       "run (report.json) or nothing; this one holds other files, so it is left "
                       "alone. Choose another --out directory");
  }
  // The highest folder this run creates, removed again if the run fails.
  for (fs::path p = out_.parent_path(); !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    createdTop_ = p;
    if (p == p.parent_path())
      break;
  }
  fs::create_directories(out_.parent_path(), ec);
  stage_ = out_;
  stage_ += ".partial-" + std::to_string(::getpid());
  fs::remove_all(stage_, ec);
  if (!fs::create_directories(stage_, ec) || ec)
    throw InputError(out_.string() + ": cannot create the output directory (" + ec.message() +
                     "); check that its parent is writable");
}

OutputDir::~OutputDir() {
  if (published_)
    return;
  std::error_code e;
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

void OutputDir::publish() {
  std::error_code ec;
  if (fs::exists(out_, ec)) {
    if (!replaceable(out_)) {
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
