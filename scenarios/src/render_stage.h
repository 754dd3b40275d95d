// The render stage of a run, behind a small interface so the run loop does not see GL types
// and a build without rendering still links.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "incise/engine/tissue_map.h"
#include "incise/scenarios/report.h"
#include "incise/scenarios/scenario.h"

namespace incise::scenarios {

/// A box an instrument pushes or grasps with (a retractor's plate, forceps' jaws), world mm.
struct InstrumentBox {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity(); ///< columns, orthonormal
  Eigen::Vector3d halfExtents = Eigen::Vector3d::Ones();
};

class RenderStage {
public:
  virtual ~RenderStage() = default;
  /// The boundary to draw from now on (after a topology change): triangles, tissue, tags.
  virtual void setTopology(const engine::SurfaceMesh& surface) = 0;
  /// Draws frame @p index at time @p t with the boundary's current vertex positions (3 floats
  /// per vertex of the last setTopology mesh), the blades' poses and the instruments' boxes;
  /// queues the PNG.
  /// @param[in] strain  per-vertex strain for `color_mode: strain` (empty: tissue colours)
  virtual void frame(int index, double t, const std::vector<float>& positions, const std::vector<BladePose>& blades,
                     const std::vector<InstrumentBox>& boxes, const std::vector<float>& strain) = 0;
  /// The planned path where the tissue now carries it (world mm), drawn from the next frame on.
  virtual void setPlanLine(const std::vector<Eigen::Vector3d>& points) = 0;
  /// True when the scenario asks for strain colours.
  virtual bool wantsStrain() const = 0;
  /// Waits for the PNG writer and encodes the video; returns what the report says of
  /// rendering (frames, GL renderer, video) and adds the render timings to @p ioTiming.
  virtual RenderSection finish(TimingSection& ioTiming) = 0;
};

/// Creates the renderer of @p scenario's render section, writing frames under @p framesDir.
/// Throws InputError when rendering cannot start (missing EGL, built without rendering),
/// saying which library or package is missing.
std::unique_ptr<RenderStage> makeRenderStage(const Scenario& scenario, const std::string& framesDir);

} // namespace incise::scenarios
