// EGL display and context opened through a run-time loaded libEGL, and the GL entry points
// this module uses, fetched with eglGetProcAddress. Nothing here links against EGL or GL.
#pragma once

#define EGL_EGL_PROTOTYPES 0
#define EGL_NO_X11 1
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/glcorearb.h>

#include <string>

#include "incise/render/renderer.h"

namespace incise::render::detail {

// X-macro list of the GL functions used: (type, name).
#define INCISE_GL_FUNCTIONS(X)                                                                   \
  X(PFNGLGETSTRINGPROC, glGetString)                                                             \
  X(PFNGLGETINTEGERVPROC, glGetIntegerv)                                                         \
  X(PFNGLGETERRORPROC, glGetError)                                                               \
  X(PFNGLVIEWPORTPROC, glViewport)                                                               \
  X(PFNGLCLEARCOLORPROC, glClearColor)                                                           \
  X(PFNGLCLEARPROC, glClear)                                                                     \
  X(PFNGLENABLEPROC, glEnable)                                                                   \
  X(PFNGLDISABLEPROC, glDisable)                                                                 \
  X(PFNGLDEPTHFUNCPROC, glDepthFunc)                                                             \
  X(PFNGLDEPTHMASKPROC, glDepthMask)                                                             \
  X(PFNGLREADPIXELSPROC, glReadPixels)                                                           \
  X(PFNGLPIXELSTOREIPROC, glPixelStorei)                                                         \
  X(PFNGLFINISHPROC, glFinish)                                                                   \
  X(PFNGLDRAWELEMENTSPROC, glDrawElements)                                                       \
  X(PFNGLDRAWARRAYSPROC, glDrawArrays)                                                           \
  X(PFNGLGENBUFFERSPROC, glGenBuffers)                                                           \
  X(PFNGLDELETEBUFFERSPROC, glDeleteBuffers)                                                     \
  X(PFNGLBINDBUFFERPROC, glBindBuffer)                                                           \
  X(PFNGLBUFFERDATAPROC, glBufferData)                                                           \
  X(PFNGLGENVERTEXARRAYSPROC, glGenVertexArrays)                                                 \
  X(PFNGLDELETEVERTEXARRAYSPROC, glDeleteVertexArrays)                                           \
  X(PFNGLBINDVERTEXARRAYPROC, glBindVertexArray)                                                 \
  X(PFNGLVERTEXATTRIBPOINTERPROC, glVertexAttribPointer)                                         \
  X(PFNGLENABLEVERTEXATTRIBARRAYPROC, glEnableVertexAttribArray)                                 \
  X(PFNGLDISABLEVERTEXATTRIBARRAYPROC, glDisableVertexAttribArray)                               \
  X(PFNGLVERTEXATTRIB1FPROC, glVertexAttrib1f)                                                   \
  X(PFNGLCREATESHADERPROC, glCreateShader)                                                       \
  X(PFNGLSHADERSOURCEPROC, glShaderSource)                                                       \
  X(PFNGLCOMPILESHADERPROC, glCompileShader)                                                     \
  X(PFNGLGETSHADERIVPROC, glGetShaderiv)                                                         \
  X(PFNGLGETSHADERINFOLOGPROC, glGetShaderInfoLog)                                               \
  X(PFNGLDELETESHADERPROC, glDeleteShader)                                                       \
  X(PFNGLCREATEPROGRAMPROC, glCreateProgram)                                                     \
  X(PFNGLATTACHSHADERPROC, glAttachShader)                                                       \
  X(PFNGLBINDATTRIBLOCATIONPROC, glBindAttribLocation)                                           \
  X(PFNGLLINKPROGRAMPROC, glLinkProgram)                                                         \
  X(PFNGLGETPROGRAMIVPROC, glGetProgramiv)                                                       \
  X(PFNGLGETPROGRAMINFOLOGPROC, glGetProgramInfoLog)                                             \
  X(PFNGLDELETEPROGRAMPROC, glDeleteProgram)                                                     \
  X(PFNGLUSEPROGRAMPROC, glUseProgram)                                                           \
  X(PFNGLGETUNIFORMLOCATIONPROC, glGetUniformLocation)                                           \
  X(PFNGLUNIFORM1IPROC, glUniform1i)                                                             \
  X(PFNGLUNIFORM2FPROC, glUniform2f)                                                             \
  X(PFNGLUNIFORM3FPROC, glUniform3f)                                                             \
  X(PFNGLUNIFORMMATRIX4FVPROC, glUniformMatrix4fv)                                               \
  X(PFNGLGENFRAMEBUFFERSPROC, glGenFramebuffers)                                                 \
  X(PFNGLDELETEFRAMEBUFFERSPROC, glDeleteFramebuffers)                                           \
  X(PFNGLBINDFRAMEBUFFERPROC, glBindFramebuffer)                                                 \
  X(PFNGLFRAMEBUFFERRENDERBUFFERPROC, glFramebufferRenderbuffer)                                 \
  X(PFNGLCHECKFRAMEBUFFERSTATUSPROC, glCheckFramebufferStatus)                                   \
  X(PFNGLGENRENDERBUFFERSPROC, glGenRenderbuffers)                                               \
  X(PFNGLDELETERENDERBUFFERSPROC, glDeleteRenderbuffers)                                         \
  X(PFNGLBINDRENDERBUFFERPROC, glBindRenderbuffer)                                               \
  X(PFNGLRENDERBUFFERSTORAGEPROC, glRenderbufferStorage)                                         \
  X(PFNGLRENDERBUFFERSTORAGEMULTISAMPLEPROC, glRenderbufferStorageMultisample)                   \
  X(PFNGLBLITFRAMEBUFFERPROC, glBlitFramebuffer)                                                 \
  X(PFNGLREADBUFFERPROC, glReadBuffer)

/// The GL entry points, filled by EglContext.
struct Gl {
#define INCISE_GL_MEMBER(type, name) type name = nullptr;
  INCISE_GL_FUNCTIONS(INCISE_GL_MEMBER)
#undef INCISE_GL_MEMBER
};

/// One EGL display + context, current on the thread that calls makeCurrent().
class EglContext {
public:
  /// Opens the display for @p platform and creates an OpenGL 3.3 core context (else an
  /// OpenGL ES 3.0 one). Throws std::runtime_error naming the missing library or driver.
  /// @param[in] preferGles try OpenGL ES 3 first
  EglContext(EglPlatform platform, bool preferGles);
  ~EglContext();
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  /// Makes the context current on the calling thread (no-op if it already is).
  void makeCurrent();
  const Gl& gl() const { return gl_; }
  /// True for an OpenGL ES 3 context (the core-profile fallback).
  bool isGles() const { return gles_; }
  /// "surfaceless" or "device".
  const std::string& platformName() const { return platformName_; }

private:
  Gl gl_;
  EGLDisplay display_ = EGL_NO_DISPLAY;
  EGLContext context_ = EGL_NO_CONTEXT;
  bool gles_ = false;
  std::string platformName_;
};

} // namespace incise::render::detail
