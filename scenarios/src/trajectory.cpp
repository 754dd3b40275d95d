// Keyframed blade motion: interpolation, edge sweep and reach.
#include "incise/scenarios/trajectory.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace incise::scenarios {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr std::size_t kMaxQuads = 10'000'000;

// Index k of the keyframe interval [times[k], times[k+1]] holding t (times.size() >= 2,
// t inside the range).
std::size_t intervalOf(const std::vector<double>& times, double t) {
  auto it = std::upper_bound(times.begin(), times.end(), t);
  std::size_t k = static_cast<std::size_t>(it - times.begin());
  k = k == 0 ? 0 : k - 1;
  return std::min(k, times.size() - 2);
}

// Tangent at keyframe k (mm/s): Catmull-Rom (p[k+1] - p[k-1]) / (t[k+1] - t[k-1]), one-sided
// at the ends, then limited per axis by Hyman's monotonicity filter: zero where the path turns
// back along that axis (or stops), and at most 3x the smaller neighbouring slope. So along every
// axis the curve stays between its keyframes: a blade never goes deeper than a keyframe says.
Eigen::Vector3d tangentAt(const std::vector<double>& times,
                          const std::vector<Eigen::Vector3d>& points, std::size_t k) {
  const std::size_t n = times.size();
  if (k == 0)
    return (points[1] - points[0]) / (times[1] - times[0]);
  if (k == n - 1)
    return (points[n - 1] - points[n - 2]) / (times[n - 1] - times[n - 2]);
  const Eigen::Vector3d left = (points[k] - points[k - 1]) / (times[k] - times[k - 1]);
  const Eigen::Vector3d right = (points[k + 1] - points[k]) / (times[k + 1] - times[k]);
  Eigen::Vector3d m = (points[k + 1] - points[k - 1]) / (times[k + 1] - times[k - 1]);
  for (int a = 0; a < 3; ++a) {
    if (left[a] * right[a] <= 0.0) {
      m[a] = 0.0;
      continue;
    }
    const double limit = 3.0 * std::min(std::abs(left[a]), std::abs(right[a]));
    m[a] = std::copysign(std::min(std::abs(m[a]), limit), m[a]);
  }
  return m;
}

} // namespace

Aabb Aabb::empty() {
  const double inf = std::numeric_limits<double>::infinity();
  Aabb box;
  box.min = Eigen::Vector3d::Constant(inf);
  box.max = Eigen::Vector3d::Constant(-inf);
  return box;
}

void Aabb::extend(const Eigen::Vector3d& p) {
  min = min.cwiseMin(p);
  max = max.cwiseMax(p);
}

void Aabb::extend(const Aabb& other) {
  if (other.isEmpty())
    return;
  extend(other.min);
  extend(other.max);
}

Aabb Aabb::inflated(double margin) const {
  if (isEmpty())
    return *this;
  Aabb box = *this;
  box.min.array() -= margin;
  box.max.array() += margin;
  return box;
}

bool Aabb::contains(const Eigen::Vector3d& p, double eps) const {
  return (p.array() >= min.array() - eps).all() && (p.array() <= max.array() + eps).all();
}

BladeEdge BladeEdge::fromLength(double lengthMm) {
  BladeEdge edge;
  edge.heel = Eigen::Vector2d(-lengthMm, 0.0);
  edge.tip = Eigen::Vector2d(0.0, 0.0);
  return edge;
}

Eigen::Vector3d interpolateTrack(const std::vector<double>& times,
                                 const std::vector<Eigen::Vector3d>& points, Interpolation mode,
                                 double t) {
  if (times.empty() || times.size() != points.size())
    throw std::invalid_argument("interpolateTrack: times and points must be non-empty and of equal size");
  if (times.size() == 1 || t <= times.front())
    return points.front();
  if (t >= times.back())
    return points.back();
  const std::size_t k = intervalOf(times, t);
  const double h = times[k + 1] - times[k];
  const double s = (t - times[k]) / h;
  if (mode == Interpolation::Linear)
    return (1.0 - s) * points[k] + s * points[k + 1];
  // Cubic Hermite basis on [0, 1]; tangents scale by the interval length.
  const double s2 = s * s, s3 = s2 * s;
  const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s;
  const double h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
  return h00 * points[k] + h10 * h * tangentAt(times, points, k) + h01 * points[k + 1] +
         h11 * h * tangentAt(times, points, k + 1);
}

Trajectory::Trajectory() : Trajectory({Keyframe{}}, Interpolation::Linear, BladeEdge{}) {}

Trajectory::Trajectory(std::vector<Keyframe> keyframes, Interpolation mode, BladeEdge edge)
    : keyframes_(std::move(keyframes)), mode_(mode), edge_(edge) {
  if (keyframes_.empty())
    throw std::invalid_argument("Trajectory: at least one keyframe is needed");
  if (!(edge_.length() > 0.0))
    throw std::invalid_argument("Trajectory: the blade edge has zero length");
  for (std::size_t k = 0; k < keyframes_.size(); ++k) {
    Keyframe& key = keyframes_[k];
    if (k > 0 && !(key.t > keyframes_[k - 1].t))
      throw std::invalid_argument("Trajectory: keyframe times must be strictly increasing");
    const double len = key.direction.norm();
    if (!(len > 1e-12))
      throw std::invalid_argument("Trajectory: zero blade direction");
    key.direction /= len;
    // Gram-Schmidt: keep the normal's part perpendicular to the direction.
    Eigen::Vector3d n = key.normal - key.normal.dot(key.direction) * key.direction;
    if (!(n.norm() > 1e-9 * std::max(1.0, key.normal.norm())))
      throw std::invalid_argument("Trajectory: blade normal parallel to its direction");
    key.normal = n.normalized();
    Eigen::Matrix3d frame;
    frame.col(0) = key.direction;
    frame.col(1) = key.normal.cross(key.direction);
    frame.col(2) = key.normal;
    Eigen::Quaterniond q(frame);
    q.normalize();
    // Keep consecutive quaternions in one hemisphere so slerp takes the short way.
    if (!rotations_.empty() && rotations_.back().dot(q) < 0.0)
      q.coeffs() = -q.coeffs();
    times_.push_back(key.t);
    tips_.push_back(key.tip);
    rotations_.push_back(q);
  }
}

