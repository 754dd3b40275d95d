// msSince: milliseconds of steady time.
#include "incise/base/stopwatch.h"

#include <thread>

#include <gtest/gtest.h>

namespace incise {
namespace {

TEST(MsSince, CountsMillisecondsOfSteadyTime) {
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_GE(msSince(t0), 0.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const double ms = msSince(t0);
  EXPECT_GE(ms, 20.0);
  EXPECT_LT(ms, 20000.0);
}

TEST(MsSince, IsNegativeForATimeToCome) {
  EXPECT_LT(msSince(std::chrono::steady_clock::now() + std::chrono::seconds(1)), 0.0);
}

} // namespace
} // namespace incise
