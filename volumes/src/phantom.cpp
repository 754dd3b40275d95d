// Procedural phantoms: "phantom:NAME?key=value&key=value".
#include <cmath>
#include <cstdint>
#include <map>
#include <sstream>

#include "incise/base/error.h"
#include "incise/volumes/phantom.h"
#include "raw_volume.h"

namespace incise::volumes {

namespace {

using Params = std::map<std::string, double>;

/// Parses the query into @p params, whose entries are the known keys with their defaults.
void parseQuery(const std::string& spec, const std::string& query, Params& params) {
  std::istringstream ss(query);
  std::string item;
  while (std::getline(ss, item, '&')) {
    if (item.empty()) continue;
    const std::size_t eq = item.find('=');
    const std::string key = item.substr(0, eq);
    auto it = params.find(key);
    if (it == params.end() || eq == std::string::npos) {
      std::string known;
      for (auto& [k, v] : params) known += (known.empty() ? "" : ", ") + k;
      throw InputError(spec + ": " + (eq == std::string::npos ? "'" + item + "' is not key=value"
                                                              : "unknown key '" + key + "'") +
                       "; known keys: " + known);
    }
    const std::string value = item.substr(eq + 1);
    char* end = nullptr;
    const double v = std::strtod(value.c_str(), &end);
    if (value.empty() || *end != '\0' || !std::isfinite(v))
      throw InputError(spec + ": " + key + "=" + value + " is not a number");
    it->second = v;
  }
}

void requirePositive(const std::string& spec, const Params& p, const char* key) {
  if (!(p.at(key) > 0))
    throw InputError(spec + ": " + std::string(key) + " must be positive (got " +
                     std::to_string(p.at(key)) + ")");
}

/// 0.5 erfc: a step blurred by a gaussian of width sigma; 1 for d << 0, 0 for d >> 0.
double softInside(double d, double sigma) { return 0.5 * std::erfc(d / (std::sqrt(2.0) * sigma)); }

/// Deterministic standard normal noise from a voxel index (independent of visiting order).
double gaussianNoise(std::uint64_t seed, int i, int j, int k) {
  auto mix = [](std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ull;
    x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
    x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
    return x ^ (x >> 31);
  };
  const std::uint64_t h = mix(seed ^ mix(std::uint64_t(std::uint32_t(i)) |
                                         (std::uint64_t(std::uint32_t(j)) << 32)) ^
                              mix(std::uint64_t(std::uint32_t(k)) + 0x1234567ull));
  const double u1 = (double((h >> 11) & ((1ull << 26) - 1)) + 0.5) / double(1ull << 26);
  const double u2 = (double(h >> 37) + 0.5) / double(1ull << 27);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

/// A lattice of spacing h covering [lo, hi] (world mm), voxel centres on multiples of h.
struct Lattice {
  std::array<int, 3> dims;
  std::array<double, 3> origin;
  double h;
};

Lattice lattice(const std::string& spec, const std::array<double, 3>& lo,
                const std::array<double, 3>& hi, double h, const ReadOptions& options) {
  Lattice l;
  l.h = h;
  std::array<std::int64_t, 3> n{};
  for (int a = 0; a < 3; ++a) {
    const double first = std::floor(lo[a] / h), last = std::ceil(hi[a] / h);
    if (last - first > 1e8)
      throw InputError(spec + ": spacing " + std::to_string(h) + " mm is far too small");
    n[a] = std::int64_t(last - first) + 1;
    l.origin[a] = first * h;
  }
  detail::checkDims(spec, n, options);
  l.dims = {int(n[0]), int(n[1]), int(n[2])};
  return l;
}

template <class F>
Volume build(const std::string& spec, const Lattice& l, const std::string& units,
             const std::string& modality, F&& value) {
  VolumeInfo info;
  info.source = spec;
  info.format = "phantom";
  info.dims = l.dims;
  info.dataType = "float32";
  info.units = units;
  info.modality = modality;
  const std::array<double, 16> m{l.h, 0, 0, l.origin[0], 0, l.h, 0, l.origin[1],
                                 0,   0, l.h, l.origin[2], 0, 0, 0, 1};
  return detail::buildVolumeFromFunction(std::move(info), m, [&](int i, int j, int k) {
    return value(i, j, k, l.origin[0] + i * l.h, l.origin[1] + j * l.h, l.origin[2] + k * l.h);
  });
}

/// 1000 inside, 0 outside, a linear ramp 4 voxels wide centred on the surface (sdf = 0).
double ramp(double sdf, double h) {
  const double v = 500.0 - sdf / (4.0 * h) * 1000.0;
  return std::min(1000.0, std::max(0.0, v));
}

Volume skinPad(const std::string& spec, const std::string& query, const ReadOptions& options) {
  Params p{{"spacing", 0.5}, {"noise", 10.0}, {"seed", 1.0}};
  parseQuery(spec, query, p);
  requirePositive(spec, p, "spacing");
  if (p["noise"] < 0) throw InputError(spec + ": noise must be >= 0 (HU)");
  const double h = p["spacing"], noise = p["noise"];
  const std::uint64_t seed = std::uint64_t(std::llround(p["seed"]));
  // Geometry (mm), documented in phantom.h.
  const double halfX = 40, halfY = 30, depth = 25, skin = 2, fat = 8, vesselR = 2;
  const double vesselZ = -(fat + 2.5); // centre 0.5 mm below the fat/muscle boundary + radius
  const double margin = 5;
  const double sigma = 0.5 * h; // partial-volume blur (mm): half a voxel, so iso surfaces are smooth
  Lattice l = lattice(spec, {-halfX - margin, -halfY - margin, -depth - margin},
                      {halfX + margin, halfY + margin, margin}, h, options);
  const double air = -1000, skinHU = 40, fatHU = -100, muscleHU = 50, contrast = 300;
  return build(spec, l, "HU", "CT", [&](int i, int j, int k, double x, double y, double z) {
    const double d = -z; // depth below the skin surface
    double v = muscleHU + (fatHU - muscleHU) * softInside(d - fat, sigma) +
               (skinHU - fatHU) * softInside(d - skin, sigma);
    const double rv = std::sqrt(y * y + (z - vesselZ) * (z - vesselZ));
    v += (contrast - v) * softInside(rv - vesselR, sigma);
    const double inPad = softInside(z, sigma) * softInside(-depth - z, sigma) *
                         softInside(std::fabs(x) - halfX, sigma) *
                         softInside(std::fabs(y) - halfY, sigma);
    v = air + (v - air) * inPad;
    if (noise > 0) v += noise * gaussianNoise(seed, i, j, k);
    return v;
  });
}

Volume sphere(const std::string& spec, const std::string& query, const ReadOptions& options) {
  Params p{{"radius", 20.0}, {"spacing", 1.0}};
  parseQuery(spec, query, p);
  requirePositive(spec, p, "radius");
  requirePositive(spec, p, "spacing");
  const double R = p["radius"], h = p["spacing"], e = R + 4 * h;
  Lattice l = lattice(spec, {-e, -e, -e}, {e, e, e}, h, options);
  return build(spec, l, "raw", "", [&](int, int, int, double x, double y, double z) {
    return ramp(std::sqrt(x * x + y * y + z * z) - R, h);
  });
}

Volume torus(const std::string& spec, const std::string& query, const ReadOptions& options) {
  Params p{{"major", 20.0}, {"minor", 8.0}, {"spacing", 1.0}};
  parseQuery(spec, query, p);
  for (const char* k : {"major", "minor", "spacing"}) requirePositive(spec, p, k);
  const double R = p["major"], r = p["minor"], h = p["spacing"];
  if (r >= R) throw InputError(spec + ": minor must be smaller than major");
  const double e = R + r + 4 * h, ez = r + 4 * h;
  Lattice l = lattice(spec, {-e, -e, -ez}, {e, e, ez}, h, options);
  return build(spec, l, "raw", "", [&](int, int, int, double x, double y, double z) {
    const double q = std::sqrt(x * x + y * y) - R;
    return ramp(std::sqrt(q * q + z * z) - r, h);
  });
}

Volume slab(const std::string& spec, const std::string& query, const ReadOptions& options) {
  Params p{{"x", 40.0}, {"y", 30.0}, {"z", 10.0}, {"spacing", 1.0}, {"gap", 0.0}};
  parseQuery(spec, query, p);
  for (const char* k : {"x", "y", "z", "spacing"}) requirePositive(spec, p, k);
  if (!(p["gap"] >= 0 && p["gap"] < p["z"]))
    throw InputError(spec + ": gap must be in [0, z) (got " + std::to_string(p["gap"]) + ")");
  const double h = p["spacing"], gap = p["gap"];
  const std::array<double, 3> half{p["x"] / 2, p["y"] / 2, p["z"] / 2};
  Lattice l = lattice(spec, {-half[0] - 4 * h, -half[1] - 4 * h, -half[2] - 4 * h},
                      {half[0] + 4 * h, half[1] + 4 * h, half[2] + 4 * h}, h, options);
  return build(spec, l, "raw", "", [&](int, int, int, double x, double y, double z) {
    // Exact signed distance to the box.
    const double q[3] = {std::fabs(x) - half[0], std::fabs(y) - half[1], std::fabs(z) - half[2]};
    double out = 0;
    for (double v : q) out += std::max(v, 0.0) * std::max(v, 0.0);
    const double in = std::min(std::max(q[0], std::max(q[1], q[2])), 0.0);
    // A gap of air across the middle (|z| < gap / 2) splits the slab into two layers.
    const double d = gap > 0 ? std::max(std::sqrt(out) + in, gap / 2 - std::fabs(z)) : std::sqrt(out) + in;
    return ramp(d, h);
  });
}

} // namespace

bool isPhantomSpec(const std::string& spec) { return spec.compare(0, 8, "phantom:") == 0; }

Volume makePhantom(const std::string& spec, const ReadOptions& options) {
  if (!isPhantomSpec(spec))
    throw InputError(spec + ": a phantom spec starts with 'phantom:'");
  const std::string rest = spec.substr(8);
  const std::size_t q = rest.find('?');
  const std::string name = rest.substr(0, q);
  const std::string query = q == std::string::npos ? "" : rest.substr(q + 1);
  if (name == "skin-pad") return skinPad(spec, query, options);
  if (name == "sphere") return sphere(spec, query, options);
  if (name == "torus") return torus(spec, query, options);
  if (name == "slab") return slab(spec, query, options);
  throw InputError(spec + ": unknown phantom '" + name +
                   "'; known phantoms: skin-pad, sphere, torus, slab");
}

} // namespace incise::volumes
