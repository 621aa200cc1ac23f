// ImageBlitter: shows an 8-bit BGR image (OpenCV's cv::Mat CV_8UC3) in the
// default framebuffer of the current window context, scaled to fit the
// window with its aspect ratio kept and black bars on the two free sides
// (letterboxing).
//
// Why: the live avatar display composes "camera view with landmarks | avatar
// render" side by side on the CPU, with its fps/latency text already drawn
// in, and needs one call to put that frame on screen at any window size.
//
// Inputs: a CV_8UC3 image of any size (row 0 at the top, OpenCV order; a
// sub-matrix view with a row stride is fine) and the window's size.
// Output: the window's back buffer (the caller swaps).
//
// GPU resources: one RGB8 texture of the image size, re-made only when the
// size changes (otherwise glTextureSubImage2D into it), and one program (a
// full-screen triangle that samples the texture inside the letterbox rect).
//
// Not thread-safe; use from the thread that has its context current, and
// destroy it while that context is still current.
#pragma once

#include <memory>

#include <opencv2/core/mat.hpp>

#include "facestream/gpu/egl_context.h"

namespace facestream {

/// Where an image lands in a window: window pixels, x to the right and y
/// *down* from the window's top-left corner (OpenCV's convention, so a
/// caller can map a mouse position back into the image).
struct LetterboxRect {
  int x = 0;
  int y = 0;
  int width = 0;
  int height = 0;
  bool operator==(const LetterboxRect&) const = default;
};

/// Letterbox placement of an image_width × image_height image in a
/// window_width × window_height window: the largest uniform scale that fits,
/// the scaled size rounded to whole pixels (at least 1), centred (an odd
/// spare pixel goes to the right/bottom bar).
/// Returns the rect. Throws std::invalid_argument if any size is < 1.
LetterboxRect letterbox(int image_width, int image_height, int window_width, int window_height);

class ImageBlitter {
 public:
  /// Compiles the blit program on the current context. `gl` is that
  /// context's info (EglWindow::info()): the blitter uses direct state
  /// access, so a context older than OpenGL 4.5 is refused up front rather
  /// than failing inside the first draw.
  /// Throws Error(kGpu) with the shader name and the driver's info log if
  /// the program fails to compile or link, or naming the renderer and its
  /// version if it is older than 4.5; std::invalid_argument if
  /// gl.gl_version does not start with "major.minor" (not a context's info).
  explicit ImageBlitter(const GlInfo& gl);
  ~ImageBlitter();
  ImageBlitter(ImageBlitter&&) noexcept;
  ImageBlitter& operator=(ImageBlitter&&) noexcept;
  ImageBlitter(const ImageBlitter&) = delete;
  ImageBlitter& operator=(const ImageBlitter&) = delete;

  /// Draws `bgr` into the default framebuffer (framebuffer 0) of the current
  /// context: clears the whole window_width × window_height area to black,
  /// then fills letterbox(bgr.cols, bgr.rows, window_width, window_height)
  /// with the image, bilinearly filtered (row 0 of `bgr` at the top of the
  /// window). Returns without waiting for the GPU; the caller swaps.
  ///  * bgr: CV_8UC3, not empty, BGR order; any width (odd widths and row
  ///    strides that are not a multiple of 4 are handled). Copied during the
  ///    call; the caller keeps ownership. No mipmaps: shrinking by more than
  ///    2× aliases, so compose the image near the window's size.
  ///  * window_width, window_height: the window's current client size in
  ///    pixels (WindowEvents::width/height after a resize), ≥ 1.
  /// GL state it sets and leaves set (the splat renderer sets its own state
  /// per pass, so nothing is restored): draw framebuffer 0, viewport,
  /// program, vertex array, texture unit 0; depth test, stencil test,
  /// scissor test, blending, face culling and sRGB conversion disabled;
  /// colour writes enabled. GL_UNPACK_ALIGNMENT and GL_UNPACK_ROW_LENGTH are
  /// put back to GL's defaults (4 and 0) because other uploads assume them.
  /// Throws std::invalid_argument for an empty or non-CV_8UC3 image or a
  /// window size < 1; in debug builds Error(kGpu) on a GL error.
  void draw(const cv::Mat& bgr, int window_width, int window_height);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// The window's pixels as the X server shows them (EglWindow::screenshot_rgb
/// reordered to BGR): a new CV_8UC3 image of window.height() rows ×
/// window.width() columns, row 0 at the top. For tests and recordings.
/// Throws Error(kGpu) as screenshot_rgb does.
cv::Mat screenshot_bgr(const EglWindow& window);

}  // namespace facestream
