// Recorded trajectories: CSV and JSON readers, row checks, registration and the jitter dead band.
#include "incise/scenarios/recorded_trajectory.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <optional>
#include <sstream>
#include <stdexcept>

#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include "incise/base/error.h"
#include "incise/base/format.h"

namespace incise::scenarios {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// One sample as read: time, tip in file units, orientation (quaternion w x y z, or direction
/// and normal), and its row for messages.
struct RawSample {
  std::size_t row = 0;
  double t = kNaN;
  Eigen::Vector3d tip = Eigen::Vector3d::Constant(kNaN);
  Eigen::Vector4d q = Eigen::Vector4d::Constant(kNaN);   // w x y z
  Eigen::Vector3d dir = Eigen::Vector3d::Constant(kNaN);
  Eigen::Vector3d nrm = Eigen::Vector3d::Constant(kNaN);
  bool quaternion = true;
  bool finite() const {
    return std::isfinite(t) && tip.allFinite() && (quaternion ? q.allFinite() : dir.allFinite() && nrm.allFinite());
  }
};

std::string lower(std::string s) {
  for (char& c : s)
    c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(const std::string& s) {
  const auto a = s.find_first_not_of(" \t\r\"");
  if (a == std::string::npos)
    return "";
  const auto b = s.find_last_not_of(" \t\r\"");
  return s.substr(a, b - a + 1);
}

std::vector<std::string> splitCsv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string item;
  while (std::getline(ss, item, ','))
    out.push_back(trim(item));
  if (!line.empty() && line.back() == ',')
    out.push_back("");
  return out;
}

/// A CSV field: a number, NaN for an empty field or "nan", nullopt for anything else.
std::optional<double> field(const std::string& s) {
  const std::string l = lower(s);
  if (l.empty() || l == "nan" || l == "-nan" || l == "null" || l == "na")
    return kNaN;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0')
    return std::nullopt;
  return v;
}

/// Where each needed value sits in a CSV row: column index per name.
struct CsvLayout {
  int t = -1;
  std::array<int, 3> tip{-1, -1, -1};
  std::array<int, 4> q{-1, -1, -1, -1};
  std::array<int, 6> dn{-1, -1, -1, -1, -1, -1};
  bool quaternion = true;
  std::size_t columns = 0;
};

CsvLayout csvLayout(const std::vector<std::string>& header, const std::string& where,
                    std::vector<std::string>& warnings) {
  std::map<std::string, int> col;
  for (std::size_t i = 0; i < header.size(); ++i)
    col[lower(header[i])] = int(i);
  auto find = [&](std::initializer_list<const char*> names) {
    for (const char* n : names)
      if (col.count(n))
        return col[n];
    return -1;
  };
  CsvLayout l;
  l.columns = header.size();
  l.t = find({"t", "time", "time_s"});
  const char* axes[3][2] = {{"x", "tip_x"}, {"y", "tip_y"}, {"z", "tip_z"}};
  for (int a = 0; a < 3; ++a)
    l.tip[a] = find({axes[a][0], axes[a][1]});
  const char* qn[4] = {"qw", "qx", "qy", "qz"};
  const char* dn[6] = {"dx", "dy", "dz", "nx", "ny", "nz"};
  int qCount = 0, dnCount = 0;
  for (int i = 0; i < 4; ++i)
    qCount += (l.q[i] = find({qn[i]})) >= 0;
  for (int i = 0; i < 6; ++i)
    dnCount += (l.dn[i] = find({dn[i]})) >= 0;
  std::string missing;
  if (l.t < 0)
    missing += " time (t)";
  if (std::min({l.tip[0], l.tip[1], l.tip[2]}) < 0)
    missing += " tip (x, y, z)";
  if (qCount == 4 && dnCount > 0)
    throw InputError(where + ": the header gives both a quaternion (qw..qz) and direction/normal "
                             "columns (dx..nz); keep one orientation");
  if (qCount < 4 && dnCount < 6)
    missing += " orientation (qw, qx, qy, qz, or dx, dy, dz, nx, ny, nz)";
  if (!missing.empty()) {
    std::string found;
    for (const std::string& h : header)
      found += (found.empty() ? "" : ", ") + h;
    throw InputError(where + ": the header lacks the columns" + missing + "; found: " + found +
                     ". The first row must name the columns, e.g. t,x,y,z,qw,qx,qy,qz (time in s, tip in mm)");
  }
  l.quaternion = qCount == 4;
  std::vector<int> used{l.t, l.tip[0], l.tip[1], l.tip[2]};
  if (l.quaternion)
    used.insert(used.end(), l.q.begin(), l.q.end());
  else
    used.insert(used.end(), l.dn.begin(), l.dn.end());
  std::string ignored;
  for (std::size_t i = 0; i < header.size(); ++i)
    if (std::find(used.begin(), used.end(), int(i)) == used.end())
      ignored += (ignored.empty() ? "" : ", ") + header[i];
  if (!ignored.empty())
    warnings.push_back(where + ": columns ignored: " + ignored);
  return l;
}

std::vector<RawSample> readCsv(const RecordedSpec& spec, std::vector<std::string>& warnings) {
  std::ifstream in(spec.file, std::ios::binary);
  if (!in)
    throw InputError(spec.fileAsWritten + ": cannot open the recorded trajectory; check trajectory.file "
                     "(relative paths resolve against the scenario's folder)");
  std::string line;
  std::size_t lineNo = 0;
  std::optional<CsvLayout> layout;
  std::vector<RawSample> out;
  while (std::getline(in, line)) {
    ++lineNo;
    if (trim(line).empty() || trim(line)[0] == '#')
      continue;
    const std::string where = spec.fileAsWritten + ":" + std::to_string(lineNo);
    const std::vector<std::string> f = splitCsv(line);
    if (!layout) {
      layout = csvLayout(f, where, warnings);
      continue;
    }
    if (f.size() != layout->columns)
      throw InputError(where + ": " + std::to_string(f.size()) + " fields, the header has " +
                       std::to_string(layout->columns) + "; every row needs one value per column");
    auto value = [&](int c) {
      const auto v = field(f[std::size_t(c)]);
      if (!v)
        throw InputError(where + ": column " + std::to_string(c + 1) + " is '" + f[std::size_t(c)] +
                         "', not a number; give numbers (NaN for a lost sample)");
      return *v;
    };
    RawSample s;
    s.row = lineNo;
    s.quaternion = layout->quaternion;
    s.t = value(layout->t);
    for (int a = 0; a < 3; ++a)
      s.tip[a] = value(layout->tip[a]);
    if (s.quaternion)
      for (int a = 0; a < 4; ++a)
        s.q[a] = value(layout->q[a]);
    else
      for (int a = 0; a < 3; ++a) {
        s.dir[a] = value(layout->dn[a]);
        s.nrm[a] = value(layout->dn[a + 3]);
      }
    out.push_back(s);
  }
  if (!layout)
    throw InputError(spec.fileAsWritten + ": the file is empty; expected a header row (t,x,y,z,qw,qx,qy,qz) and samples");
  return out;
}

template <int N>
bool jsonVector(const nlohmann::json& j, const char* key, Eigen::Matrix<double, N, 1>& out) {
  if (!j.contains(key))
    return false;
  const nlohmann::json& v = j[key];
  if (!v.is_array() || v.size() != std::size_t(N))
    throw std::invalid_argument(std::string(key) + " must be a list of " + std::to_string(N) + " numbers");
  for (int a = 0; a < N; ++a)
    out[a] = v[std::size_t(a)].is_number() ? v[std::size_t(a)].get<double>() : kNaN;
  return true;
}

std::vector<RawSample> readJson(const RecordedSpec& spec) {
  std::ifstream in(spec.file, std::ios::binary);
  if (!in)
    throw InputError(spec.fileAsWritten + ": cannot open the recorded trajectory; check trajectory.file "
                     "(relative paths resolve against the scenario's folder)");
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw InputError(spec.fileAsWritten + ": not valid JSON (" + e.what() + ")");
  }
  const nlohmann::json& list = doc.is_object() && doc.contains("samples") ? doc["samples"] : doc;
  if (!list.is_array())
    throw InputError(spec.fileAsWritten + ": expected {\"samples\": [{\"t\", \"tip\", \"quaternion\"}, ...]}");
  std::vector<RawSample> out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string where = spec.fileAsWritten + ": samples[" + std::to_string(i) + "]";
    const nlohmann::json& e = list[i];
    RawSample s;
    s.row = i + 1;
    try {
      if (!e.is_object())
        throw std::invalid_argument("expected a map with t, tip and quaternion (or direction and normal)");
      if (!e.contains("t") || !e.contains("tip"))
        throw std::invalid_argument("needs t (s) and tip ([x, y, z])");
      s.t = e["t"].is_number() ? e["t"].get<double>() : kNaN;
      jsonVector<3>(e, "tip", s.tip);
      const bool q = jsonVector<4>(e, "quaternion", s.q);
      const bool d = jsonVector<3>(e, "direction", s.dir) && jsonVector<3>(e, "normal", s.nrm);
      if (q == d)
        throw std::invalid_argument("give the orientation as quaternion [w, x, y, z] or as direction and normal");
      s.quaternion = q;
    } catch (const std::invalid_argument& err) {
      throw InputError(where + ": " + err.what());
    }
    out.push_back(s);
  }
  return out;
}

