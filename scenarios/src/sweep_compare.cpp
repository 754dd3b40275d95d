// Sweeps: every run against the reference run (final surface, displacements at the same rest
// points, area and volume), the rows of sweep.json, the Pareto front and the recommendation.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <unordered_map>

#include <Eigen/Geometry>

#include "incise/base/atomic_file.h"
#include "incise/base/error.h"
#include "incise/scenarios/scoring.h"
#include "sweep_internal.h"

namespace fs = std::filesystem;

namespace incise::scenarios {
namespace {

struct Particles {
  std::vector<Eigen::Vector3d> rest, now;
};

std::uintmax_t fileSize(const fs::path& p) {
  std::error_code ec;
  const auto n = fs::file_size(p, ec);
  if (ec) throw InputError(p.string() + ": missing (the run wrote no state; was it run with --state?)");
  return n;
}

Particles readParticles(const fs::path& path) {
  const std::uintmax_t size = fileSize(path);
  std::ifstream in(path, std::ios::binary);
  char magic[8];
  std::uint64_t n = 0;
  if (!in.read(magic, 8) || std::memcmp(magic, "INCISEST", 8) != 0 || !in.read(reinterpret_cast<char*>(&n), 8) ||
      n > (size - 16) / 48 || size != 16 + 48 * n)
    throw InputError(path.string() + ": not an incise particle state file (bad header or size)");
  Particles out;
  out.rest.resize(n);
  out.now.resize(n);
  std::vector<double> v(6);
  for (std::uint64_t p = 0; p < n; ++p) {
    in.read(reinterpret_cast<char*>(v.data()), 48);
    out.rest[p] = {v[0], v[1], v[2]};
    out.now[p] = {v[3], v[4], v[5]};
  }
  return out;
}

/// The binary PLY that writeSurfaceMesh writes (float xyz; uchar 3, int32 x3, uchar, uchar).
TriangleSoup readSurface(const fs::path& path) {
  const std::uintmax_t size = fileSize(path);
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::uint64_t vertices = 0, faces = 0;
  std::size_t headerBytes = 0;
  for (int lines = 0; std::getline(in, line) && lines < 32; ++lines) {
    headerBytes += line.size() + 1;
    if (line.rfind("element vertex ", 0) == 0) vertices = std::stoull(line.substr(15));
    if (line.rfind("element face ", 0) == 0) faces = std::stoull(line.substr(13));
    if (line == "end_header") break;
  }
  if (line != "end_header" || vertices > size / 12 || faces > size / 15 ||
      size != headerBytes + 12 * vertices + 15 * faces)
    throw InputError(path.string() + ": not an incise surface file (bad PLY header or size)");
  TriangleSoup soup;
  soup.vertices.resize(vertices);
  float xyz[3];
  for (auto& v : soup.vertices) {
    in.read(reinterpret_cast<char*>(xyz), sizeof xyz);
    v = {xyz[0], xyz[1], xyz[2]};
  }
  soup.triangles.resize(faces);
  char rec[15];
  for (auto& t : soup.triangles) {
    in.read(rec, sizeof rec);
    std::int32_t idx[3];
    std::memcpy(idx, rec + 1, sizeof idx);
    for (int k = 0; k < 3; ++k) {
      if (idx[k] < 0 || static_cast<std::uint64_t>(idx[k]) >= vertices)
        throw InputError(path.string() + ": a triangle names a vertex out of range");
      t[k] = static_cast<std::uint32_t>(idx[k]);
    }
  }
  return soup;
}

/// Volume enclosed by a closed soup (divergence theorem), mm^3.
double enclosedVolume(const TriangleSoup& s) {
  double v = 0.0;
  for (const auto& t : s.triangles)
    v += s.vertices[t[0]].dot(s.vertices[t[1]].cross(s.vertices[t[2]])) / 6.0;
  return std::abs(v);
}

/// Nearest rest point of @p cloud to each query, through a hash grid of cell @p h. Ties (the
/// two sides of a cut wall share rest positions) go to the one that @p prefer ranks lowest.
class NearestRest {
public:
  NearestRest(const std::vector<Eigen::Vector3d>& cloud, double h) : cloud_(cloud), h_(h) {
    for (std::size_t i = 0; i < cloud.size(); ++i) grid_[key(cell(cloud[i]))].push_back(static_cast<std::uint32_t>(i));
  }
  template <class Prefer>
  std::uint32_t operator()(const Eigen::Vector3d& q, const Prefer& prefer) const {
    const Eigen::Vector3i c = cell(q);
    std::uint32_t best = 0;
    double bestD = std::numeric_limits<double>::infinity();
    for (int ring = 1; ring <= 64 && !std::isfinite(bestD); ring *= 2)
      for (int dx = -ring; dx <= ring; ++dx)
        for (int dy = -ring; dy <= ring; ++dy)
          for (int dz = -ring; dz <= ring; ++dz) {
            auto it = grid_.find(key(c + Eigen::Vector3i(dx, dy, dz)));
            if (it == grid_.end()) continue;
            for (std::uint32_t i : it->second) {
              const double d = (cloud_[i] - q).squaredNorm();
              const bool tie = std::abs(d - bestD) <= 1e-12 * (1.0 + bestD);
              if ((d < bestD && !tie) || (tie && prefer(i) < prefer(best))) {
                bestD = std::min(d, bestD);
                best = i;
              }
            }
          }
    return best;
  }

private:
  Eigen::Vector3i cell(const Eigen::Vector3d& p) const { return (p / h_).array().floor().cast<int>(); }
  static std::uint64_t key(const Eigen::Vector3i& c) {
    return (std::uint64_t(std::uint32_t(c.x()) & 0x1fffff) << 42) | (std::uint64_t(std::uint32_t(c.y()) & 0x1fffff) << 21) |
           std::uint64_t(std::uint32_t(c.z()) & 0x1fffff);
  }
  const std::vector<Eigen::Vector3d>& cloud_;
  double h_;
  std::unordered_map<std::uint64_t, std::vector<std::uint32_t>> grid_;
};

nlohmann::json readReport(const fs::path& dir) {
  std::ifstream in(dir / "report.json");
  if (!in) return nullptr;
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception&) {
    return nullptr;
  }
}

/// A value from a report by path, or null.
nlohmann::json at(const nlohmann::json& j, const std::vector<std::string>& path) {
  const nlohmann::json* p = &j;
  for (const auto& k : path) {
    if (!p->is_object() || !p->contains(k)) return nullptr;
    p = &(*p)[k];
  }
  return *p;
}

nlohmann::json cutMsPerStep(const nlohmann::json& r) {
  // The cutter's time over every step it ran (as cut_bench reports it), not only cutting ones.
  const nlohmann::json ms = at(r, {"timing", "stage_ms", "cut"}), steps = at(r, {"steps_done"});
  if (!ms.is_number() || !steps.is_number() || steps.get<double>() <= 0) return nullptr;
  return ms.get<double>() / steps.get<double>();
}

/// The figures of one run's own report that a sweep row carries.
nlohmann::json ownFigures(const nlohmann::json& r) {
  return {{"score", at(r, {"score"})},
          {"fidelity_hd95_mm", at(r, {"cut", "fidelity", "hd95_mm"})},
          {"fidelity_mean_mm", at(r, {"cut", "fidelity", "mean_mm"})},
          {"uncut_fraction", at(r, {"cut", "fidelity", "uncut_fraction"})},
          {"depth_error_mean_abs_mm", at(r, {"cut", "accuracy", "depth_error_mm", "mean_abs"})},
          {"depth_error_max_abs_mm", at(r, {"cut", "accuracy", "depth_error_mm", "max_abs"})},
          {"tolerance_mm", at(r, {"cut", "accuracy", "tolerance_mm"})},
          {"particles", at(r, {"topology", "particles"})},
          {"cells", at(r, {"topology", "cells"})},
          {"cut_ms_per_step", cutMsPerStep(r)},
          {"step_ms_p50", at(r, {"timing", "step_ms_p50"})},
          {"physics_ms", at(r, {"timing", "stage_ms", "physics"})},
          {"nan_count", at(r, {"stability", "nan_count"})},
          {"inverted_clusters", at(r, {"stability", "inverted_clusters"})},
          {"speed_limit_hits", at(r, {"stability", "speed_limit_hits"})},
          {"steps_rerun", at(r, {"stability", "steps_rerun"})}};
}

std::string statusOf(const RunOutcome& o, const nlohmann::json& report, std::string* reason) {
  if (o.exitCode == -1 && o.signal == 0) {
    *reason = "not run: the sweep was stopped first";
    return "not_run";
  }
  if (o.signal != 0) {
    *reason = "ended by signal " + std::to_string(o.signal);
    return "failed";
  }
  if (o.exitCode == 3) {
    *reason = o.lastError.empty() ? "unstable" : o.lastError;
    return "unstable";
  }
  if (o.exitCode != 0 || report.is_null()) {
    *reason = o.lastError.empty() ? "exit code " + std::to_string(o.exitCode) : o.lastError;
    return "failed";
  }
  if (!at(report, {"complete"}).is_boolean() || !at(report, {"complete"}).get<bool>()) {
    *reason = "incomplete run";
    return "failed";
  }
  return "ok";
}

} // namespace

