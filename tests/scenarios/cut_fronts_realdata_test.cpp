// The cut on a real head CT (../shared/data, see its README.md): a tilted blade on a curved
// path over the top of the head, its floor inside cells, cuts the swept area inside the
// tissue. Skips when the volume is missing.
#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "incise/engine/cutter.h"
#include "incise/engine/tissue_map.h"
#include "incise/scenarios/field_view.h"
#include "incise/volumes/field.h"
#include "incise/volumes/volume.h"

using namespace incise;
using engine::SweptTriangle;
namespace fs = std::filesystem;

namespace {

/// Whether @p p is inside the closed surface @p s: crossings of the ray from p along +z
/// (triangles looked up in a grid of their xy boxes, cell 1 mm).
class Inside {
public:
  explicit Inside(const engine::SurfaceMesh& s) : s_(s) {
    for (std::uint32_t t = 0; t < s.triangles.size(); ++t) {
      Eigen::Vector3d lo = corner(t, 0), hi = lo;
      for (int k = 1; k < 3; ++k) {
        lo = lo.cwiseMin(corner(t, k));
        hi = hi.cwiseMax(corner(t, k));
      }
      for (long x = std::lround(std::floor(lo.x())); x <= std::lround(std::floor(hi.x())); ++x)
        for (long y = std::lround(std::floor(lo.y())); y <= std::lround(std::floor(hi.y())); ++y)
          grid_[{x, y}].push_back(t);
    }
  }
  bool operator()(const Eigen::Vector3d& p) const {
    const auto it = grid_.find({std::lround(std::floor(p.x())), std::lround(std::floor(p.y()))});
    if (it == grid_.end())
      return false;
    int crossings = 0;
    for (std::uint32_t t : it->second) {
      const Eigen::Vector3d a = corner(t, 0), b = corner(t, 1), c = corner(t, 2);
      const double d = (b.x() - a.x()) * (c.y() - a.y()) - (c.x() - a.x()) * (b.y() - a.y());
      if (d == 0)
        continue;
      const double u = ((b.x() - p.x()) * (c.y() - p.y()) - (c.x() - p.x()) * (b.y() - p.y())) / d;
      const double v = ((c.x() - p.x()) * (a.y() - p.y()) - (a.x() - p.x()) * (c.y() - p.y())) / d;
      const double w = 1 - u - v;
      if (u < 0 || v < 0 || w < 0)
        continue;
      crossings += u * a.z() + v * b.z() + w * c.z() > p.z();
    }
    return crossings % 2 == 1;
  }

private:
  Eigen::Vector3d corner(std::uint32_t t, int k) const { return s_.positions[s_.triangles[t][k]]; }
  const engine::SurfaceMesh& s_;
  std::map<std::pair<long, long>, std::vector<std::uint32_t>> grid_;
};

/// Area of the triangles' parts inside, from a midpoint sample per sub-triangle (each
/// triangle cut into n x n).
double areaInside(const std::vector<std::vector<SweptTriangle>>& steps, const Inside& inside, int n) {
  double area = 0;
  for (const auto& step : steps)
    for (const SweptTriangle& t : step) {
      const Eigen::Vector3d du = (t[1] - t[0]) / n, dv = (t[2] - t[0]) / n;
      const double a = 0.5 * du.cross(dv).norm();
      for (int i = 0; i < n; ++i)
        for (int j = 0; i + j < n; ++j) {
          const Eigen::Vector3d o = t[0] + double(i) * du + double(j) * dv;
          area += inside(o + (du + dv) / 3.0) ? a : 0.0;
          if (i + j + 1 < n)
            area += inside(o + (2.0 * du + 2.0 * dv) / 3.0) ? a : 0.0;
        }
    }
  return area;
}

} // namespace

