// Statistics and suggested iso values for `incise inspect`.
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <sstream>

#include <nlohmann/json.hpp>

#include "incise/volumes/field.h"
#include "incise/volumes/inspect.h"
#include "raw_volume.h"

namespace incise::volumes {

namespace {

/// The volume's values as a sorted multiset: the active values plus `backgroundCount`
/// copies of the background, addressed by rank without materialising them.
struct SortedValues {
  std::vector<float> active; // sorted
  std::int64_t backgroundCount = 0;
  float background = 0;
  std::size_t split = 0; // number of active values below the background

  std::int64_t size() const { return std::int64_t(active.size()) + backgroundCount; }
  float at(std::int64_t rank) const {
    if (rank < std::int64_t(split)) return active[std::size_t(rank)];
    if (rank < std::int64_t(split) + backgroundCount) return background;
    return active[std::size_t(rank - backgroundCount)];
  }
  /// Values in [lo, hi].
  std::int64_t countIn(double lo, double hi) const {
    auto a = std::lower_bound(active.begin(), active.end(), lo);
    auto b = std::upper_bound(active.begin(), active.end(), hi);
    std::int64_t n = b - a;
    if (background >= lo && background <= hi) n += backgroundCount;
    return n;
  }
};

SortedValues sortedValues(const Volume& volume) {
  SortedValues s;
  s.background = gridOf(volume)->background();
  for (auto it = gridOf(volume)->cbeginValueOn(); it; ++it) {
    const std::size_t n = it.isVoxelValue() ? 1 : std::size_t(it.getVoxelCount());
    s.active.insert(s.active.end(), n, *it);
  }
  std::sort(s.active.begin(), s.active.end());
  const auto& d = volume.info.dims;
  const std::int64_t total = std::int64_t(d[0]) * d[1] * d[2];
  s.backgroundCount = std::max<std::int64_t>(0, total - std::int64_t(s.active.size()));
  s.split = std::size_t(std::lower_bound(s.active.begin(), s.active.end(), s.background) -
                        s.active.begin());
  return s;
}

/// Otsu's threshold over a 256-bin histogram of all voxels.
float otsu(const SortedValues& s, float lo, float hi) {
  if (!(hi > lo)) return lo;
  constexpr int kBins = 256;
  std::vector<double> hist(kBins, 0.0);
  const double w = (double(hi) - lo) / kBins;
  auto bin = [&](float v) { return std::min(kBins - 1, std::max(0, int((v - lo) / w))); };
  for (float v : s.active) hist[bin(v)] += 1;
  hist[bin(s.background)] += double(s.backgroundCount);
  double total = 0, sumAll = 0;
  for (int b = 0; b < kBins; ++b) {
    total += hist[b];
    sumAll += b * hist[b];
  }
  double w0 = 0, sum0 = 0, best = -1;
  int bestBin = 0;
  for (int b = 0; b < kBins - 1; ++b) {
    w0 += hist[b];
    sum0 += b * hist[b];
    const double w1 = total - w0;
    if (w0 == 0 || w1 == 0) continue;
    const double m0 = sum0 / w0, m1 = (sumAll - sum0) / w1;
    const double between = w0 * w1 * (m0 - m1) * (m0 - m1);
    if (between > best) {
      best = between;
      bestBin = b;
    }
  }
  return float(lo + (bestBin + 1) * w);
}

} // namespace

VolumeStats computeStats(const Volume& volume) {
  VolumeStats st;
  const SortedValues s = sortedValues(volume);
  const std::int64_t n = s.size();
  if (n == 0) return st;
  st.minValue = s.at(0);
  st.maxValue = s.at(n - 1);
  double sum = double(s.background) * double(s.backgroundCount);
  for (float v : s.active) sum += v;
  st.mean = sum / double(n);
  for (double q : {1.0, 5.0, 25.0, 50.0, 75.0, 95.0, 99.0}) {
    // Linear interpolation between the closest ranks (numpy's default).
    const double pos = q / 100.0 * double(n - 1);
    const std::int64_t r0 = std::int64_t(std::floor(pos));
    const std::int64_t r1 = std::min(n - 1, r0 + 1);
    const double f = pos - double(r0);
    st.percentiles.emplace_back(q, float(s.at(r0) * (1 - f) + s.at(r1) * f));
  }
  const double air = double(s.countIn(-1100, -900)) / double(n);
  st.looksLikeHU = volume.info.units == "HU" ||
                   detail::looksLikeHounsfield(volume.info.modality, st.minValue, st.maxValue, air);
  if (st.looksLikeHU) {
    st.suggestedIso = {{"skin", -500.0f}, {"bone", 300.0f}};
  } else {
    st.suggestedIso = {{"skin", otsu(s, st.minValue, st.maxValue)}};
  }
  return st;
}

nlohmann::json inspectJson(const Volume& volume, const VolumeStats& stats) {
  const VolumeInfo& i = volume.info;
  nlohmann::json j;
  j["source"] = detail::validUtf8(i.source);
  j["format"] = detail::validUtf8(i.format);
  j["dims"] = i.dims;
  j["spacing_mm"] = i.spacing;
  j["direction"] = i.direction;
  j["origin_mm"] = i.origin;
  j["index_to_world"] = i.indexToWorld;
  j["left_handed"] = i.leftHanded;
  j["world_frame"] = "RAS (NIfTI scanner frame; DICOM, MetaImage and NRRD LPS converted)";
  j["data_type"] = detail::validUtf8(i.dataType);
  j["units"] = detail::validUtf8(i.units);
  j["modality"] = detail::validUtf8(i.modality);
  j["background"] = i.background;
  j["non_finite_voxels"] = i.nonFiniteVoxels;
  j["warnings"] = nlohmann::json::array();
  for (const std::string& w : i.warnings) j["warnings"].push_back(detail::validUtf8(w));
  j["active_voxels"] = gridOf(volume) ? gridOf(volume)->activeVoxelCount() : 0;
  const WorldBox b = worldBounds(volume);
  j["world_bounds_mm"] = {{"min", b.min}, {"max", b.max}};
  nlohmann::json s;
  s["min"] = stats.minValue;
  s["max"] = stats.maxValue;
  s["mean"] = stats.mean;
  nlohmann::json p = nlohmann::json::object();
  for (auto& [q, v] : stats.percentiles) {
    std::ostringstream k;
    k << q;
    p[k.str()] = v;
  }
  s["percentiles"] = p;
  s["looks_like_hu"] = stats.looksLikeHU;
  nlohmann::json iso = nlohmann::json::object();
  for (auto& [name, v] : stats.suggestedIso) iso[name] = v;
  s["suggested_iso"] = iso;
  j["stats"] = s;
  return j;
}

std::string inspectText(const Volume& volume, const VolumeStats& stats) {
  const VolumeInfo& i = volume.info;
  std::ostringstream o;
  o << std::setprecision(6);
  auto vec = [&](const auto& a) {
    std::ostringstream s;
    s << std::setprecision(6);
    for (std::size_t k = 0; k < a.size(); ++k) s << (k ? " " : "") << a[k];
    return s.str();
  };
  o << "source:            " << i.source << "\n"
    << "format:            " << i.format << "\n"
    << "dims:              " << i.dims[0] << " x " << i.dims[1] << " x " << i.dims[2] << "\n"
    << "spacing (mm):      " << vec(i.spacing) << "\n"
    << "origin (mm):       " << vec(i.origin) << "\n"
    << "direction:         " << vec(i.direction) << " (row-major, columns = i j k axes)\n"
    << "index to world:    " << vec(i.indexToWorld) << " (row-major 4x4, mm)\n"
    << "left-handed:       " << (i.leftHanded ? "yes (the matrix mirrors)" : "no") << "\n"
    << "world frame:       RAS\n"
    << "data type:         " << i.dataType << "\n"
    << "units:             " << i.units << "\n"
    << "modality:          " << (i.modality.empty() ? "(not stated)" : i.modality) << "\n"
    << "background:        " << i.background << "\n"
    << "non-finite voxels: " << i.nonFiniteVoxels << "\n"
    << "active voxels:     " << (gridOf(volume) ? gridOf(volume)->activeVoxelCount() : 0) << "\n";
  const WorldBox b = worldBounds(volume);
  o << "world bounds (mm): " << vec(b.min) << " .. " << vec(b.max) << "\n"
    << "min / mean / max:  " << stats.minValue << " / " << stats.mean << " / " << stats.maxValue << "\n"
    << "percentiles:      ";
  for (auto& [q, v] : stats.percentiles) o << " p" << q << "=" << v;
  o << "\nlooks like HU:     " << (stats.looksLikeHU ? "yes" : "no") << "\n"
    << "suggested iso:    ";
  for (auto& [name, v] : stats.suggestedIso) o << " " << name << "=" << v;
  o << "\n";
  for (const auto& w : i.warnings) o << "warning: " << w << "\n";
  return o.str();
}

} // namespace incise::volumes
