#include "boundary.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>

namespace incise::scenarios {
namespace {

/// Lattice coordinates of a world point.
class LatticeFrame {
public:
  explicit LatticeFrame(const LatticePlacement& l) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        a_(r, c) = l.indexToWorld[std::size_t(4 * r + c)];
      t_[r] = l.indexToWorld[std::size_t(4 * r + 3)];
    }
    inverse_ = a_.inverse();
  }
  Eigen::Vector3d index(const Eigen::Vector3d& world) const { return inverse_ * (world - t_); }
  /// The world step of one lattice index along @p axis.
  Eigen::Vector3d step(int axis) const { return a_.col(axis); }

private:
  Eigen::Matrix3d a_ = Eigen::Matrix3d::Identity(), inverse_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
};

bool insideBounds(const std::array<double, 6>& b, const Eigen::Vector3d& p) {
  for (int a = 0; a < 3; ++a)
    if (!(p[a] >= b[std::size_t(a)] && p[a] <= b[std::size_t(a + 3)]))
      return false;
  return true;
}

/// The crop face a particle lies in the held band of, where the volume goes on beyond it ("x-",
/// ...), or "". The lattice's outermost tissue samples are at index 1 and dims - 2 (a border of
/// air lies outside); the band reaches @p band cells inwards from them (and out to the border);
/// the volume goes on when the point one cell further out still lies among its voxels.
std::string openFace(const LatticeFrame& frame, const LatticePlacement& l, const Eigen::Vector3d& rest,
                     double band) {
  static const char* const kNames[3][2] = {{"x-", "x+"}, {"y-", "y+"}, {"z-", "z+"}};
  const Eigen::Vector3d u = frame.index(rest);
  for (int a = 0; a < 3; ++a) {
    const bool low = u[a] < 1 + band, high = u[a] > double(l.dims[std::size_t(a)]) - 2 - band;
    if (!low && !high)
      continue;
    const Eigen::Vector3d beyond = rest + (low ? -1.0 : 1.0) * frame.step(a);
    if (insideBounds(l.volumeBounds, beyond))
      return kNames[a][low ? 0 : 1];
  }
  return "";
}

/// The label of the field's sample nearest to @p world, or -1 outside the lattice.
int labelNear(const volumes::SampledField& f, const LatticeFrame& frame, const Eigen::Vector3d& world) {
  const Eigen::Vector3d u = frame.index(world);
  std::array<long, 3> i{};
  for (int a = 0; a < 3; ++a) {
    if (!(u[a] > -0.5 && u[a] < f.dims[std::size_t(a)] - 0.5))
      return -1;
    i[std::size_t(a)] = std::lround(u[a]);
  }
  return f.labels[std::size_t(i[0] + long(f.dims[0]) * (i[1] + long(f.dims[1]) * i[2]))];
}

/// Area-weighted outward normals of the vertices of the surface's marching-cubes triangles.
std::vector<Eigen::Vector3d> vertexNormals(const engine::SurfaceMesh& s) {
  std::vector<Eigen::Vector3d> n(s.positions.size(), Eigen::Vector3d::Zero());
  for (std::size_t t = 0; t < s.triangles.size(); ++t) {
    if (s.triangleTag[t] != std::uint8_t(engine::FaceTag::Surface))
      continue;
    const auto& [a, b, c] = s.triangles[t];
    const Eigen::Vector3d w = (s.positions[b] - s.positions[a]).cross(s.positions[c] - s.positions[a]);
    for (std::uint32_t v : {a, b, c})
      n[v] += w;
  }
  return n;
}

} // namespace

std::vector<std::uint32_t> boneGapParticles(const GapProbe& probe, double gapMm, const std::vector<std::uint8_t>& taken) {
  const volumes::SampledField& f = probe.field;
  std::vector<std::uint32_t> out;
  if (f.labels.empty() || gapMm <= 0)
    return out;
  LatticePlacement placement;
  placement.indexToWorld = f.indexToWorld;
  const LatticeFrame frame(placement);
  const double step = 0.5 * f.cellSize();
  const std::vector<Eigen::Vector3d> normals = vertexNormals(probe.surface);
  for (std::size_t v = 0; v < normals.size(); ++v) {
    const std::uint32_t p = probe.surface.vertexParticle[v];
    const double len = normals[v].norm();
    if (taken[p] || !(len > 0))
      continue;
    const Eigen::Vector3d n = normals[v] / len, x = probe.surface.positions[v];
    // Leave the tissue, then look for tissue again no farther than the gap beyond the surface.
    bool left = false;
    for (double t = step; t <= gapMm + step; t += step) {
      const int label = labelNear(f, frame, x + t * n);
      if (label < 0)
        break;
      if (label == 255)
        left = true;
      else if (left) {
        out.push_back(p);
        break;
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

AnatomicalHolds anatomicalHolds(const Scenario& sc, const engine::BodyDef& body, const LatticePlacement& lattice,
                                std::vector<std::uint8_t>& taken, const GapProbe* probe) {
  AnatomicalHolds out;
  const PhysicsDef& physics = *sc.simulation.physics;
  const std::size_t np = body.particleCount();
  if (physics.anatomicalBoundary) {
    const LatticeFrame frame(lattice);
    // Half a cell at least; a band of d mm holds the samples within d - h/2 of the face layer.
    const double band = std::max(0.5, physics.cropHoldMm / lattice.cellSizeMm - 0.5);
    for (std::uint32_t p = 0; p < np; ++p) {
      if (taken[p])
        continue;
      const std::string face = openFace(frame, lattice, body.restPositions[p], band);
      if (face.empty())
        continue;
      taken[p] = 1;
      out.cropFaces.push_back(p);
      ++out.perFace[face];
    }
    std::vector<std::uint8_t> onBone(np, 0);
    for (std::size_t c = 0; c < body.cellCount(); ++c)
      if (sc.tissues[body.cellTissue[c]].rigid)
        for (std::uint32_t k = body.cellOffsets[c]; k < body.cellOffsets[c + 1]; ++k)
          onBone[body.cellParticles[k]] = 1;
    for (std::uint32_t p = 0; p < np; ++p)
      if (onBone[p] && !taken[p]) {
        taken[p] = 1;
        out.rigid.push_back(p);
      }
    if (physics.boneGapMm > 0 && probe) {
      out.boneGap = boneGapParticles(*probe, physics.boneGapMm, taken);
      for (std::uint32_t p : out.boneGap)
        taken[p] = 1;
    }
  }
  if (physics.support) {
    const double reach = 0.5 * lattice.cellSizeMm;
    for (std::uint32_t p = 0; p < np; ++p)
      if (!taken[p] && (body.restPositions[p] - physics.support->point).dot(physics.support->normal) <= reach) {
        taken[p] = 1;
        out.support.push_back(p);
      }
  }
  return out;
}

} // namespace incise::scenarios