/// The blade frame of a usable sample (tracker frame), or an InputError naming the row.
void orientation(const RawSample& s, const std::string& where, Eigen::Vector3d& dir, Eigen::Vector3d& nrm) {
  if (s.quaternion) {
    const double len = s.q.norm();
    if (std::abs(len - 1.0) > 0.01)
      throw InputError(where + ": the quaternion has length " + fmt(len) + ", not 1; check the column "
                       "order (qw first) and that the values are a rotation");
    const Eigen::Quaterniond q(s.q[0] / len, s.q[1] / len, s.q[2] / len, s.q[3] / len);
    dir = q * Eigen::Vector3d(0, 0, -1);
    nrm = q * Eigen::Vector3d(0, 1, 0);
    return;
  }
  if (!(s.dir.norm() > 1e-12))
    throw InputError(where + ": the direction (dx, dy, dz) is zero; give the heel-to-tip direction");
  dir = s.dir.normalized();
  const Eigen::Vector3d n = s.nrm - s.nrm.dot(dir) * dir;
  if (!(n.norm() > 1e-6 * std::max(1.0, s.nrm.norm())))
    throw InputError(where + ": the normal (nx, ny, nz) is zero or parallel to the direction; "
                     "give the blade-plane normal");
  nrm = n.normalized();
}

