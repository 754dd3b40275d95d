// runIsolated: a child's result, its InputError and its crash as the parent sees them.
#include <csignal>
#include <cstdlib>

#include <gtest/gtest.h>

#include "incise/base/error.h"
#include "isolate.h"
#include "volume_test_files.h"

using namespace incise::volumes::detail;

TEST(Isolate, ResultComesBackWhole) {
  const std::string big(3 << 20, 'x'); // larger than a pipe's buffer
  EXPECT_EQ(runIsolated("f", "test", [&] { return big; }), big);
  ByteWriter w;
  w.str("abc");
  w.pod(3.5);
  const std::string bytes = runIsolated("f", "test", [&] { return w.out; });
  ByteReader r{bytes};
  EXPECT_EQ(r.str(), "abc");
  EXPECT_EQ(r.pod<double>(), 3.5);
  EXPECT_THROW(r.pod<double>(), std::runtime_error);
}

TEST(Isolate, InputErrorInTheChildIsRethrown) {
  const std::string m = incise::volumes::testing::inputErrorOf([] {
    runIsolated("f", "test", []() -> std::string { throw incise::InputError("f: bad field"); });
  });
  EXPECT_EQ(m, "f: bad field");
  EXPECT_THROW(runIsolated("f", "test", []() -> std::string { throw std::logic_error("bug"); }),
               std::runtime_error);
}

TEST(Isolate, AbortInTheChildIsAnInputErrorNamingTheFile) {
  const std::string m = incise::volumes::testing::inputErrorOf([] {
    runIsolated("scan.dcm", "GDCM", []() -> std::string {
      std::fputs("gdcmFile.cxx:12: ReadCompat: Assertion `is.good()' failed.\n", stderr);
      std::abort();
    });
  });
  EXPECT_NE(m.find("scan.dcm"), std::string::npos) << m;
  EXPECT_NE(m.find("GDCM"), std::string::npos) << m;
  EXPECT_NE(m.find("signal " + std::to_string(SIGABRT)), std::string::npos) << m;
  EXPECT_NE(m.find("Assertion `is.good()' failed"), std::string::npos) << m;
}
