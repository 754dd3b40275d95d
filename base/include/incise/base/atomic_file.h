// Writes an output file under a temporary name and renames it into place, so a reader never
// sees a half-written file and a failed run leaves no partial output behind.
#pragma once

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <system_error>
#include <unistd.h>

#include "incise/base/error.h"

namespace incise {

/// Calls @p write with a stream on "<path>.tmp-<pid>", then renames it to @p path.
/// On any exception the temporary file is removed and the exception rethrown.
/// @param[in] path   final file name
/// @param[in] write  fills the stream; may throw
/// @param[in] binary open the stream in binary mode
inline void writeFileAtomically(const std::filesystem::path& path,
                                const std::function<void(std::ostream&)>& write,
                                bool binary = false) {
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(::getpid());
  try {
    {
      std::ofstream out(tmp, binary ? std::ios::binary | std::ios::trunc : std::ios::trunc);
      if (!out)
        throw InputError(path.string() + ": cannot open for writing; check that the directory "
                                         "exists and is writable");
      write(out);
      out.flush();
      if (!out)
        throw InputError(path.string() + ": write failed (disk full?)");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec)
      throw InputError(path.string() + ": cannot rename temporary file into place: " +
                       ec.message());
  } catch (...) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw;
  }
}

} // namespace incise
