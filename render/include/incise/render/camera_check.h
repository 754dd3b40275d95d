// Sanity checks of a camera against the scene it is meant to show.
//
// A wrong camera does not stop a run (the frame is still rendered, perhaps empty), but the
// user should learn why the images show nothing, so these checks return warnings.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "incise/render/renderer.h"

namespace incise::render {

/// Returns human-readable warnings (empty if the camera looks fine):
/// - the eye lies inside the mesh bounding box;
/// - the mesh bounding box is entirely outside the view frustum (target behind the mesh,
///   camera looking away, near/far planes cutting the mesh off).
/// @param[in] camera  the camera (mm)
/// @param[in] boxMin  mesh bounding box minimum corner (mm)
/// @param[in] boxMax  mesh bounding box maximum corner (mm)
/// @param[in] aspect  image width / height
std::vector<std::string> cameraWarnings(const Camera& camera, const std::array<float, 3>& boxMin,
                                        const std::array<float, 3>& boxMax, float aspect);

/// Axis-aligned bounding box of @p vertexCount points (3 floats each).
/// @param[out] outMin minimum corner; +inf if there are no points
/// @param[out] outMax maximum corner; -inf if there are no points
void boundingBox(const float* positions, std::size_t vertexCount, std::array<float, 3>& outMin,
                 std::array<float, 3>& outMax);

/// Column-major 4x4 view-projection matrix (OpenGL clip space) of @p camera.
std::array<float, 16> viewProjection(const Camera& camera, float aspect);

} // namespace incise::render