nlohmann::json compareRunStates(const std::string& runDir, const std::string& referenceDir) {
  const fs::path run = fs::path(runDir) / "state", ref = fs::path(referenceDir) / "state";
  const TriangleSoup a = readSurface(run / "surface_final.ply"), b = readSurface(ref / "surface_final.ply");
  const Particles pa = readParticles(run / "particles.bin"), pb = readParticles(ref / "particles.bin");
  nlohmann::json out;
  DistanceOptions dopt;
  dopt.spacingMm = 0.5; // whole surfaces: coarser samples than the cut's own scoring
  const SurfaceDistance d = compareSurfaces(a, b, dopt);
  out["surface_hausdorff_mm"] = d.hausdorffMm;
  out["surface_mean_mm"] = d.meanMm;
  const double areaA = soupArea(a), areaB = soupArea(b), volA = enclosedVolume(a), volB = enclosedVolume(b);
  out["area_mm2"] = areaA;
  out["area_relative_error"] = areaB > 0 ? (areaA - areaB) / areaB : 0.0;
  out["volume_mm3"] = volA;
  out["volume_relative_error"] = volB > 0 ? (volA - volB) / volB : 0.0;
  // Displacements at the reference's rest points, each read at the run's nearest rest particle.
  double sum2 = 0.0, worst = 0.0, farthest = 0.0;
  if (!pa.rest.empty() && !pb.rest.empty()) {
    Eigen::Vector3d lo = pa.rest.front(), hi = lo;
    for (const auto& r : pa.rest) {
      lo = lo.cwiseMin(r);
      hi = hi.cwiseMax(r);
    }
    const double h = std::max(1e-3, std::cbrt((hi - lo).prod() / static_cast<double>(pa.rest.size())));
    const NearestRest nearest(pa.rest, h);
    for (std::size_t p = 0; p < pb.rest.size(); ++p) {
      // Of particles at the same rest point, the one that ended nearest (the same side of a cut).
      const std::uint32_t q = nearest(pb.rest[p], [&](std::uint32_t i) { return (pa.now[i] - pb.now[p]).squaredNorm(); });
      const Eigen::Vector3d e = (pa.now[q] - pa.rest[q]) - (pb.now[p] - pb.rest[p]);
      sum2 += e.squaredNorm();
      worst = std::max(worst, e.norm());
      farthest = std::max(farthest, (pa.rest[q] - pb.rest[p]).norm());
    }
    out["displacement_rms_mm"] = std::sqrt(sum2 / static_cast<double>(pb.rest.size()));
    out["displacement_max_mm"] = worst;
    out["nearest_rest_max_mm"] = farthest;
  }
  return out;
}