Eigen::Quaterniond Trajectory::orientationAt(double t) const {
  if (times_.size() == 1 || t <= times_.front())
    return rotations_.front();
  if (t >= times_.back())
    return rotations_.back();
  const std::size_t k = intervalOf(times_, t);
  const double s = (t - times_[k]) / (times_[k + 1] - times_[k]);
  return rotations_[k].slerp(s, rotations_[k + 1]).normalized();
}

std::pair<Eigen::Vector3d, Eigen::Matrix3d> Trajectory::frameAt(double t) const {
  return {interpolateTrack(times_, tips_, mode_, t), orientationAt(t).toRotationMatrix()};
}

BladePose Trajectory::poseAt(double t) const {
  const auto [ref, frame] = frameAt(t);
  BladePose pose;
  pose.heel = ref + edge_.heel.x() * frame.col(0) + edge_.heel.y() * frame.col(1);
  pose.tip = ref + edge_.tip.x() * frame.col(0) + edge_.tip.y() * frame.col(1);
  pose.normal = frame.col(2);
  return pose;
}

void Trajectory::sweepPiece(double a, double b, double maxLength,
                            std::vector<EdgeQuad>& out) const {
  // Path length of both edge ends, estimated on a fixed fine sampling of the piece.
  constexpr int kSamples = 32;
  double heelPath = 0.0, tipPath = 0.0;
  BladePose prev = poseAt(a);
  for (int i = 1; i <= kSamples; ++i) {
    const BladePose cur = poseAt(a + (b - a) * i / kSamples);
    heelPath += (cur.heel - prev.heel).norm();
    tipPath += (cur.tip - prev.tip).norm();
    prev = cur;
  }
  const double steps = std::ceil(std::max(heelPath, tipPath) / maxLength);
  if (steps > static_cast<double>(kMaxQuads))
    throw std::length_error("Trajectory::sweep: more than 10 million quads; raise the maximum quad length");
  const int n = std::max(1, static_cast<int>(steps));

  // Halves [s0, s1] until neither chord exceeds maxLength (depth-first keeps time order).
  struct Span {
    double t0, t1;
    BladePose p0, p1;
    int depth;
  };
  std::vector<Span> stack;
  BladePose p0 = poseAt(a);
  for (int i = 1; i <= n; ++i) {
    const double s0 = a + (b - a) * (i - 1) / n;
    const double s1 = i == n ? b : a + (b - a) * i / n;
    const BladePose p1 = poseAt(s1);
    stack.push_back({s0, s1, p0, p1, 0});
    while (!stack.empty()) {
      Span span = stack.back();
      stack.pop_back();
      const bool tooLong = (span.p1.heel - span.p0.heel).norm() > maxLength ||
                           (span.p1.tip - span.p0.tip).norm() > maxLength;
      if (tooLong && span.depth < 30) {
        const double mid = 0.5 * (span.t0 + span.t1);
        const BladePose pm = poseAt(mid);
        // Second half first on the stack so the first half comes out first.
        stack.push_back({mid, span.t1, pm, span.p1, span.depth + 1});
        stack.push_back({span.t0, mid, span.p0, pm, span.depth + 1});
        continue;
      }
      if (out.size() >= kMaxQuads)
        throw std::length_error("Trajectory::sweep: more than 10 million quads; raise the maximum quad length");
      out.push_back({{span.p0.heel, span.p0.tip, span.p1.tip, span.p1.heel}, span.t0, span.t1});
    }
    p0 = p1;
  }
}

std::vector<EdgeQuad> Trajectory::sweep(double t0, double t1, double maxLengthMm) const {
  if (!(maxLengthMm > 0.0))
    throw std::invalid_argument("Trajectory::sweep: maxLengthMm must be > 0");
  if (t1 < t0)
    throw std::invalid_argument("Trajectory::sweep: t1 must not be before t0");
  std::vector<EdgeQuad> quads;
  if (t1 == t0)
    return quads;
  // Keyframes are the corners of the motion: sample them exactly.
  std::vector<double> breaks{t0};
  for (double tk : times_)
    if (tk > t0 && tk < t1)
      breaks.push_back(tk);
  breaks.push_back(t1);
  for (std::size_t i = 0; i + 1 < breaks.size(); ++i)
    sweepPiece(breaks[i], breaks[i + 1], maxLengthMm, quads);
  return quads;
}

Aabb Trajectory::reachBox() const {
  constexpr double kStep = 0.25; // mm
  Aabb box = Aabb::empty();
  const BladePose first = poseAt(startTime());
  box.extend(first.heel);
  box.extend(first.tip);
  for (const EdgeQuad& q : sweep(startTime(), endTime(), kStep))
    for (const Eigen::Vector3d& c : q.corners)
      box.extend(c);
  return box.inflated(kStep);
}

void rotationToBlade(const Eigen::Vector3d& anglesDeg, Eigen::Vector3d& direction,
                     Eigen::Vector3d& normal) {
  const Eigen::Vector3d r = anglesDeg * (kPi / 180.0);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(r.z(), Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(r.y(), Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(r.x(), Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  direction = R * Eigen::Vector3d(0, 0, -1);
  normal = R * Eigen::Vector3d(0, 1, 0);
}

} // namespace incise::scenarios
