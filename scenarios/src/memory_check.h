// The memory a run will need, estimated before meshing from the number of cells, against the
// memory this process may use.
#pragma once

#include <cstddef>
#include <string>

namespace incise::scenarios {

/// Bytes per tissue cell of a whole run (map, solver, cutter, scoring), measured as the peak
/// resident memory of the default scenario at 2, 1.5 and 1 mm cells, rounded up.
constexpr double kBytesPerCell = 6.0 * 1024.0;

/// Memory this process may still use, bytes: the smaller of MemAvailable and the cgroup's
/// limit less its usage; 0 when neither can be read.
std::size_t availableMemoryBytes();

/// Throws InputError when @p cells cells at @p cellSizeMm will not fit in @p availableBytes:
/// the message gives the estimate, the limit and a cell size that would fit.
void checkRunFits(std::size_t cells, double cellSizeMm, std::size_t availableBytes, const std::string& where);

} // namespace incise::scenarios