void assembleSweep(const SweepSpec& spec, const std::vector<SweepPoint>& points, std::size_t reference,
                   const std::vector<RunOutcome>& outcomes, const std::string& runsDir, const std::string& outDir) {
  std::vector<RunOutcome> byIndex(points.size());
  for (const auto& o : outcomes) byIndex.at(o.index) = o;
  const fs::path runs(runsDir);
  nlohmann::json rows = nlohmann::json::array();
  std::string refReason;
  const nlohmann::json refReport = readReport(runs / points[reference].id);
  const bool refOk = statusOf(byIndex[reference], refReport, &refReason) == "ok";
  for (const auto& p : points) {
    const RunOutcome& o = byIndex[p.index];
    const nlohmann::json report = readReport(runs / p.id);
    std::string reason;
    nlohmann::json row = {{"index", p.index}, {"id", p.id}, {"reference", p.index == reference}};
    nlohmann::json values = nlohmann::json::object();
    for (const auto& [k, v] : p.values) values[k] = v;
    row["values"] = values;
    row["status"] = statusOf(o, report, &reason);
    row["reason"] = reason;
    row["exit_code"] = o.exitCode;
    row["wall_s"] = o.wallS;
    row["cpu_s"] = o.cpuS;
    row["peak_mb"] = o.peakMb;
    row["own"] = report.is_null() ? nlohmann::json() : ownFigures(report);
    row["vs_reference"] = nullptr;
    if (row["status"] == "ok" && refOk) {
      try {
        row["vs_reference"] = compareRunStates((runs / p.id).string(), (runs / points[reference].id).string());
      } catch (const InputError& e) {
        row["reason"] = std::string("no comparison: ") + e.what();
      }
    }
    rows.push_back(row);
  }
  nlohmann::json sweep = {{"schema_version", 1}, {"spec", specJson(spec)}, {"reference", points[reference].id},
                          {"reference_ok", refOk}, {"rows", rows}};
  if (!refOk) sweep["reference_problem"] = refReason;
  // The Pareto front over (CPU seconds, surface mean error) and the cheapest run within tolerance.
  std::vector<std::size_t> ok;
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (!rows[i]["vs_reference"].is_null()) ok.push_back(i);
  auto err = [&](std::size_t i) { return rows[i]["vs_reference"]["surface_mean_mm"].get<double>(); };
  auto cpu = [&](std::size_t i) { return rows[i]["cpu_s"].get<double>(); };
  for (std::size_t i : ok) {
    bool dominated = false;
    for (std::size_t j : ok)
      dominated = dominated || (j != i && cpu(j) <= cpu(i) && err(j) <= err(i) && (cpu(j) < cpu(i) || err(j) < err(i)));
    sweep["rows"][i]["pareto"] = !dominated;
  }
  const double tol = refReport.is_null() || at(refReport, {"cut", "accuracy", "tolerance_mm"}).is_null()
                         ? 1.0
                         : at(refReport, {"cut", "accuracy", "tolerance_mm"}).get<double>();
  sweep["tolerance_mm"] = tol;
  std::optional<std::size_t> best;
  for (std::size_t i : ok) {
    const auto& v = rows[i]["vs_reference"];
    const bool within = v["surface_mean_mm"].get<double>() <= tol &&
                        (!v.contains("displacement_rms_mm") || v["displacement_rms_mm"].get<double>() <= tol);
    if (within && (!best || cpu(i) < cpu(*best))) best = i;
  }
  sweep["recommendation"] =
      best ? nlohmann::json({{"id", rows[*best]["id"]},
                             {"text", "cheapest run within " + std::to_string(tol).substr(0, 5) + " mm of the reference: " +
                                          rows[*best]["id"].get<std::string>() + " (" + rows[*best]["values"].dump() +
                                          ", " + std::to_string(cpu(*best)).substr(0, 6) + " CPU s)"}})
           : nlohmann::json({{"id", nullptr}, {"text", "no run is within the tolerance of the reference"}});
  const fs::path out(outDir);
  writeFileAtomically(out / "sweep.json", [&](std::ostream& o) { o << sweep.dump(2) << '\n'; });
  writeFileAtomically(out / "sweep.csv", [&](std::ostream& o) { o << sweepCsv(sweep); });
  writeFileAtomically(out / "sweep.html", [&](std::ostream& o) { o << sweepHtml(sweep); });
}

} // namespace incise::scenarios
