// Template part of raw_volume.h: building a sparse grid from a voxel functor.
#pragma once

#include <cmath>
#include <limits>

#include "incise/base/error.h"

namespace incise::volumes::detail {

template <class F>
Volume buildVolumeFromFunction(VolumeInfo info, const std::array<double, 16>& indexToWorld,
                               F&& value) {
  auto transform = makeTransform(info.source, indexToWorld, info);
  const int nx = info.dims[0], ny = info.dims[1], nz = info.dims[2];

  // Pass 1: the smallest finite value becomes the background (air for CT, 0 for most MR),
  // so that only tissue voxels are active. Non-finite voxels are counted and become air.
  double minValue = std::numeric_limits<double>::infinity();
  double maxValue = -std::numeric_limits<double>::infinity();
  std::int64_t nonFinite = 0, air = 0, count = 0;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const double v = value(i, j, k);
        ++count;
        if (!std::isfinite(v) || std::fabs(v) > std::numeric_limits<float>::max()) {
          ++nonFinite;
          continue;
        }
        if (v < minValue) minValue = v;
        if (v > maxValue) maxValue = v;
        if (v >= -1100 && v <= -900) ++air;
      }
  if (nonFinite == count) {
    minValue = 0;
    maxValue = 0;
  }
  const float background = static_cast<float>(minValue);
  info.background = background;
  info.nonFiniteVoxels = nonFinite;
  if (nonFinite > 0)
    info.warnings.push_back(std::to_string(nonFinite) +
                            " voxels are NaN or infinite; they are treated as background (" +
                            std::to_string(background) + ")");
  if (info.units.empty())
    info.units = looksLikeHounsfield(info.modality, minValue, maxValue,
                                     count > 0 ? double(air) / double(count) : 0.0)
                     ? "HU"
                     : "raw";

  // Pass 2: a serial loop with one accessor, so the tree is the same whatever the thread count.
  auto grid = openvdb::FloatGrid::create(background);
  grid->setTransform(transform);
  grid->setGridClass(openvdb::GRID_FOG_VOLUME);
  grid->setName("density");
  auto acc = grid->getAccessor();
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) {
        const double v = value(i, j, k);
        if (!std::isfinite(v) || std::fabs(v) > std::numeric_limits<float>::max()) continue;
        const float f = static_cast<float>(v);
        if (f != background) acc.setValue(openvdb::Coord(i, j, k), f);
      }
  Volume out;
  setGrid(out, grid);
  out.info = std::move(info);
  return out;
}

} // namespace incise::volumes::detail
