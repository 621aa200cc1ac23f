// FaceDetector: Viola–Jones through cv::CascadeClassifier with Debian's cascades.
#include "facestream/detect/face_detector.h"

#include <algorithm>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/aam/aam_training.h"
#include "facestream/aam/landmarks.h"
#include "test_support.h"

namespace facestream {
namespace {

TEST(FaceDetector, FindsTheFaceOnAnImmImage) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  FaceDetector detector{FaceDetector::Config{}};
  const cv::Mat image = cv::imread((imm / "01-1m.jpg").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  const auto face = detector.detect_largest(image);
  ASSERT_TRUE(face.has_value());
  // 01-1m: the face spans roughly x 230..390, y 200..410 (from its .asf);
  // the box must contain the nose tip region and be face sized.
  EXPECT_TRUE(face->contains(cv::Point2f(320, 320))) << face->x << "," << face->y << " " << face->width;
  EXPECT_GT(face->width, 100.0f);
  EXPECT_LT(face->width, 400.0f);
}

// A tracker's re-detection searches only near its face: it finds the same
// face from the IMM landmarks' box, and nothing from a box elsewhere.
TEST(FaceDetector, DetectNearFindsTheTrackedFaceAndNothingFarFromIt) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  FaceDetector detector{FaceDetector::Config{}};
  const cv::Mat image = cv::imread((imm / "01-1m.jpg").string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  const auto whole = detector.detect_largest(image);
  ASSERT_TRUE(whole.has_value());
  const Landmarks lm = read_asf(imm / "01-1m.asf", image.cols, image.rows);
  const auto [x0, x1] = std::minmax_element(lm.x.begin(), lm.x.end());
  const auto [y0, y1] = std::minmax_element(lm.y.begin(), lm.y.end());
  const cv::Rect2f around(*x0, *y0, *x1 - *x0, *y1 - *y0);
  const auto near = detector.detect_near(image, around, 0.5);
  ASSERT_TRUE(near.has_value());
  EXPECT_GT((*near & *whole).area(), 0.8f * whole->area()) << "the same face as the whole-frame search";
  // A face-sized box in the image's top-left corner, well away from the face.
  EXPECT_FALSE(detector.detect_near(image, cv::Rect2f(0, 0, 120, 120), 0.3).has_value());
  EXPECT_THROW(detector.detect_near(image, around, 0.0), std::invalid_argument);
}

TEST(FaceDetector, EmptyAndBlankImagesHaveNoFace) {
  FaceDetector detector{FaceDetector::Config{}};
  EXPECT_TRUE(detector.detect(cv::Mat()).empty());
  EXPECT_TRUE(detector.detect(cv::Mat(480, 640, CV_8UC1, cv::Scalar(128))).empty());
}

TEST(FaceDetector, MissingCascadeNamesTheFile) {
  FaceDetector::Config c;
  c.cascade_path = "/nonexistent/cascade.xml";
  EXPECT_FACESTREAM_ERROR(FaceDetector{c}, ErrorCode::kIo, "/nonexistent/cascade.xml");
}

TEST(FaceDetector, NonCascadeFileIsAFormatError) {
  const auto dir = test::temp_dir("detect");
  std::ofstream(dir / "bad.xml") << "<opencv_storage></opencv_storage>\n";
  FaceDetector::Config c;
  c.cascade_path = dir / "bad.xml";
  EXPECT_FACESTREAM_ERROR(FaceDetector{c}, ErrorCode::kFormat, "bad.xml");
}

TEST(FaceDetector, ConfigRejectsOutOfRangeValues) {
  const ConfigNode node = ConfigNode::parse("detect:\n  scale_factor: 1.0\n", "test.yaml");
  EXPECT_FACESTREAM_ERROR(FaceDetector::Config::from_config(node.child("detect")), ErrorCode::kConfig, "scale_factor");
  const ConfigNode down = ConfigNode::parse("detect:\n  detect_downscale: 0\n", "test.yaml");
  EXPECT_FACESTREAM_ERROR(FaceDetector::Config::from_config(down.child("detect")), ErrorCode::kConfig, "detect_downscale");
  const ConfigNode pass = ConfigNode::parse("detect:\n  contrast_passes: [equalize, retinex]\n", "test.yaml");
  EXPECT_FACESTREAM_ERROR(FaceDetector::Config::from_config(pass.child("detect")), ErrorCode::kConfig, "retinex");
  const ConfigNode lift = ConfigNode::parse("detect:\n  lift_gamma: 1.0\n", "test.yaml");
  EXPECT_FACESTREAM_ERROR(FaceDetector::Config::from_config(lift.child("detect")), ErrorCode::kConfig, "lift_gamma");
}

// Hard light (issue 25): IMM faces with the image's right half in a deep
// shadow (x 0.03 beyond the eyes' midpoint) under a dim exposure (x 0.3).
// The shipped multi-pass detector (configs/aam.yaml's contrast_passes) must
// find and frame at least as many of them as the single equalised pass, and
// most of them (>= 7 of 8).
TEST(FaceDetector, ContrastPassesFindHalfShadowedFaces) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "aam.yaml");
  FaceDetector shipped(FaceDetector::Config::from_config(root.child("detect")));
  FaceDetector::Config single_config = shipped.config();
  single_config.contrast_passes = {FaceDetector::Config::Pass::kEqualize};
  single_config.profile_cascade_path.clear();
  FaceDetector single(single_config);
  int found_shipped = 0, found_single = 0;
  for (const char* stem : {"01-1m", "05-1m", "08-1f", "12-1f", "20-1m", "27-1m", "30-1f", "38-1m"}) {
    cv::Mat image = cv::imread((imm / (std::string(stem) + ".jpg")).string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(image.empty()) << stem;
    const Landmarks truth = read_asf(imm / (std::string(stem) + ".asf"), image.cols, image.rows);
    const float nose = truth.x[imm::kLeftEyeOuterCorner] * 0.5f + truth.x[imm::kRightEyeOuterCorner] * 0.5f;
    for (int y = 0; y < image.rows; ++y)
      for (int x = 0; x < image.cols; ++x)
        image.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(image.at<std::uint8_t>(y, x) * (x > nose ? 0.03 : 0.3));
    const auto framed = [&](FaceDetector& d) {
      const auto boxes = d.detect(image);
      return std::any_of(boxes.begin(), boxes.end(), [&](const cv::Rect2f& b) { return detection_matches_shape(b, truth); });
    };
    found_shipped += framed(shipped) ? 1 : 0;
    found_single += framed(single) ? 1 : 0;
  }
  std::printf("half-shadowed IMM faces framed: %d of 8 (shipped passes), %d of 8 (equalize only)\n", found_shipped, found_single);
  EXPECT_GE(found_shipped, found_single);
  EXPECT_GE(found_shipped, 7);
}

}  // namespace
}  // namespace facestream
