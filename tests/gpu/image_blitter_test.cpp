// ImageBlitter: letterbox arithmetic by hand, bad input without a window,
// and real windows under a private Xvfb whose screenshots (read back from
// the X server) show where each part of the image landed.
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "facestream/gpu/egl_context.h"
#include "facestream/gpu/image_blitter.h"
#include "private_xvfb.h"
#include "test_support.h"

namespace facestream {
namespace {

// BGR, as OpenCV stores them.
const cv::Vec3b kRed(0, 0, 255), kGreen(0, 255, 0), kBlue(255, 0, 0), kGrey(128, 128, 128), kWhite(255, 255, 255),
    kBlack(0, 0, 0);

// Bilinear filtering of a uniform region returns its colour exactly, and the
// X server shows 24-bit pixels unchanged; 2 levels allow for a driver that
// rounds 8-bit → float → 8-bit differently.
constexpr int kTolerance = 2;

::testing::AssertionResult pixel_is(const cv::Mat& shot, int x, int y, const cv::Vec3b& expected) {
  const cv::Vec3b got = shot.at<cv::Vec3b>(y, x);
  for (int c = 0; c < 3; ++c)
    if (std::abs(static_cast<int>(got[c]) - static_cast<int>(expected[c])) > kTolerance)
      return ::testing::AssertionFailure() << "pixel (x " << x << ", y " << y << ") is BGR " << got << ", expected "
                                           << expected;
  return ::testing::AssertionSuccess();
}

// 160×120 with one colour per quadrant (red top-left, green top-right, blue
// bottom-left, grey bottom-right) and an 8×8 white marker in the top-left
// corner: any flip or mirror moves the marker out of the window's top-left.
cv::Mat quadrants() {
  cv::Mat image(120, 160, CV_8UC3);
  image(cv::Rect(0, 0, 80, 60)).setTo(kRed);
  image(cv::Rect(80, 0, 80, 60)).setTo(kGreen);
  image(cv::Rect(0, 60, 80, 60)).setTo(kBlue);
  image(cv::Rect(80, 60, 80, 60)).setTo(kGrey);
  image(cv::Rect(0, 0, 8, 8)).setTo(kWhite);
  return image;
}

// A smooth, asymmetric pattern for comparing upload paths pixel by pixel.
cv::Mat gradient(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(static_cast<std::uint8_t>(x), static_cast<std::uint8_t>(y * 2),
                                            static_cast<std::uint8_t>((x + y) / 2));
  return image;
}

TEST(ImageBlitter, LetterboxFitsAndCentres) {
  // Same aspect: the whole window.
  EXPECT_EQ(letterbox(160, 120, 320, 240), (LetterboxRect{0, 0, 320, 240}));
  // 200×50 (4:1) into 4:3: width-limited, scale 1.6 → 320×80, (240-80)/2 = 80 above and below.
  EXPECT_EQ(letterbox(200, 50, 320, 240), (LetterboxRect{0, 80, 320, 80}));
  // 50×200 (1:4): height-limited, scale 1.2 → 60×240, (320-60)/2 = 130 either side.
  EXPECT_EQ(letterbox(50, 200, 320, 240), (LetterboxRect{130, 0, 60, 240}));
  // 161×120: scale 320/161, height 120·320/161 = 238.5… → 239, the odd spare row below.
  EXPECT_EQ(letterbox(161, 120, 320, 240), (LetterboxRect{0, 0, 320, 239}));
  // Shrinking works the same way: 640×480 into 320×240 is scale 0.5.
  EXPECT_EQ(letterbox(640, 480, 320, 240), (LetterboxRect{0, 0, 320, 240}));
  EXPECT_THROW(letterbox(0, 10, 320, 240), std::invalid_argument);
  EXPECT_THROW(letterbox(10, 10, 320, -1), std::invalid_argument);
}

// The version check runs before any GL call, so no context is needed.
TEST(ImageBlitter, RefusesContextsOlderThan45) {
  GlInfo old;
  old.gl_renderer = "some renderer";
  old.gl_version = "3.3 (Core Profile) Mesa 22.3.6";
  EXPECT_FACESTREAM_ERROR(ImageBlitter{old}, ErrorCode::kGpu, "needs OpenGL 4.5");
  EXPECT_THROW(ImageBlitter{GlInfo{}}, std::invalid_argument);  // not a context's info
}

// Bad input is rejected before anything touches GL: a headless context is
// enough to construct the blitter.
TEST(ImageBlitter, RejectsBadInput) {
  EglContext context;
  ImageBlitter blitter(context.info());
  EXPECT_THROW(blitter.draw(cv::Mat(), 320, 240), std::invalid_argument);
  EXPECT_THROW(blitter.draw(cv::Mat(4, 4, CV_8UC1, cv::Scalar(0)), 320, 240), std::invalid_argument);
  EXPECT_THROW(blitter.draw(cv::Mat(4, 4, CV_8UC4, cv::Scalar(0)), 320, 240), std::invalid_argument);
  EXPECT_THROW(blitter.draw(cv::Mat(4, 4, CV_32FC3, cv::Scalar(0)), 320, 240), std::invalid_argument);
  EXPECT_THROW(blitter.draw(cv::Mat(4, 4, CV_8UC3, cv::Scalar(0)), 0, 240), std::invalid_argument);
  EXPECT_THROW(blitter.draw(cv::Mat(4, 4, CV_8UC3, cv::Scalar(0)), 320, 0), std::invalid_argument);
}

// A 320×240 window under a private Xvfb with a blitter on its context; the
// test is skipped, saying why, where Xvfb is not installed.
class ImageBlitterWindow : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto binary = test::find_in_path("Xvfb");
    if (!binary) GTEST_SKIP() << "Xvfb is not installed (Debian package xvfb): cannot test windows";
    server_.emplace(*binary);
    ASSERT_FALSE(server_->display().empty()) << "Xvfb did not report a display number";
    WindowOptions options;
    options.width = 320;
    options.height = 240;
    options.display = server_->display();
    window_.emplace(options);
    blitter_.emplace(window_->info());
  }

