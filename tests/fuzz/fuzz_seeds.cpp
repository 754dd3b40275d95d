// Writes the fuzz seeds that need the project's own writer: small VDB files from phantoms.
// Usage: fuzz_seeds OUT_DIR   (writes OUT_DIR/vdb/*.vdb)
#include <cstdio>
#include <filesystem>
#include <string>

#include "incise/base/error.h"
#include "incise/volumes/phantom.h"
#include "incise/volumes/volume.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_seeds OUT_DIR\n");
    return 2;
  }
  const std::filesystem::path dir = std::filesystem::path(argv[1]) / "vdb";
  std::filesystem::create_directories(dir);
  // Small phantoms keep the seeds at a few kilobytes, so that mutations stay fast.
  const char* specs[][2] = {{"sphere", "phantom:sphere?radius=3&spacing=1"},
                            {"torus", "phantom:torus?major=4&minor=2&spacing=1"},
                            {"slab", "phantom:slab?x=4&y=3&z=2&spacing=0.5"}};
  try {
    for (const auto& [name, spec] : specs)
      incise::volumes::writeVdb(incise::volumes::readVolume(spec),
                                (dir / (std::string(name) + ".vdb")).string());
  } catch (const incise::InputError& e) {
    std::fprintf(stderr, "fuzz_seeds: %s\n", e.what());
    return 1;
  }
  return 0;
}
