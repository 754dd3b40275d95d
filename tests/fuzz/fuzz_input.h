// What every fuzz target shares: the fuzz input as a file on disk (the readers take paths)
// and the rule that incise::InputError is the expected answer to a bad file.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>
#include <typeinfo>

#include <cxxabi.h>

#include <unistd.h>

#include "incise/base/error.h"
#include "incise/volumes/volume.h"

namespace incise::fuzz {

/// A directory of this process's own, made once and reused for every input: parallel
/// fuzzing jobs (-jobs, -fork) must not overwrite each other's files.
inline const std::filesystem::path& workDir() {
  static const std::filesystem::path dir = [] {
    const char* base = std::getenv("TMPDIR");
    std::filesystem::path d = std::filesystem::path(base && *base ? base : "/tmp") /
                              ("incise-fuzz-" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

/// Writes @p size bytes at @p data to @p path, replacing what was there.
inline void writeBytes(const std::filesystem::path& path, const std::uint8_t* data,
                       std::size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}

/// Writes the input to "input<extension>" in workDir() and returns that path.
inline std::string writeInput(const std::uint8_t* data, std::size_t size,
                              const std::string& extension) {
  const std::filesystem::path p = workDir() / ("input" + extension);
  writeBytes(p, data, size);
  return p.string();
}

/// Voxel limit for the readers under fuzzing: a header may ask for any size, and the readers
/// must refuse what is over the limit before allocating; 16 M voxels (64 MB of floats) keeps
/// every legitimate allocation far below -malloc_limit_mb.
inline volumes::ReadOptions fuzzReadOptions() {
  volumes::ReadOptions o;
  o.maxVoxels = std::int64_t(1) << 24;
  return o;
}

/// Runs @p body; InputError is the expected outcome for bad input and is swallowed. Any
/// other exception is a finding: it is reported and the process aborts so that libFuzzer
/// saves the input.
template <class Body> int expectOnlyInputError(Body&& body) {
  try {
    body();
  } catch (const InputError&) {
  } catch (const std::exception& e) {
    int status = 0;
    char* type = abi::__cxa_demangle(typeid(e).name(), nullptr, nullptr, &status);
    std::fprintf(stderr, "finding: exception other than InputError escaped: %s: %s\n",
                 status == 0 ? type : typeid(e).name(), e.what());
    std::free(type);
    std::abort();
  } catch (...) {
    std::fprintf(stderr, "finding: non-standard exception escaped\n");
    std::abort();
  }
  return 0;
}

} // namespace incise::fuzz
