// ImageBlitter: one texture, one full-screen triangle, letterboxed by the
// viewport.
#include "facestream/gpu/image_blitter.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include <fmt/format.h>

#include "facestream/core/error.h"
#include "gl_objects.h"
#include "shaders.h"

namespace facestream {

namespace {

// The fragment stage lives here rather than in src/shaders/ because it is
// four lines that only this file uses. The vertex stage is the shared
// fullscreen.vert (one triangle covering the viewport). gl_FragCoord is in
// window pixels with y up; `rect` is the viewport (x, y from the bottom, w,
// h), so uv runs 0..1 over the image. Texture row 0 holds Mat row 0, and the
// top of the window is uv.y = 1, hence the flip.
constexpr std::string_view kBlitFragment = R"glsl(
layout(binding = 0) uniform sampler2D image;
layout(location = 0) uniform vec4 rect;
layout(location = 0) out vec4 color;
void main() {
  vec2 uv = (gl_FragCoord.xy - rect.xy) / rect.zw;
  color = vec4(texture(image, vec2(uv.x, 1.0 - uv.y)).rgb, 1.0);
}
)glsl";

constexpr GLint kRectLocation = 0;  // layout(location = 0) uniform vec4 rect

// GL's initial unpack state, which every other upload in facestream assumes.
constexpr GLint kDefaultUnpackAlignment = 4;

// How glTextureSubImage2D must read a Mat's rows: GL derives the row stride
// from GL_UNPACK_ROW_LENGTH (pixels, 0 = the upload width) rounded up to
// GL_UNPACK_ALIGNMENT bytes, so pick the pair that reproduces Mat::step.
struct UnpackLayout {
  GLint alignment = 1;
  GLint row_length_px = 0;
};

std::size_t round_up(std::size_t bytes, std::size_t alignment) { return (bytes + alignment - 1) / alignment * alignment; }

// Returns false if no (alignment, row length) gives `step` (e.g. a stride of
// 485 bytes for 161 px), in which case the caller uploads a compact copy.
bool unpack_layout_for(const cv::Mat& bgr, UnpackLayout& layout) {
  const std::size_t step = bgr.step[0];
  const std::size_t row_bytes = static_cast<std::size_t>(bgr.cols) * 3;
  if (step % 3 == 0) {
    // Covers compact rows (any width, odd included) and sub-matrix views of
    // a compact parent: stride = row_length · 3 exactly with alignment 1.
    layout = {1, static_cast<GLint>(step / 3)};
    return true;
  }
  for (GLint alignment : {2, 4, 8}) {
    if (round_up(row_bytes, static_cast<std::size_t>(alignment)) == step) {
      layout = {alignment, 0};  // rows padded to a power of two, e.g. 483 → 484 bytes
      return true;
    }
  }
  return false;
}

// Parses the leading "major.minor" of GL_VERSION ("4.5 (Core Profile) Mesa
// 22.3.6", "4.6.0 NVIDIA 535.54"). Returns false if it does not start so.
bool parse_gl_version(const std::string& version, int& major, int& minor) {
  return std::sscanf(version.c_str(), "%d.%d", &major, &minor) == 2;
}

}  // namespace

LetterboxRect letterbox(int image_width, int image_height, int window_width, int window_height) {
  if (image_width < 1 || image_height < 1 || window_width < 1 || window_height < 1)
    precondition_failed("letterbox: sizes must be >= 1, got image {}x{} in window {}x{}", image_width, image_height,
                        window_width, window_height);
  const double scale = std::min(static_cast<double>(window_width) / image_width,
                                static_cast<double>(window_height) / image_height);
  // The limiting side is exactly the window's (scale · image = window up to
  // rounding); clamping guards the other side against rounding past it.
  const int width = std::clamp(static_cast<int>(std::lround(image_width * scale)), 1, window_width);
  const int height = std::clamp(static_cast<int>(std::lround(image_height * scale)), 1, window_height);
  return {(window_width - width) / 2, (window_height - height) / 2, width, height};
}

struct ImageBlitter::Impl {
  gl::Program program;
  gl::VertexArray empty_vao;  // core profile draws need a bound VAO, even attribute-less
  gl::Texture texture;
  int texture_width = 0;
  int texture_height = 0;
  cv::Mat compact;  // reused when a Mat's stride cannot be expressed to GL

