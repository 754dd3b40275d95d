#include "memory_check.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "incise/base/error.h"

namespace incise::scenarios {
namespace {

/// The first number in @p path (a cgroup file), or -1 ("max" or unreadable).
long long readNumber(const char* path) {
  std::ifstream in(path);
  std::string s;
  if (!(in >> s) || s == "max") return -1;
  try {
    return std::stoll(s);
  } catch (const std::exception&) {
    return -1;
  }
}

std::string gib(double bytes) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f GiB", bytes / (1024.0 * 1024.0 * 1024.0));
  return buf;
}

} // namespace

std::size_t availableMemoryBytes() {
  long long avail = -1;
  std::ifstream info("/proc/meminfo");
  std::string key;
  long long kb = 0;
  std::string unit;
  while (info >> key >> kb >> unit)
    if (key == "MemAvailable:") {
      avail = kb * 1024;
      break;
    }
  const long long limit = readNumber("/sys/fs/cgroup/memory.max"), used = readNumber("/sys/fs/cgroup/memory.current");
  if (limit > 0 && used >= 0 && (avail < 0 || limit - used < avail)) avail = limit - used;
  return avail > 0 ? static_cast<std::size_t>(avail) : 0;
}

void checkRunFits(std::size_t cells, double cellSizeMm, std::size_t availableBytes, const std::string& where) {
  const double need = static_cast<double>(cells) * kBytesPerCell;
  if (availableBytes == 0 || need <= static_cast<double>(availableBytes)) return;
  // Cells scale with the inverse cube of the cell size; leave a tenth spare.
  const double fit = cellSizeMm * std::cbrt(need / (0.9 * static_cast<double>(availableBytes)));
  char size[32];
  std::snprintf(size, sizeof size, "%.2f", std::ceil(fit * 20.0) / 20.0);
  std::ostringstream m;
  m << where << ": " << cells << " cells at " << cellSizeMm << " mm need about " << gib(need) << " ("
    << kBytesPerCell / 1024.0 << " KiB a cell), but only " << gib(static_cast<double>(availableBytes))
    << " of memory is available; use simulation.spacing_mm: " << size
    << " or more, crop the volume to the scene, or pass --ignore-memory-estimate";
  throw InputError(m.str());
}

} // namespace incise::scenarios
