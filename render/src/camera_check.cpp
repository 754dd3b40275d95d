// Camera maths (look-at + perspective, OpenGL conventions) and the camera sanity checks.
#include "incise/render/camera_check.h"

#include <cmath>
#include <limits>
#include <sstream>

#include "incise/base/error.h"

namespace incise::render {
namespace {

using Vec3 = std::array<float, 3>;

Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
float dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3 normalized(const Vec3& a) {
  const float len = std::sqrt(dot(a, a));
  return len > 0 ? Vec3{a[0] / len, a[1] / len, a[2] / len} : Vec3{0, 0, 0};
}
std::string str(const Vec3& v) {
  std::ostringstream os;
  os << "(" << v[0] << ", " << v[1] << ", " << v[2] << ")";
  return os.str();
}

} // namespace

void validateCamera(const Camera& c) {
  for (float v : {c.eye[0], c.eye[1], c.eye[2], c.target[0], c.target[1], c.target[2], c.up[0],
                  c.up[1], c.up[2], c.fovYDeg, c.nearMm, c.farMm})
    if (!std::isfinite(v))
      throw InputError("camera: a value is not finite (eye " + str(c.eye) + ", target " +
                       str(c.target) + "); give finite numbers");
  const Vec3 forward = sub(c.target, c.eye);
  if (dot(forward, forward) <= 0)
    throw InputError("camera: eye and target are the same point " + str(c.eye) +
                     "; move the eye away from the target");
  const Vec3 side = cross(normalized(forward), normalized(c.up));
  if (dot(side, side) < 1e-8f)
    throw InputError("camera.up " + str(c.up) +
                     " is parallel to the view direction (or zero); choose an up vector "
                     "across the view, e.g. (0, 0, 1) for a side view");
  if (!(c.fovYDeg > 0 && c.fovYDeg < 180))
    throw InputError("camera.fovYDeg = " + std::to_string(c.fovYDeg) +
                     " is outside (0, 180) degrees; typical values are 30..60");
  if (!(c.nearMm > 0 && c.farMm > c.nearMm))
    throw InputError("camera: nearMm = " + std::to_string(c.nearMm) +
                     ", farMm = " + std::to_string(c.farMm) + "; need 0 < nearMm < farMm");
}

std::array<float, 16> viewProjection(const Camera& c, float aspect) {
  const Vec3 f = normalized(sub(c.target, c.eye));
  const Vec3 s = normalized(cross(f, c.up));
  const Vec3 u = cross(s, f);
  // View matrix rows (s, u, -f), translation -R*eye; column-major storage.
  std::array<float, 16> view{};
  view[0] = s[0], view[4] = s[1], view[8] = s[2];
  view[1] = u[0], view[5] = u[1], view[9] = u[2];
  view[2] = -f[0], view[6] = -f[1], view[10] = -f[2];
  view[12] = -dot(s, c.eye), view[13] = -dot(u, c.eye), view[14] = dot(f, c.eye);
  view[15] = 1;
  const float t = 1.f / std::tan(c.fovYDeg * 3.14159265358979f / 360.f);
  const float n = c.nearMm, fa = c.farMm;
  std::array<float, 16> proj{};
  proj[0] = t / aspect;
  proj[5] = t;
  proj[10] = -(fa + n) / (fa - n);
  proj[11] = -1;
  proj[14] = -2 * fa * n / (fa - n);
  std::array<float, 16> m{};
  for (int col = 0; col < 4; ++col)
    for (int row = 0; row < 4; ++row) {
      float sum = 0;
      for (int k = 0; k < 4; ++k)
        sum += proj[k * 4 + row] * view[col * 4 + k];
      m[col * 4 + row] = sum;
    }
  return m;
}

void boundingBox(const float* positions, std::size_t vertexCount, std::array<float, 3>& outMin,
                 std::array<float, 3>& outMax) {
  const float inf = std::numeric_limits<float>::infinity();
  outMin = {inf, inf, inf};
  outMax = {-inf, -inf, -inf};
  for (std::size_t i = 0; i < vertexCount; ++i)
    for (int k = 0; k < 3; ++k) {
      outMin[k] = std::min(outMin[k], positions[3 * i + k]);
      outMax[k] = std::max(outMax[k], positions[3 * i + k]);
    }
}

std::vector<std::string> cameraWarnings(const Camera& camera, const std::array<float, 3>& boxMin,
                                        const std::array<float, 3>& boxMax, float aspect) {
  std::vector<std::string> warnings;
  if (!(boxMin[0] <= boxMax[0] && boxMin[1] <= boxMax[1] && boxMin[2] <= boxMax[2]))
    return warnings; // empty mesh: nothing to look at, nothing to warn about
  const std::string box = "mesh bounds " + str(boxMin) + ".." + str(boxMax) + " mm";
  bool inside = true;
  for (int k = 0; k < 3; ++k)
    inside = inside && camera.eye[k] > boxMin[k] && camera.eye[k] < boxMax[k];
  if (inside)
    warnings.push_back("camera.eye " + str(camera.eye) + " lies inside the " + box +
                       "; the frame will show the mesh from within (move the eye outside)");

  // Clip-space test of the 8 box corners: the box is invisible when all corners are beyond
  // the same frustum plane.
  const auto m = viewProjection(camera, aspect);
  int outside[6] = {0, 0, 0, 0, 0, 0};
  int behind = 0;
  for (int i = 0; i < 8; ++i) {
    const float p[3] = {(i & 1) ? boxMax[0] : boxMin[0], (i & 2) ? boxMax[1] : boxMin[1],
                        (i & 4) ? boxMax[2] : boxMin[2]};
    float c[4];
    for (int r = 0; r < 4; ++r)
      c[r] = m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r];
    outside[0] += c[0] < -c[3];
    outside[1] += c[0] > c[3];
    outside[2] += c[1] < -c[3];
    outside[3] += c[1] > c[3];
    outside[4] += c[2] < -c[3];
    outside[5] += c[2] > c[3];
    behind += c[3] <= 0;
  }
  if (behind == 8) {
    warnings.push_back("the " + box + " lie behind the camera (eye " + str(camera.eye) +
                       ", target " + str(camera.target) +
                       "); the camera looks away from the mesh: put the target on the mesh");
  } else if (outside[5] == 8) {
    warnings.push_back("the " + box + " lie beyond camera.farMm = " + std::to_string(camera.farMm) +
                       "; increase farMm");
  } else if (outside[4] == 8) {
    warnings.push_back("the " + box + " lie closer than camera.nearMm = " +
                       std::to_string(camera.nearMm) + "; decrease nearMm");
  } else if (outside[0] == 8 || outside[1] == 8 || outside[2] == 8 || outside[3] == 8) {
    warnings.push_back("the " + box + " lie outside the field of view (eye " + str(camera.eye) +
                       ", target " + str(camera.target) + ", fovYDeg " +
                       std::to_string(camera.fovYDeg) + "); aim the target at the mesh");
  }
  return warnings;
}

} // namespace incise::render