  void ensure_texture(int width, int height) {
    if (texture.valid() && width == texture_width && height == texture_height) return;
    // Immutable storage cannot change size, so a new size means a new
    // texture; the old one is deleted by the owner's assignment.
    texture = gl::make_texture_2d(GL_RGB8, width, height);
    // Linear, not make_texture_2d's nearest: the image is scaled by
    // arbitrary factors and nearest would drop or double rows of the text.
    glTextureParameteri(texture.id(), GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTextureParameteri(texture.id(), GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    texture_width = width;
    texture_height = height;
  }

  void upload(const cv::Mat& bgr) {
    UnpackLayout layout;
    const cv::Mat* source = &bgr;
    if (!unpack_layout_for(bgr, layout)) {
      bgr.copyTo(compact);  // copyTo makes compact rows: stride = cols · 3
      source = &compact;
      layout = {1, 0};
    }
    glPixelStorei(GL_UNPACK_ALIGNMENT, layout.alignment);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, layout.row_length_px);
    // GL_BGR matches OpenCV's channel order, so the driver swizzles during
    // the copy and the shader samples plain rgb.
    glTextureSubImage2D(texture.id(), 0, 0, 0, source->cols, source->rows, GL_BGR, GL_UNSIGNED_BYTE, source->data);
    glPixelStorei(GL_UNPACK_ALIGNMENT, kDefaultUnpackAlignment);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
  }
};

ImageBlitter::ImageBlitter(const GlInfo& gl) : impl_(std::make_unique<Impl>()) {
  int major = 0, minor = 0;
  if (!parse_gl_version(gl.gl_version, major, minor))
    precondition_failed("ImageBlitter: GlInfo::gl_version '{}' does not start with major.minor; pass the info "
                        "of the current context",
                        gl.gl_version);
  if (major < 4 || (major == 4 && minor < 5))
    fail(ErrorCode::kGpu, "ImageBlitter needs OpenGL 4.5 (direct state access); '{}' offers '{}'", gl.gl_renderer,
         gl.gl_version);
  impl_->program = gl::make_program("image blit", {{GL_VERTEX_SHADER, shaders::fullscreen_vert},
                                                   {GL_FRAGMENT_SHADER, kBlitFragment}});
  impl_->empty_vao = gl::make_vertex_array();
  gl::check("creating the image blitter");
}

ImageBlitter::~ImageBlitter() = default;
ImageBlitter::ImageBlitter(ImageBlitter&&) noexcept = default;
ImageBlitter& ImageBlitter::operator=(ImageBlitter&&) noexcept = default;

void ImageBlitter::draw(const cv::Mat& bgr, int window_width, int window_height) {
  if (bgr.empty()) precondition_failed("ImageBlitter::draw: the image is empty");
  if (bgr.type() != CV_8UC3)
    precondition_failed("ImageBlitter::draw: the image must be CV_8UC3 (8-bit BGR), got {}",
                        cv::typeToString(bgr.type()));
  if (bgr.dims != 2) precondition_failed("ImageBlitter::draw: the image must be 2-D, got {} dimensions", bgr.dims);
  if (window_width < 1 || window_height < 1)
    precondition_failed("ImageBlitter::draw: window size must be >= 1, got {}x{}", window_width, window_height);
  Impl& s = *impl_;
  s.ensure_texture(bgr.cols, bgr.rows);
  s.upload(bgr);

  // State that would hide or alter the blit if a previous pass left it on.
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, 0);
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_STENCIL_TEST);
  glDisable(GL_SCISSOR_TEST);  // also limits the clear
  glDisable(GL_BLEND);
  glDisable(GL_CULL_FACE);
  glDisable(GL_FRAMEBUFFER_SRGB);  // the image already holds display (sRGB) values
  glColorMaski(0, GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);

  // Clear everything (not just the bars): the back buffer's content is
  // undefined after a swap, and one full clear is cheaper than four.
  constexpr std::array<GLfloat, 4> kBlack = {0.0f, 0.0f, 0.0f, 1.0f};
  glClearNamedFramebufferfv(0, GL_COLOR, 0, kBlack.data());

  const LetterboxRect rect = letterbox(bgr.cols, bgr.rows, window_width, window_height);
  const int bottom = window_height - rect.y - rect.height;  // GL's viewport y counts from the bottom
  glViewport(rect.x, bottom, rect.width, rect.height);
  glUseProgram(s.program.id());
  glProgramUniform4f(s.program.id(), kRectLocation, static_cast<float>(rect.x), static_cast<float>(bottom),
                     static_cast<float>(rect.width), static_cast<float>(rect.height));
  glBindTextureUnit(0, s.texture.id());
  glBindVertexArray(s.empty_vao.id());
  glDrawArrays(GL_TRIANGLES, 0, 3);
  gl::debug_check(fmt::format("blitting a {}x{} image into a {}x{} window", bgr.cols, bgr.rows, window_width,
                              window_height));
}

cv::Mat screenshot_bgr(const EglWindow& window) {
  const std::vector<std::uint8_t> rgb = window.screenshot_rgb();
  cv::Mat bgr(window.height(), window.width(), CV_8UC3);
  // Both are compact RGB8 rows; swap channels 0 and 2 (gpu links only
  // opencv_core, so no cvtColor).
  const std::uint8_t* in = rgb.data();
  std::uint8_t* out = bgr.ptr<std::uint8_t>(0);
  for (std::size_t i = 0; i < rgb.size(); i += 3) {
    out[i] = in[i + 2];
    out[i + 1] = in[i + 1];
    out[i + 2] = in[i];
  }
  return bgr;
}

}  // namespace facestream
