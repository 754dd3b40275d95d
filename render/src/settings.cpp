// Validation of render settings and image comparison: plain functions that need no GL, so
// they run (and are tested) on machines without EGL.
#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "incise/base/error.h"
#include "incise/render/renderer.h"

namespace incise::render {

void validateSettings(const RenderSettings& s) {
  constexpr int kMaxSize = 16384;
  auto checkSize = [](const char* key, int v) {
    if (v < 1 || v > kMaxSize)
      throw InputError(std::string("render.") + key + " = " + std::to_string(v) +
                       " pixels is outside 1.." + std::to_string(kMaxSize) +
                       "; choose a size such as 1280x720");
  };
  checkSize("width", s.width);
  checkSize("height", s.height);
  if (s.samples < 0 || s.samples > 64)
    throw InputError("render.samples = " + std::to_string(s.samples) +
                     " is outside 0..64; use 0 (no multisampling) or 4");
  if (!(s.creaseAngleDeg >= 0 && s.creaseAngleDeg <= 180))
    throw InputError("render.creaseAngleDeg = " + std::to_string(s.creaseAngleDeg) +
                     " is outside 0..180 degrees; 40 keeps cube edges sharp and spheres smooth");
  for (float c : s.background)
    if (!(c >= 0 && c <= 1))
      throw InputError("render.background components must lie in 0..1 (RGB)");
  const auto& l = s.lightDir;
  if (!(std::isfinite(l[0]) && std::isfinite(l[1]) && std::isfinite(l[2])) ||
      l[0] * l[0] + l[1] * l[1] + l[2] * l[2] <= 0)
    throw InputError("render.lightDir must be a finite non-zero vector (towards the light)");
  if (s.heatMap && !(s.heatMax > s.heatMin))
    throw InputError("render.heatMin = " + std::to_string(s.heatMin) + ", heatMax = " +
                     std::to_string(s.heatMax) + "; the heat map needs heatMin < heatMax");
}

ImageDiff compareImages(const Image& a, const Image& b, int tolerance) {
  ImageDiff d;
  const std::size_t count = std::size_t(std::max(a.width, 0)) * std::size_t(std::max(a.height, 0));
  d.sameSize = a.width == b.width && a.height == b.height && a.rgb.size() == 3 * count &&
               b.rgb.size() == 3 * count && count > 0;
  if (!d.sameSize)
    return d;
  for (std::size_t i = 0; i < count; ++i) {
    int worst = 0;
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, std::abs(int(a.rgb[3 * i + k]) - int(b.rgb[3 * i + k])));
    d.maxDifference = std::max(d.maxDifference, worst);
    d.differing += worst > tolerance;
  }
  d.fraction = double(d.differing) / double(count);
  return d;
}

} // namespace incise::render