std::string rowName(const RecordedSpec& spec, const RawSample& s, bool json) {
  return spec.fileAsWritten + (json ? ": samples[" + std::to_string(s.row - 1) + "]" : ":" + std::to_string(s.row));
}

/// "rows 4, 9, 12 and 3 more" for messages.
std::string rowList(const std::vector<std::size_t>& rows) {
  std::string s;
  for (std::size_t i = 0; i < rows.size() && i < 5; ++i)
    s += (i ? ", " : "") + std::to_string(rows[i]);
  if (rows.size() > 5)
    s += " and " + std::to_string(rows.size() - 5) + " more";
  return (rows.size() == 1 ? "row " : "rows ") + s;
}

/// Drops the unusable rows (NaN, repeated time), checks time order and the units guess.
std::vector<RawSample> usableRows(const RecordedSpec& spec, std::vector<RawSample> raw, bool json,
                                  RecordedTrajectory& out) {
  std::vector<RawSample> kept;
  std::vector<std::size_t> nanRows, repeatRows;
  for (const RawSample& s : raw) {
    if (!s.finite()) {
      nanRows.push_back(s.row);
      continue;
    }
    if (!kept.empty() && s.t < kept.back().t)
      throw InputError(rowName(spec, s, json) + ": time goes backwards (" + fmt(s.t) + " s after " +
                       fmt(kept.back().t) + " s at row " + std::to_string(kept.back().row) +
                       "); samples must be in time order");
    if (!kept.empty() && s.t == kept.back().t) {
      repeatRows.push_back(s.row);
      continue;
    }
    kept.push_back(s);
  }
  out.samples = raw.size();
  out.skippedRows = nanRows.size() + repeatRows.size();
  if (kept.size() < 2 || 2 * out.skippedRows > raw.size())
    throw InputError(spec.fileAsWritten + ": only " + std::to_string(kept.size()) + " of " +
                     std::to_string(raw.size()) + " samples are usable" +
                     (nanRows.empty() ? "" : " (" + rowList(nanRows) + (nanRows.size() == 1 ? " holds" : " hold") + " NaN or empty values)") +
                     "; a recording needs at least two samples and most rows complete");
  if (!nanRows.empty())
    out.warnings.push_back(spec.fileAsWritten + ": " + rowList(nanRows) +
                           (nanRows.size() == 1 ? " holds NaN or empty values and is skipped; the blade moves straight "
                                                  "between the rows around it"
                                                : " hold NaN or empty values and are skipped; the blade moves straight "
                                                  "between the rows around them"));
  if (!repeatRows.empty())
    out.warnings.push_back(spec.fileAsWritten + ": " + rowList(repeatRows) +
                           (repeatRows.size() == 1 ? " repeats the previous row's time and is skipped"
                                                   : " repeat the previous row's time and are skipped"));
  if (!spec.unitsGiven) {
    Aabb box = Aabb::empty();
    for (const RawSample& s : kept)
      box.extend(s.tip);
    const double extent = (box.max - box.min).norm();
    if (box.min.cwiseAbs().maxCoeff() <= 2.0 && box.max.cwiseAbs().maxCoeff() <= 2.0 && extent < 1.0)
      throw InputError(spec.fileAsWritten + ": the tip positions span only " + fmt(extent) +
                       " mm, all within 2 of the origin: they look like metres. Set trajectory.units: m, "
                       "or write millimetres");
  }
  return kept;
}

