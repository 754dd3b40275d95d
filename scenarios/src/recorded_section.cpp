// instruments[i].trajectory with a `file`: keys, registration, then the recording itself.
#include "recorded_section.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <optional>

#include "incise/base/error.h"
#include "incise/base/format.h"
#include "incise/scenarios/recorded_trajectory.h"

namespace incise::scenarios::detail {
namespace {

/// Collects the problems of one section with their positions.
struct Problems {
  std::vector<std::string>& errors;
  void at(const TreeNode& n, const std::string& msg) { errors.push_back(n.where + ": " + msg); }
};

std::optional<double> number(const TreeNode& n, const std::string& path, Problems& p) {
  if (n.kind == TreeNode::Kind::Scalar) {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(n.scalar.c_str(), &end);
    if (end != n.scalar.c_str() && *end == '\0' && errno != ERANGE && std::isfinite(v))
      return v;
  }
  p.at(n, path + ": expected a number, got " + describe(n));
  return std::nullopt;
}

std::optional<Eigen::Vector3d> point(const TreeNode& n, const std::string& path, Problems& p) {
  if (n.kind != TreeNode::Kind::Sequence || n.items.size() != 3) {
    p.at(n, path + ": expected a list of 3 numbers, got " + describe(n));
    return std::nullopt;
  }
  Eigen::Vector3d v;
  for (int a = 0; a < 3; ++a) {
    const auto x = number(n.items[std::size_t(a)], path + "[" + std::to_string(a) + "]", p);
    if (!x)
      return std::nullopt;
    v[a] = *x;
  }
  return v;
}

std::optional<Eigen::Isometry3d> matrix(const TreeNode& n, const std::string& path, Problems& p) {
  if (n.kind != TreeNode::Kind::Sequence || n.items.size() != 4) {
    p.at(n, path + ": expected 4 rows of 4 numbers (tracker to world, mm), got " + describe(n));
    return std::nullopt;
  }
  Eigen::Matrix4d m;
  for (std::size_t r = 0; r < 4; ++r) {
    const TreeNode& row = n.items[r];
    const std::string rp = path + "[" + std::to_string(r) + "]";
    if (row.kind != TreeNode::Kind::Sequence || row.items.size() != 4) {
      p.at(row, rp + ": expected a row of 4 numbers, got " + describe(row));
      return std::nullopt;
    }
    for (std::size_t c = 0; c < 4; ++c) {
      const auto v = number(row.items[c], rp + "[" + std::to_string(c) + "]", p);
      if (!v)
        return std::nullopt;
      m(Eigen::Index(r), Eigen::Index(c)) = *v;
    }
  }
  const std::string problem = rigidMatrixProblem(m);
  if (!problem.empty()) {
    p.at(n, path + " " + problem);
    return std::nullopt;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = m.topLeftCorner<3, 3>();
  T.translation() = m.topRightCorner<3, 1>();
  return T;
}

std::optional<Eigen::Isometry3d> fiducials(const TreeNode& n, const std::string& path, double mmPerUnit,
                                           Problems& p, std::vector<std::string>& warnings) {
  if (n.kind != TreeNode::Kind::Sequence) {
    p.at(n, path + ": expected a list of {tracker: [x, y, z], world: [x, y, z]}, got " + describe(n));
    return std::nullopt;
  }
  std::vector<Eigen::Vector3d> from, to;
  for (std::size_t i = 0; i < n.items.size(); ++i) {
    const TreeNode& f = n.items[i];
    const std::string fp = path + "[" + std::to_string(i) + "]";
    const TreeNode* tr = f.find("tracker");
    const TreeNode* wo = f.find("world");
    if (!tr || !wo || f.entries.size() != 2) {
      p.at(f, fp + ": expected {tracker: [x, y, z], world: [x, y, z]} (tracker in the file's units, world in mm)");
      return std::nullopt;
    }
    const auto a = point(*tr, fp + ".tracker", p);
    const auto b = point(*wo, fp + ".world", p);
    if (!a || !b)
      return std::nullopt;
    from.push_back(mmPerUnit * *a);
    to.push_back(*b);
  }
  try {
    double rms = 0;
    const Eigen::Isometry3d T = rigidFit(from, to, rms);
    if (rms > 1.0)
      warnings.push_back(n.where + ": " + path + ": the fiducials fit a rigid transform only to " + fmt(rms) +
                         " mm RMS; check that each tracker point matches its world point");
    return T;
  } catch (const std::invalid_argument& e) {
    p.at(n, path + ": " + e.what());
    return std::nullopt;
  }
}

} // namespace

const std::vector<std::string>& recordedTrajectoryKeys() {
  static const std::vector<std::string> keys{"file", "units", "registration", "jitter_mm", "start_s"};
  return keys;
}

bool readRecordedSection(const TreeNode& traj, const std::string& path, const std::string& baseDir,
                         const BladeEdge& edge, Instrument& inst, std::vector<std::string>& errors,
                         std::vector<std::string>& warnings) {
  Problems p{errors};
  const std::size_t before = errors.size();
  RecordedSpec spec;
  const TreeNode& file = *traj.find("file");
  if (file.kind != TreeNode::Kind::Scalar || file.scalar.empty()) {
    p.at(file, path + ".file: expected a file name (.csv or .json), got " + describe(file));
    return false;
  }
  spec.fileAsWritten = file.scalar;
  const std::filesystem::path fp(file.scalar);
  spec.file = (fp.is_absolute() ? fp : std::filesystem::path(baseDir) / fp).lexically_normal().string();
  if (const TreeNode* u = traj.find("units")) {
    if (u->kind == TreeNode::Kind::Scalar && (u->scalar == "mm" || u->scalar == "m")) {
      spec.mmPerUnit = u->scalar == "m" ? 1000.0 : 1.0;
      spec.unitsGiven = true;
    } else {
      p.at(*u, path + ".units must be one of mm, m, got " + describe(*u));
    }
  }
  if (const TreeNode* j = traj.find("jitter_mm"))
    if (const auto v = number(*j, path + ".jitter_mm", p)) {
      if (*v < 0 || *v > 5)
        p.at(*j, path + ".jitter_mm must be in [0, 5], got " + j->scalar);
      spec.jitterMm = *v;
    }
  if (const TreeNode* s = traj.find("start_s"))
    if (const auto v = number(*s, path + ".start_s", p)) {
      if (*v < 0)
        p.at(*s, path + ".start_s must be >= 0, got " + s->scalar);
      spec.startS = *v;
    }
  if (const TreeNode* r = traj.find("registration")) {
    const std::string rp = path + ".registration";
    const TreeNode* m = r->find("matrix");
    const TreeNode* f = r->find("fiducials");
    if (r->kind != TreeNode::Kind::Map || (m != nullptr) == (f != nullptr) || r->entries.size() != 1)
      p.at(*r, rp + ": give exactly one of matrix: [[4 numbers] x 4] (tracker to world) or fiducials: "
                    "[{tracker, world}, ...] (three or more)");
    else if (const auto T = m ? matrix(*m, rp + ".matrix", p) : fiducials(*f, rp + ".fiducials", spec.mmPerUnit, p, warnings))
      spec.trackerToWorld = *T;
  }
  if (errors.size() != before)
    return false;
  try {
    RecordedTrajectory rec = readRecordedTrajectory(spec, edge);
    inst.trajectory = Trajectory(rec.keyframes, Interpolation::Linear, edge);
    inst.recordedFile = spec.fileAsWritten;
    inst.recordedRows = std::move(rec.keyRows);
    warnings.insert(warnings.end(), rec.warnings.begin(), rec.warnings.end());
    return true;
  } catch (const InputError& e) {
    errors.push_back(e.what());
    return false;
  }
}

} // namespace incise::scenarios::detail
