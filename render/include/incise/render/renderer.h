// Off-screen rendering through EGL into RGB images. Takes plain arrays only.
//
// libEGL and libGL are loaded at run time (dlopen), so a program linked with this module runs
// on a machine without them as long as it never creates a Renderer.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace incise::render {

/// A triangle mesh to draw. positions: 3 floats per vertex (world mm); triangles: 3 indices
/// each; triangleColorId: one entry per triangle selecting a colour from Scene::palette.
/// normals are optional (3 floats per vertex); when empty they are computed with creases
/// kept where the dihedral angle exceeds creaseAngleDeg.
struct MeshView {
  const float* positions = nullptr;
  std::size_t vertexCount = 0;
  const std::uint32_t* triangles = nullptr;
  std::size_t triangleCount = 0;
  const std::uint8_t* triangleColorId = nullptr;
  const float* normals = nullptr;
  const float* scalar = nullptr;   ///< optional per-vertex value for the heat-map colour mode
};

/// A polyline (planned incision, trajectory), drawn on top with depth test.
struct Polyline {
  std::vector<float> points; ///< 3 floats per point
  std::array<float, 3> color{0, 0.6f, 1};
  float widthPx = 3;
};

struct Camera {
  std::array<float, 3> eye{0, -200, 150};
  std::array<float, 3> target{0, 0, 0};
  std::array<float, 3> up{0, 0, 1};
  float fovYDeg = 35;
  float nearMm = 1, farMm = 5000;
};

/// Which EGL platform the Renderer opens.
enum class EglPlatform {
  Auto,        ///< Mesa surfaceless first, then the EGL device platform
  Surfaceless, ///< EGL_PLATFORM_SURFACELESS_MESA only (llvmpipe without a GPU)
  Device,      ///< EGL_PLATFORM_DEVICE_EXT only (first hardware device, else a software one)
};

struct RenderSettings {
  int width = 1280, height = 720;                    ///< pixels, 1..16384
  int samples = 4;                                   ///< MSAA samples, 0 or 1 = off
  std::array<float, 3> background{0.08f, 0.09f, 0.11f};
  std::array<float, 3> lightDir{-0.3f, -0.5f, 1.0f}; ///< towards the light, world
  float creaseAngleDeg = 40;
  bool heatMap = false;                              ///< colour by MeshView::scalar
  float heatMin = 0, heatMax = 1;                    ///< scalar range for the heat map
  bool colorBar = true;                              ///< draw the heat-map colour bar (corner)
  EglPlatform platform = EglPlatform::Auto;          ///< EGL platform to open
};

/// Checks @p settings at the API boundary. Throws incise::InputError naming the field, the
/// value, the allowed range and the fix (size 0 or above 16384, negative samples, ...).
void validateSettings(const RenderSettings& settings);

/// Checks that @p camera can form a view (eye != target, up not parallel to the view
/// direction, 0 < fovYDeg < 180, 0 < nearMm < farMm). Throws incise::InputError.
void validateCamera(const Camera& camera);

/// An RGB8 image, rows top to bottom.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;
};

/// One off-screen GL context with its framebuffer. Not thread-safe; one per thread.
class Renderer {
public:
  /// Creates the EGL context (surfaceless Mesa, else EGL device). Throws std::runtime_error
  /// naming the missing library and the Debian packages that provide it.
  explicit Renderer(const RenderSettings& settings);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Palette for MeshView::triangleColorId (RGB 0..1).
  void setPalette(const std::vector<std::array<float, 3>>& palette);

  /// Uploads the mesh topology (call again after a topology change).
  void setMesh(const MeshView& mesh);
  /// Uploads new vertex positions only (same vertex count as the last setMesh). Normals are
  /// recomputed on the CPU with the crease split decided at setMesh, unless @p normals
  /// (3 floats per vertex) is given. Positions and normals are uploaded; nothing else.
  void updatePositions(const float* positions, const float* normals = nullptr);
  /// Uploads a new per-vertex heat-map scalar (same vertex count as the last setMesh).
  void updateScalar(const float* scalar);
  /// Draws the mesh, the extra meshes (instruments) and the polylines, then reads back.
  /// Same as render() followed by readBack().
  Image draw(const Camera& camera, const std::vector<MeshView>& extraMeshes = {},
             const std::vector<Polyline>& lines = {});
  /// Draws into the off-screen framebuffer without reading it back (the GL work may still be
  /// in flight when this returns). Throws incise::InputError for an invalid camera.
  void render(const Camera& camera, const std::vector<MeshView>& extraMeshes = {},
              const std::vector<Polyline>& lines = {});
  /// Resolves the multisampled buffer if any, reads it back and flips rows top to bottom.
  Image readBack();
  /// Blocks until all submitted GL work is done (glFinish); for timing.
  void finish();

  /// The settings this renderer was created with.
  const RenderSettings& settings() const;

  /// GL_RENDERER and GL_VERSION strings, for the report.
  std::string glInfo() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Writes @p image as a PNG (temporary name, then rename). Throws on I/O errors.
void writePng(const Image& image, const std::string& path);

/// Reads a PNG written by writePng (RGB or RGBA 8-bit). Throws on error.
Image readPng(const std::string& path);

/// How two images differ, for golden-image tests.
struct ImageDiff {
  bool sameSize = false;         ///< false: the other fields are meaningless
  std::size_t differing = 0;     ///< pixels whose largest channel difference exceeds tolerance
  double fraction = 1;           ///< differing / pixel count
  int maxDifference = 0;         ///< largest channel difference (0..255)
};

/// Compares @p a and @p b pixel by pixel; a pixel differs when one of its channels differs by
/// more than @p tolerance (0..255).
ImageDiff compareImages(const Image& a, const Image& b, int tolerance = 24);

/// True if libEGL can be loaded on this machine (does not create a context).
bool eglAvailable(std::string* whyNot = nullptr);

} // namespace incise::render