TEST(CutFrontsRealData, TiltedBladeOnACurvedPathOverAHeadCtCutsTheSweptArea) {
  const std::string path = std::string(INCISE_SHARED_DATA) + "/ct-head-vtk-headsq/quarter.nhdr";
  if (!fs::exists(path))
    GTEST_SKIP() << path << " not available";
  const volumes::Volume volume = volumes::readVolume(path);
  const float iso = 500.0f; // skin (the folder's README)
  // The top of the head above the middle of the scan.
  const volumes::WorldBox bounds = volumes::worldBounds(volume);
  const volumes::SampledField voxels = volumes::sampleField(volume, {});
  const double cx = 0.5 * (bounds.min[0] + bounds.max[0]), cy = 0.5 * (bounds.min[1] + bounds.max[1]);
  double top = bounds.min[2];
  for (double z = bounds.max[2]; z > bounds.min[2]; z -= 0.25)
    if (volumes::sampleAt(voxels, {cx, cy, z}) >= iso) {
      top = z;
      break;
    }
  ASSERT_GT(top, bounds.min[2] + 20);

  volumes::FieldOptions fo;
  fo.spacingMm = 1.0;
  fo.roi = volumes::WorldBox{{cx - 22, cy - 22, top - 14}, {cx + 22, cy + 22, top + 4}};
  const volumes::SampledField field = volumes::sampleField(volume, fo);
  engine::MeshOptions mo;
  mo.iso = iso;
  engine::TissueMap map = engine::TissueMap::fromLattice(scenarios::latticeView(field), mo);
  const engine::SurfaceMesh skin = map.boundary();
  const double mass0 = map.totalMass();

  // A blade tilted 15 degrees, its tip 3.3 mm under the top, on an arc of radius 25 mm that
  // starts at 20 degrees to the x axis, 40 steps.
  std::vector<std::vector<SweptTriangle>> steps;
  const double pi = std::acos(-1.0);
  auto pathAt = [&](double s) {
    const double a = 20 * pi / 180 + s / 25.0;
    return Eigen::Vector3d(cx - 8 + 25 * std::sin(a) - 25 * std::sin(20 * pi / 180),
                           cy - 4 - 25 * std::cos(a) + 25 * std::cos(20 * pi / 180), top + 3);
  };
  const Eigen::Vector3d edge(0, std::sin(15 * pi / 180) * 6.3, -6.3);
  for (int k = 0; k < 40; ++k) {
    const Eigen::Vector3d a = pathAt(0.5 * k), b = pathAt(0.5 * (k + 1));
    steps.push_back({{a, a + edge, b + edge}, {a, b + edge, b}});
  }
  engine::Cutter cutter(map, engine::CutSettings{});
  std::size_t fronts = 0, unsupported = 0;
  for (const auto& s : steps) {
    const engine::CutChange change = cutter.cut(s);
    fronts += change.frontCells;
    unsupported += change.skippedCells;
    const engine::MapValidation v = map.validate();
    ASSERT_TRUE(v.cgalValid && v.closed && v.orbitCountsMatch && v.positiveVolumes && v.bodyMatches && v.outward)
        << (v.problems.empty() ? "" : v.problems.front());
    ASSERT_LT(v.massRelativeError, 1e-9);
  }
  EXPECT_GT(fronts, 0u);
  EXPECT_EQ(unsupported, 0u); // every cell the sheet reaches is cut to it
  EXPECT_NEAR(map.totalMass(), mass0, 1e-9 * mass0);

  const engine::SurfaceMesh s = map.boundary();
  double cutArea = 0;
  for (std::size_t t = 0; t < s.triangles.size(); ++t)
    if (s.triangleTag[t] == std::uint8_t(engine::FaceTag::CutWall)) {
      const auto& tri = s.triangles[t];
      cutArea += 0.5 * (s.positions[tri[1]] - s.positions[tri[0]]).cross(s.positions[tri[2]] - s.positions[tri[0]]).norm();
    }
  const double swept = areaInside(steps, Inside(skin), 40);
  ASSERT_GT(swept, 40.0);
  EXPECT_NEAR(cutArea, swept, 0.01 * swept);
}
