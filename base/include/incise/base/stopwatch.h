// Wall-clock timing of pipeline stages, for the timings in reports and logs.
#pragma once

#include <chrono>

namespace incise {

/// Milliseconds of steady (monotonic) time since @p t0.
/// @param[in] t0 a time taken with std::chrono::steady_clock::now()
inline double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace incise