/// Reports the steps between samples longer than the gap limit.
void reportGaps(const RecordedSpec& spec, const std::vector<RawSample>& s, bool json, RecordedTrajectory& out) {
  std::vector<double> steps;
  for (std::size_t i = 1; i < s.size(); ++i)
    steps.push_back(s[i].t - s[i - 1].t);
  std::vector<double> sorted = steps;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double limit = std::max(spec.gapS, 10.0 * sorted[sorted.size() / 2]);
  std::vector<std::string> gaps;
  double longest = 0;
  for (std::size_t i = 0; i < steps.size(); ++i)
    if (steps[i] > limit) {
      longest = std::max(longest, steps[i]);
      if (gaps.size() < 5)
        gaps.push_back(rowName(spec, s[i + 1], json) + " (" + fmt(steps[i]) + " s)");
    }
  if (!gaps.empty()) {
    std::string list;
    for (const std::string& g : gaps)
      list += (list.empty() ? "" : ", ") + g;
    out.warnings.push_back(spec.fileAsWritten + ": gaps in the recording (longest " + fmt(longest) +
                           " s) before " + list + "; the blade moves straight across each gap");
  }
}

bool equalPose(const Keyframe& a, const Keyframe& b) {
  return a.tip == b.tip && a.direction == b.direction && a.normal == b.normal;
}

} // namespace

