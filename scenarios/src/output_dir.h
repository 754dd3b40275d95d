// The output directory of a run as one transaction: the run writes into a staging folder
// beside the destination, and publish() renames it into place. Until then the destination is
// untouched; if the run fails, the destructor removes the staging folder and any parent
// folders that this run created and left empty. A lock file beside the destination
// (<out>.lock, advisory flock) keeps a second run from writing to the same place, and
// staging folders left by runs that died (<out>.partial-<pid> of a process that no longer
// exists) are removed when the next run takes the lock.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace incise::scenarios {

class OutputDir {
public:
  /// Checks the destination and creates the staging folder.
  /// @param[in] outDir  the destination as given (relative paths and a trailing slash work)
  /// @param[in] force   replace an existing destination, but only an empty one or one that
  ///                    incise wrote and nothing else has added to (publish() lists what it
  ///                    holds in .incise-output): never any other folder
  /// @throws InputError naming the folder and the fix
  OutputDir(const std::string& outDir, bool force);
  ~OutputDir();
  OutputDir(const OutputDir&) = delete;
  OutputDir& operator=(const OutputDir&) = delete;

  /// The staging folder; everything the run writes goes under it.
  const std::filesystem::path& staging() const { return stage_; }
  /// The destination.
  const std::filesystem::path& destination() const { return out_; }
  /// Lists the staging folder's entries in its .incise-output and moves it into place
  /// (replacing an earlier run's folder with --force).
  /// @throws InputError when the rename fails
  void publish();

private:
  void lock();
  void removeStaleStaging() const;

  std::filesystem::path out_, stage_, createdTop_, lockPath_;
  int lockFd_ = -1;
  bool published_ = false;
};

} // namespace incise::scenarios
