// Sampling a volume onto the dense lattice the mesher reads.
#include <algorithm>
#include <cmath>

#include <openvdb/tools/Interpolation.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "incise/base/error.h"
#include "incise/volumes/field.h"
#include "volume_grid.h"

namespace incise::volumes {

double SampledField::cellSize() const {
  double sum = 0;
  for (int c = 0; c < 3; ++c)
    sum += std::sqrt(indexToWorld[c] * indexToWorld[c] + indexToWorld[4 + c] * indexToWorld[4 + c] +
                     indexToWorld[8 + c] * indexToWorld[8 + c]);
  return sum / 3.0;
}

float sampleAt(const SampledField& field, const std::array<double, 3>& world) {
  const auto& T = field.indexToWorld;
  const auto& d = field.dims;
  if (d[0] < 2 || d[1] < 2 || d[2] < 2 || field.values.size() < std::size_t(d[0]) * d[1] * d[2])
    return field.outsideValue;
  // Lattice coordinates: the inverse of the 3x3 part (adjugate over determinant) applied to
  // world - translation.
  const double a = T[0], b = T[1], c = T[2], e = T[4], f = T[5], g = T[6], h = T[8], i = T[9],
               k = T[10];
  const double det = a * (f * k - g * i) - b * (e * k - g * h) + c * (e * i - f * h);
  if (!(std::fabs(det) > 0)) return field.outsideValue;
  const double wx = world[0] - T[3], wy = world[1] - T[7], wz = world[2] - T[11];
  const std::array<double, 3> p{
      ((f * k - g * i) * wx + (c * i - b * k) * wy + (b * g - c * f) * wz) / det,
      ((g * h - e * k) * wx + (a * k - c * h) * wy + (c * e - a * g) * wz) / det,
      ((e * i - f * h) * wx + (b * h - a * i) * wy + (a * f - b * e) * wz) / det};
  // The cell [x0, x0 + 1] x ... must lie wholly in the lattice; compared in double so that a
  // point far away (or NaN) never reaches an int conversion.
  std::array<int, 3> p0;
  std::array<double, 3> t;
  for (int axis = 0; axis < 3; ++axis) {
    if (!(p[axis] >= 0 && p[axis] < d[axis] - 1)) return field.outsideValue;
    p0[axis] = int(std::floor(p[axis]));
    t[axis] = p[axis] - p0[axis];
  }
  auto v = [&](int dx, int dy, int dz) {
    return double(field.values[std::size_t(p0[0] + dx) +
                               std::size_t(d[0]) * (std::size_t(p0[1] + dy) +
                                                    std::size_t(d[1]) * std::size_t(p0[2] + dz))]);
  };
  const double c00 = v(0, 0, 0) * (1 - t[0]) + v(1, 0, 0) * t[0];
  const double c10 = v(0, 1, 0) * (1 - t[0]) + v(1, 1, 0) * t[0];
  const double c01 = v(0, 0, 1) * (1 - t[0]) + v(1, 0, 1) * t[0];
  const double c11 = v(0, 1, 1) * (1 - t[0]) + v(1, 1, 1) * t[0];
  return float((c00 * (1 - t[1]) + c10 * t[1]) * (1 - t[2]) +
               (c01 * (1 - t[1]) + c11 * t[1]) * t[2]);
}

WorldBox worldBounds(const Volume& volume) {
  const auto& m = volume.info.indexToWorld;
  const auto& d = volume.info.dims;
  WorldBox box;
  box.min = {INFINITY, INFINITY, INFINITY};
  box.max = {-INFINITY, -INFINITY, -INFINITY};
  for (int corner = 0; corner < 8; ++corner) {
    const double idx[3] = {(corner & 1) ? d[0] - 1.0 : 0.0, (corner & 2) ? d[1] - 1.0 : 0.0,
                           (corner & 4) ? d[2] - 1.0 : 0.0};
    for (int r = 0; r < 3; ++r) {
      const double w = m[r * 4] * idx[0] + m[r * 4 + 1] * idx[1] + m[r * 4 + 2] * idx[2] + m[r * 4 + 3];
      box.min[r] = std::min(box.min[r], w);
      box.max[r] = std::max(box.max[r], w);
    }
  }
  return box;
}

SampledField sampleField(const Volume& volume, const FieldOptions& options) {
  if (!gridOf(volume)) throw InputError(volume.info.source + ": the volume has no grid");
  if (options.tissues.size() > 255)
    throw InputError("at most 255 tissue ranges are supported (got " +
                     std::to_string(options.tissues.size()) + ")");
  if (options.spacingMm && !(std::isfinite(*options.spacingMm) && *options.spacingMm > 0))
    throw InputError("field spacing must be a positive number of mm (got " +
                     std::to_string(*options.spacingMm) + ")");
  const WorldBox bounds = worldBounds(volume);
  WorldBox box = bounds;
  if (options.roi) {
    const WorldBox& r = *options.roi;
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(r.min[a]) || !std::isfinite(r.max[a]) || r.max[a] <= r.min[a])
        throw InputError("the region of interest is empty along axis " + std::to_string(a) +
                         " (min " + std::to_string(r.min[a]) + ", max " +
                         std::to_string(r.max[a]) + " mm); max must exceed min");
      box.min[a] = std::max(r.min[a], bounds.min[a]);
      box.max[a] = std::min(r.max[a], bounds.max[a]);
      if (box.max[a] < box.min[a])
        throw InputError("the region of interest does not overlap the volume along axis " +
                         std::to_string(a) + " (volume spans " + std::to_string(bounds.min[a]) +
                         " .. " + std::to_string(bounds.max[a]) + " mm)");
    }
  }

  SampledField field;
  field.outsideValue = volume.info.background;
  std::array<int, 3> lo{0, 0, 0}; // first interior voxel (voxel mode)
  const auto& M = volume.info.indexToWorld;
  if (!options.spacingMm) {
    std::array<int, 3> hi{volume.info.dims[0] - 1, volume.info.dims[1] - 1, volume.info.dims[2] - 1};
    if (options.roi) {
      // Index-space bounding box of the ROI's corners, clamped to the voxels.
      std::array<double, 3> imin{INFINITY, INFINITY, INFINITY}, imax{-INFINITY, -INFINITY, -INFINITY};
      for (int corner = 0; corner < 8; ++corner) {
        const openvdb::Vec3d w((corner & 1) ? box.max[0] : box.min[0],
                               (corner & 2) ? box.max[1] : box.min[1],
                               (corner & 4) ? box.max[2] : box.min[2]);
        const openvdb::Vec3d ijk = gridOf(volume)->transform().worldToIndex(w);
        for (int a = 0; a < 3; ++a) {
          imin[a] = std::min(imin[a], ijk[a]);
          imax[a] = std::max(imax[a], ijk[a]);
        }
      }
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::max(lo[a], int(std::ceil(imin[a] - 1e-6)));
        hi[a] = std::min(hi[a], int(std::floor(imax[a] + 1e-6)));
        if (hi[a] < lo[a])
          throw InputError("the region of interest holds no voxel centre along index axis " +
                           std::to_string(a));
      }
    }
    for (int a = 0; a < 3; ++a) field.dims[a] = hi[a] - lo[a] + 3;
    // Lattice index x maps to voxel lo - 1 + x.
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) field.indexToWorld[r * 4 + c] = M[r * 4 + c];
      field.indexToWorld[r * 4 + 3] = M[r * 4 + 3] + M[r * 4] * (lo[0] - 1) +
                                      M[r * 4 + 1] * (lo[1] - 1) + M[r * 4 + 2] * (lo[2] - 1);
    }
  } else {
    const double h = *options.spacingMm;
    for (int a = 0; a < 3; ++a) {
      const double n = std::floor((box.max[a] - box.min[a]) / h + 1e-9) + 1 + 2;
      if (n > 2e9) throw InputError("field spacing " + std::to_string(h) + " mm is far too small");
      field.dims[a] = int(n);
      field.indexToWorld[a * 4 + a] = h;
      field.indexToWorld[a * 4 + 3] = box.min[a] - h;
    }
  }
  const std::int64_t total = std::int64_t(field.dims[0]) * field.dims[1] * field.dims[2];
  if (total > options.maxSamples)
    throw InputError("the sampled field would hold " + std::to_string(field.dims[0]) + "x" +
                     std::to_string(field.dims[1]) + "x" + std::to_string(field.dims[2]) + " = " +
                     std::to_string(total) + " samples, over the limit of " +
                     std::to_string(options.maxSamples) +
                     " (FieldOptions.maxSamples); use a coarser spacing or a smaller region of "
                     "interest");
  field.values.assign(std::size_t(total), field.outsideValue);

  const int nx = field.dims[0], ny = field.dims[1], nz = field.dims[2];
  const bool voxelMode = !options.spacingMm;
  const auto& T = field.indexToWorld;
  const openvdb::FloatGrid& grid = *gridOf(volume);
  // Each sample is written by exactly one task and depends only on its position, so the
  // result is the same for any thread count.
  tbb::parallel_for(tbb::blocked_range<int>(1, nz - 1), [&](const tbb::blocked_range<int>& range) {
    auto acc = grid.getConstAccessor();
    openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor, openvdb::tools::BoxSampler>
        sampler(acc, grid.transform());
    for (int z = range.begin(); z < range.end(); ++z)
      for (int y = 1; y < ny - 1; ++y)
        for (int x = 1; x < nx - 1; ++x) {
          float v;
          if (voxelMode) {
            v = acc.getValue(openvdb::Coord(lo[0] - 1 + x, lo[1] - 1 + y, lo[2] - 1 + z));
          } else {
            const openvdb::Vec3d w(T[3] + T[0] * x, T[7] + T[5] * y, T[11] + T[10] * z);
            v = sampler.wsSample(w);
          }
          field.values[(std::size_t(z) * ny + y) * nx + x] = v;
        }
  });

  if (!options.tissues.empty()) {
    field.labels.assign(field.values.size(), 255);
    for (std::size_t s = 0; s < field.values.size(); ++s)
      for (std::size_t t = 0; t < options.tissues.size(); ++t)
        if (field.values[s] >= options.tissues[t].minValue &&
            field.values[s] <= options.tissues[t].maxValue) {
          field.labels[s] = static_cast<std::uint8_t>(t);
          break;
        }
  }
  return field;
}

} // namespace incise::volumes