RecordedTrajectory readRecordedTrajectory(const RecordedSpec& spec, const BladeEdge& edge) {
  const std::string ext = lower(std::filesystem::path(spec.file).extension().string());
  const bool json = ext == ".json";
  if (!json && ext != ".csv")
    throw InputError(spec.fileAsWritten + ": trajectory.file must end in .csv or .json, got '" + ext + "'");
  RecordedTrajectory out;
  std::vector<RawSample> raw = json ? readJson(spec) : readCsv(spec, out.warnings);
  const std::vector<RawSample> rows = usableRows(spec, std::move(raw), json, out);
  reportGaps(spec, rows, json, out);
  out.durationS = rows.back().t - rows.front().t;

  const Eigen::Matrix3d R = spec.trackerToWorld.linear();
  const double t0 = rows.front().t;
  // The play operator (backlash): the filtered tip follows a sample only by what lies beyond
  // half the dead band along each world axis, the filtered orientation only by what lies beyond
  // the angle that moves the edge's far end by half the dead band. Back-and-forth smaller than
  // the band leaves the blade still; a steady motion passes with a lag of at most half of it.
  const double band = 0.5 * spec.jitterMm;
  const double angleBand = band / std::max({edge.heel.norm(), edge.tip.norm(), 1.0});
  Eigen::Vector3d tip = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const RawSample& s = rows[i];
    Eigen::Vector3d dir, nrm;
    orientation(s, rowName(spec, s, json), dir, nrm);
    dir = R * dir;
    nrm = R * nrm;
    Eigen::Matrix3d frame;
    frame << dir, nrm.cross(dir), nrm;
    Eigen::Quaterniond qs(frame);
    const Eigen::Vector3d p = spec.trackerToWorld * (spec.mmPerUnit * s.tip);
    if (i == 0) {
      tip = p;
      q = qs;
    } else {
      tip = tip.array().max(p.array() - band).min(p.array() + band).matrix();
      if (q.dot(qs) < 0)
        qs.coeffs() = -qs.coeffs();
      const double angle = q.angularDistance(qs);
      if (angle > angleBand)
        q = q.slerp((angle - angleBand) / angle, qs).normalized();
    }
    const Eigen::Matrix3d f = q.toRotationMatrix();
    const Keyframe k{spec.startS + (s.t - t0), tip, f.col(0), f.col(2)};
    // A run of equal poses keeps its first and last keyframe, so a pause stays a pause.
    const std::size_t n = out.keyframes.size();
    if (n >= 2 && equalPose(k, out.keyframes[n - 1]) && equalPose(k, out.keyframes[n - 2])) {
      out.keyframes.back().t = k.t;
      out.keyRows.back() = s.row;
      ++out.heldSamples;
      continue;
    }
    out.keyframes.push_back(k);
    out.keyRows.push_back(s.row);
  }
  return out;
}

Eigen::Isometry3d rigidFit(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to,
                           double& rmsMm) {
  if (from.size() != to.size() || from.size() < 3)
    throw std::invalid_argument("a rigid fit needs at least 3 point pairs");
  Eigen::Vector3d cf = Eigen::Vector3d::Zero(), ct = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < from.size(); ++i) {
    cf += from[i];
    ct += to[i];
  }
  cf /= double(from.size());
  ct /= double(to.size());
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < from.size(); ++i)
    H += (from[i] - cf) * (to[i] - ct).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv[1] > 1e-9 * std::max(1.0, sv[0])))
    throw std::invalid_argument("the fiducials lie on one line (or on one point); give three or more not in a line");
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0)
    D(2, 2) = -1; // the nearest rotation, not a reflection
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixV() * D * svd.matrixU().transpose();
  T.translation() = ct - T.linear() * cf;
  double sum = 0;
  for (std::size_t i = 0; i < from.size(); ++i)
    sum += (T * from[i] - to[i]).squaredNorm();
  rmsMm = std::sqrt(sum / double(from.size()));
  return T;
}

std::string rigidMatrixProblem(const Eigen::Matrix4d& m) {
  if (!m.allFinite())
    return "holds a value that is not finite";
  if ((m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9)
    return "must end with the row [0, 0, 0, 1]";
  const Eigen::Matrix3d R = m.topLeftCorner<3, 3>();
  const double off = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (off > 1e-3)
    return "is not rigid: its 3x3 part is not a rotation (R^T R differs from I by " + fmt(off) +
           "); scale the tracker's units with trajectory.units instead";
  if (R.determinant() < 0)
    return "is a reflection (determinant -1); a tracker-to-world registration is a rotation and a translation";
  return "";
}

std::vector<std::string> posesOutside(const Trajectory& trajectory, const std::vector<std::size_t>& rows,
                                      const std::string& file, const Aabb& bounds) {
  std::vector<std::size_t> outside;
  const std::vector<Keyframe>& keys = trajectory.keyframes();
  for (std::size_t k = 0; k < keys.size(); ++k)
    if (!bounds.contains(keys[k].tip, 1e-6))
      outside.push_back(k < rows.size() ? rows[k] : k + 1);
  if (outside.empty())
    return {};
  return {file + ": " + rowList(outside) + (outside.size() == 1 ? " puts" : " put") + " the blade tip far outside the volume (x " + fmt(bounds.min.x()) +
          " to " + fmt(bounds.max.x()) + ", y " + fmt(bounds.min.y()) + " to " + fmt(bounds.max.y()) + ", z " +
          fmt(bounds.min.z()) + " to " + fmt(bounds.max.z()) + " mm); check the registration"};
}

} // namespace incise::scenarios