  // Draws, presents and reads the window back. Mesa's X11 swap copies the
  // finished frame to the window before it returns, and the screenshot
  // XSyncs first, so the screenshot shows this frame.
  cv::Mat show(const cv::Mat& image) {
    blitter_->draw(image, window_->width(), window_->height());
    window_->swap_buffers();
    return screenshot_bgr(*window_);
  }

  // Declared in destruction order: the blitter's GL objects go while the
  // window's context exists, the window before its X server.
  std::optional<test::PrivateXvfb> server_;
  std::optional<EglWindow> window_;
  std::optional<ImageBlitter> blitter_;
};

TEST_F(ImageBlitterWindow, ScreenshotIsBgrOfTheWindowSize) {
  const cv::Mat shot = show(quadrants());
  EXPECT_EQ(shot.type(), CV_8UC3);
  EXPECT_EQ(shot.cols, 320);
  EXPECT_EQ(shot.rows, 240);
}

// 160×120 into 320×240 is exactly 2×: each quadrant fills a 160×120 quarter
// of the window, the 8×8 marker window pixels 0..15 of the top-left corner.
TEST_F(ImageBlitterWindow, TopLeftOfTheImageIsTopLeftOfTheWindow) {
  const cv::Mat shot = show(quadrants());
  EXPECT_TRUE(pixel_is(shot, 80, 60, kRed));
  EXPECT_TRUE(pixel_is(shot, 240, 60, kGreen));
  EXPECT_TRUE(pixel_is(shot, 80, 180, kBlue));
  EXPECT_TRUE(pixel_is(shot, 240, 180, kGrey));
  // Window pixel 13 samples texel (13.5)/2 − 0.5 = 6.25, between white texels
  // 6 and 7; pixel 19 samples 9.25, between red texels 9 and 10.
  EXPECT_TRUE(pixel_is(shot, 0, 0, kWhite));
  EXPECT_TRUE(pixel_is(shot, 13, 13, kWhite));
  EXPECT_TRUE(pixel_is(shot, 19, 19, kRed));
  // The other corners have no marker.
  EXPECT_TRUE(pixel_is(shot, 319, 0, kGreen));
  EXPECT_TRUE(pixel_is(shot, 0, 239, kBlue));
  EXPECT_TRUE(pixel_is(shot, 319, 239, kGrey));
}

// 200×50 into 320×240: the image fills rows 80..159 (LetterboxFitsAndCentres),
// black above and below, left half red and right half blue.
TEST_F(ImageBlitterWindow, WideImageGetsBlackBarsTopAndBottom) {
  cv::Mat image(50, 200, CV_8UC3, kRed);
  image(cv::Rect(100, 0, 100, 50)).setTo(kBlue);
  const cv::Mat shot = show(image);
  for (int x : {0, 100, 219, 319}) {
    SCOPED_TRACE(::testing::Message() << "column " << x);
    EXPECT_TRUE(pixel_is(shot, x, 0, kBlack));
    EXPECT_TRUE(pixel_is(shot, x, 79, kBlack));
    EXPECT_TRUE(pixel_is(shot, x, 160, kBlack));
    EXPECT_TRUE(pixel_is(shot, x, 239, kBlack));
    const cv::Vec3b inside = x < 160 ? kRed : kBlue;
    EXPECT_TRUE(pixel_is(shot, x, 80, inside));
    EXPECT_TRUE(pixel_is(shot, x, 120, inside));
    EXPECT_TRUE(pixel_is(shot, x, 159, inside));
  }
}

