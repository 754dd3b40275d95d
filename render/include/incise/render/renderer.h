// Off-screen rendering through EGL into RGB images. Takes plain arrays only.
//
// libEGL and libGL are loaded at run time (dlopen), so a program linked with this module runs
// on a machine without them as long as it never creates a Renderer. The environment variable
// INCISE_EGL_LIBRARY names another EGL library to load instead of libEGL.so.1.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace incise::render {

/// A triangle mesh to draw. positions: 3 floats per vertex (world mm); triangles: 3 indices
/// each; triangleColorId: one entry per triangle selecting a colour from the palette
/// (Renderer::setPalette; default 0 skin, 1 cut wall, 2 blade steel, 3 handle).
/// normals are optional (3 floats per vertex); when empty they are computed with creases
/// kept where the dihedral angle exceeds creaseAngleDeg.
/// The arrays are borrowed: they must stay valid during the call that receives the view.
struct MeshView {
  const float* positions = nullptr;              ///< 3 floats per vertex, mm
  std::size_t vertexCount = 0;                   ///< number of vertices
  const std::uint32_t* triangles = nullptr;      ///< 3 vertex indices per triangle
  std::size_t triangleCount = 0;                 ///< number of triangles
  const std::uint8_t* triangleColorId = nullptr; ///< palette index per triangle; null = all 0
  const float* normals = nullptr;                ///< optional unit normals, 3 floats per vertex
  const float* scalar = nullptr; ///< optional per-vertex value for the heat-map colour mode
};

/// A polyline (planned incision, trajectory), drawn on top with depth test.
struct Polyline {
  std::vector<float> points;              ///< 3 floats per point
  std::array<float, 3> color{0, 0.6f, 1}; ///< RGB 0..1
  float widthPx = 3;                      ///< line width in pixels (at least 1)
};

/// A perspective camera in world coordinates (mm).
struct Camera {
  std::array<float, 3> eye{0, -200, 150}; ///< camera position, mm
  std::array<float, 3> target{0, 0, 0};   ///< point shown at the image centre, mm
  std::array<float, 3> up{0, 0, 1};       ///< world direction shown upwards (not along the view)
  float fovYDeg = 35;                     ///< vertical field of view, degrees, (0, 180)
  float nearMm = 1, farMm = 5000;         ///< clip distances from the eye, mm, 0 < near < far
};

/// Which EGL platform the Renderer opens.
enum class EglPlatform {
  Auto, ///< a hardware EGL device if one is listed, else Mesa surfaceless, else any device
  Surfaceless, ///< EGL_PLATFORM_SURFACELESS_MESA only (llvmpipe without a GPU)
  Device,      ///< EGL_PLATFORM_DEVICE_EXT only (first hardware device, else a software one)
};

/// Fixed for a Renderer's lifetime (the framebuffer is sized from them).
struct RenderSettings {
  int width = 1280, height = 720;                       ///< pixels, 1..16384
  int samples = 4;                                      ///< MSAA samples, 0 or 1 = off
  std::array<float, 3> background{0.08f, 0.09f, 0.11f}; ///< clear colour, RGB 0..1
  std::array<float, 3> lightDir{-0.3f, -0.5f, 1.0f};    ///< towards the light, world
  float creaseAngleDeg = 40;      ///< degrees; sharper edges keep flat shading on each side
  bool heatMap = false;           ///< colour by MeshView::scalar (meshes without keep palette)
  float heatMin = 0, heatMax = 1; ///< scalar range for the heat map
  bool colorBar = true;           ///< draw the heat-map colour bar (corner)
  EglPlatform platform = EglPlatform::Auto; ///< EGL platform to open
  bool preferGles = false; ///< OpenGL ES 3 even where OpenGL 3.3 core exists (tests, embedded)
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
  /// Validates @p settings (incise::InputError), then creates the EGL context (surfaceless
  /// Mesa, else EGL device; OpenGL 3.3 core, else OpenGL ES 3) and the framebuffer (MSAA
  /// samples clamped to GL_MAX_SAMPLES). Throws std::runtime_error naming the missing library
  /// and the Debian packages that provide it.
  explicit Renderer(const RenderSettings& settings);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  /// Palette for MeshView::triangleColorId (RGB 0..1, at most 256 entries). Ids past the end
  /// are drawn light grey. Until called: 0 skin, 1 cut wall, 2 blade steel, 3 handle.
  /// Re-uploads only the colour attribute of the current mesh.
  void setPalette(const std::vector<std::array<float, 3>>& palette);

  /// Uploads the mesh topology (call again after a topology change): vertices are split where
  /// two triangles meet at more than creaseAngleDeg or differ in colour id; which edges are
  /// creases is decided here, from the positions at hand, and kept by updatePositions.
  /// Throws std::invalid_argument for a triangle index out of range.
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
  bool sameSize = false;     ///< false: the other fields are meaningless
  std::size_t differing = 0; ///< pixels whose largest channel difference exceeds tolerance
  double fraction = 1;       ///< differing / pixel count
  int maxDifference = 0;     ///< largest channel difference (0..255)
};

/// Compares @p a and @p b pixel by pixel; a pixel differs when one of its channels differs by
/// more than @p tolerance (0..255).
ImageDiff compareImages(const Image& a, const Image& b, int tolerance = 24);

/// True if libEGL can be loaded on this machine (does not create a context).
bool eglAvailable(std::string* whyNot = nullptr);

} // namespace incise::render
