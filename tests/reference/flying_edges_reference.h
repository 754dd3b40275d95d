// VTK's vtkFlyingEdges3D run on exactly the lattice the mesher sees, as the peer the mesher's
// surface is checked and timed against. Only tests and benchmarks include this header; the
// engine never depends on VTK.
//
// The image is built in lattice INDEX space (origin 0, spacing 1, dims = field dims, the
// field's float values as point scalars, shared without a copy), contoured there, and the
// output points are then mapped through the field's 3x4 indexToWorld. So any shear, mirror
// or anisotropy of the field reaches both surfaces the same way, and index-space positions
// can be compared edge by edge.
//
// Inside convention: the mesher counts a sample inside when value > iso; flying edges counts
// it above when value >= contour value. The contour value is therefore the next double above
// iso: for float samples both rules then classify every sample the same way (no float lies
// between iso and that double), and the crossing points move by about 1e-13 of an edge.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include <Eigen/Core>

#include <vtkCellArray.h>
#include <vtkFlyingEdges3D.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>

#include "incise/engine/lattice_field.h"

namespace incise::reference {

/// A flying-edges surface: triangles over merged points (one point per crossed lattice edge).
struct ReferenceSurface {
  std::vector<Eigen::Vector3d> indexPoints;            ///< lattice index coordinates (as VTK wrote them, float precision)
  std::vector<Eigen::Vector3d> points;                 ///< world mm: indexToWorld * indexPoints
  std::vector<std::array<std::uint32_t, 3>> triangles; ///< point ids

  /// Total area, mm^2.
  double area() const {
    double a = 0;
    for (const auto& t : triangles)
      a += 0.5 * (points[t[1]] - points[t[0]]).cross(points[t[2]] - points[t[0]]).norm();
    return a;
  }
};

/// Maps lattice index coordinates @p ijk to world mm through a row-major 3x4 affine @p m.
inline Eigen::Vector3d indexToWorld(const std::array<double, 12>& m, const Eigen::Vector3d& ijk) {
  Eigen::Vector3d w;
  for (int r = 0; r < 3; ++r)
    w[r] = m[4 * r] * ijk.x() + m[4 * r + 1] * ijk.y() + m[4 * r + 2] * ijk.z() + m[4 * r + 3];
  return w;
}

/// A flying-edges filter set up once over a field, so that repeated contouring (benchmarks)
/// times the filter alone. The field's values must outlive the runner (they are not copied).
class FlyingEdgesRunner {
public:
  /// @param[in] field the lattice (dims >= 2 along each axis, values not null)
  /// @param[in] iso   a sample is inside when its value is above iso (volume units)
  FlyingEdgesRunner(const engine::LatticeFieldView& field, float iso) : field_(field) {
    if (!field.values || field.dims[0] < 2 || field.dims[1] < 2 || field.dims[2] < 2)
      throw std::invalid_argument("FlyingEdgesRunner: the field needs values and at least 2 samples per axis");
    const vtkIdType n = vtkIdType(field.dims[0]) * field.dims[1] * field.dims[2];
    scalars_->SetNumberOfComponents(1);
    // save = 1: VTK never frees or writes the caller's array.
    scalars_->SetArray(const_cast<float*>(field.values), n, 1);
    scalars_->SetName("field");
    image_->SetDimensions(field.dims[0], field.dims[1], field.dims[2]);
    image_->SetOrigin(0, 0, 0);
    image_->SetSpacing(1, 1, 1);
    image_->GetPointData()->SetScalars(scalars_);
    filter_->SetInputData(image_);
    filter_->SetNumberOfContours(1);
    filter_->SetValue(0, std::nextafter(double(iso), std::numeric_limits<double>::infinity()));
    filter_->ComputeNormalsOff();
    filter_->ComputeGradientsOff();
    filter_->ComputeScalarsOff();
    filter_->InterpolateAttributesOff();
  }

  /// Contours the image again (the filter is marked modified so it re-executes).
  /// @return number of output triangles
  vtkIdType run() {
    filter_->Modified();
    filter_->Update();
    return filter_->GetOutput()->GetNumberOfPolys();
  }

  /// The last run's output as index-space and world points plus triangles.
  ReferenceSurface surface() const {
    ReferenceSurface s;
    vtkPolyData* out = filter_->GetOutput();
    const vtkIdType np = out->GetNumberOfPoints();
    s.indexPoints.resize(std::size_t(np));
    s.points.resize(std::size_t(np));
    for (vtkIdType i = 0; i < np; ++i) {
      double p[3];
      out->GetPoint(i, p);
      s.indexPoints[std::size_t(i)] = Eigen::Vector3d(p[0], p[1], p[2]);
      s.points[std::size_t(i)] = indexToWorld(field_.indexToWorld, s.indexPoints[std::size_t(i)]);
    }
    vtkCellArray* polys = out->GetPolys();
    s.triangles.reserve(std::size_t(polys->GetNumberOfCells()));
    vtkIdType npts = 0;
    const vtkIdType* ids = nullptr;
    for (polys->InitTraversal(); polys->GetNextCell(npts, ids);) {
      if (npts != 3)
        throw std::runtime_error("flying edges produced a polygon that is not a triangle");
      s.triangles.push_back({std::uint32_t(ids[0]), std::uint32_t(ids[1]), std::uint32_t(ids[2])});
    }
    return s;
  }

private:
  engine::LatticeFieldView field_;
  vtkNew<vtkFloatArray> scalars_;
  vtkNew<vtkImageData> image_;
  vtkNew<vtkFlyingEdges3D> filter_;
};

/// Runs flying edges once on @p field at @p iso.
/// @param[in] field the lattice the mesher meshes
/// @param[in] iso   inside is above iso (volume units)
/// @return triangles, index-space and world points
inline ReferenceSurface flyingEdges(const engine::LatticeFieldView& field, float iso) {
  FlyingEdgesRunner runner(field, iso);
  runner.run();
  return runner.surface();
}

} // namespace incise::reference