// 50×200 into 320×240: columns 130..189, black bars left and right.
TEST_F(ImageBlitterWindow, TallImageGetsBlackBarsLeftAndRight) {
  cv::Mat image(200, 50, CV_8UC3, kGreen);
  const cv::Mat shot = show(image);
  for (int y : {0, 120, 239}) {
    SCOPED_TRACE(::testing::Message() << "row " << y);
    EXPECT_TRUE(pixel_is(shot, 129, y, kBlack));
    EXPECT_TRUE(pixel_is(shot, 130, y, kGreen));
    EXPECT_TRUE(pixel_is(shot, 189, y, kGreen));
    EXPECT_TRUE(pixel_is(shot, 190, y, kBlack));
  }
}

// 161 px rows are 483 bytes, not a multiple of GL's default 4-byte unpack
// alignment: read with alignment 4, each row would start one byte later than
// the last, so the red|blue edge would slide and the colours turn to
// stripes further down. 161×121 into 320×240: scale 240/121, 319×240 at x 0.
TEST_F(ImageBlitterWindow, OddWidthRowsStayAligned) {
  cv::Mat image(121, 161, CV_8UC3, kRed);
  image(cv::Rect(80, 0, 81, 121)).setTo(kBlue);
  image(cv::Rect(157, 117, 4, 4)).setTo(kWhite);  // bottom-right marker: the last bytes uploaded
  const cv::Mat shot = show(image);
  // The edge at texel 80 maps to window x 80·319/161 = 158.5.
  for (int y : {0, 60, 120, 180, 239}) {
    SCOPED_TRACE(::testing::Message() << "row " << y);
    EXPECT_TRUE(pixel_is(shot, 10, y, kRed));
    EXPECT_TRUE(pixel_is(shot, 156, y, kRed));
    EXPECT_TRUE(pixel_is(shot, 161, y, kBlue));
    if (y < 225) {  // below that, x 310 blends into the marker
      EXPECT_TRUE(pixel_is(shot, 310, y, kBlue));
    }
    EXPECT_TRUE(pixel_is(shot, 319, y, kBlack));  // the spare column
  }
  EXPECT_TRUE(pixel_is(shot, 316, 237, kWhite));
}

// The three upload paths give the same picture as a compact copy: a
// sub-matrix view (stride a multiple of 3 bytes: GL_UNPACK_ROW_LENGTH), rows
// padded from 483 to 484 bytes (GL_UNPACK_ALIGNMENT), and a 485-byte stride
// GL cannot express (the blitter copies).
TEST_F(ImageBlitterWindow, RowStridesMatchACompactCopy) {
  const cv::Mat parent = gradient(200, 150);
  const cv::Mat view = parent(cv::Rect(3, 5, 161, 121));
  ASSERT_FALSE(view.isContinuous());
  const cv::Mat expected = show(view.clone());

  const cv::Mat from_view = show(view);
  EXPECT_EQ(cv::norm(from_view, expected, cv::NORM_INF), 0.0);

  for (std::size_t stride : {std::size_t{484}, std::size_t{485}}) {
    SCOPED_TRACE(::testing::Message() << "stride " << stride << " bytes");
    std::vector<std::uint8_t> storage(stride * 121, 0xAB);  // padding bytes that would show if read
    cv::Mat strided(121, 161, CV_8UC3, storage.data(), stride);
    view.copyTo(strided);
    ASSERT_EQ(strided.data, storage.data());  // copyTo kept our buffer
    const cv::Mat shot = show(strided);
    EXPECT_EQ(cv::norm(shot, expected, cv::NORM_INF), 0.0);
  }
}

// Same size: new content through glTextureSubImage2D; a new size re-makes
// the texture; back to the first size works again.
TEST_F(ImageBlitterWindow, FollowsContentAndSizeChanges) {
  EXPECT_TRUE(pixel_is(show(quadrants()), 80, 60, kRed));
  EXPECT_TRUE(pixel_is(show(cv::Mat(120, 160, CV_8UC3, kGreen)), 80, 60, kGreen));
  const cv::Mat wide = show(cv::Mat(50, 200, CV_8UC3, kBlue));
  EXPECT_TRUE(pixel_is(wide, 80, 60, kBlack));
  EXPECT_TRUE(pixel_is(wide, 80, 120, kBlue));
  const cv::Mat back = show(quadrants());
  EXPECT_TRUE(pixel_is(back, 80, 60, kRed));
  EXPECT_TRUE(pixel_is(back, 240, 180, kGrey));
}

}  // namespace
}  // namespace facestream
