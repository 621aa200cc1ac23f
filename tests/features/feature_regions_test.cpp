// Feature regions from landmarks, and their projection onto points.
#include "facestream/features/feature_regions.h"

#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include <gtest/gtest.h>

#include "test_support.h"

namespace facestream {
namespace {

// A hand-built IMM-58 face in a 640×480 image: eyes as 8-point ellipses at
// (260, 200) and (380, 200), brows 30 px above them, mouth ellipse at (320, 330),
// jaw a half ellipse, nose a vertical line. Paths follow facestream/aam/landmarks.h.
Landmarks synthetic_face() {
  Landmarks l;
  l.x.resize(imm::kPointCount);
  l.y.resize(imm::kPointCount);
  auto set = [&](std::size_t i, float x, float y) { l.x[i] = x; l.y[i] = y; };
  for (int i = 0; i < 13; ++i) {
    const float a = static_cast<float>(M_PI) * i / 12.0f;
    set(i, 320 - 150 * std::cos(a), 230 + 170 * std::sin(a));
  }
  auto ellipse = [&](imm::Range r, float cx, float cy, float rx, float ry, float start) {
    for (std::size_t k = 0; k < r.count; ++k) {
      const float a = start + 2.0f * static_cast<float>(M_PI) * k / r.count;
      set(r.begin + k, cx + rx * std::cos(a), cy + ry * std::sin(a));
    }
  };
  ellipse(imm::kLeftEye, 380, 200, 25, 10, 0.0f);                        // point 13 = outer corner (x = 405)
  ellipse(imm::kRightEye, 260, 200, 25, 10, static_cast<float>(M_PI));   // point 21 = outer corner (x = 235)
  for (std::size_t k = 0; k < 5; ++k) {
    set(imm::kLeftBrow.begin + k, 350 + 15.0f * k, 170 - (k == 2 ? 5.0f : 0.0f));
    set(imm::kRightBrow.begin + k, 230 + 15.0f * k, 170 - (k == 2 ? 5.0f : 0.0f));
  }
  ellipse(imm::kMouth, 320, 330, 45, 15, static_cast<float>(M_PI));      // 39 and 43 are the corners
  for (std::size_t k = 0; k < imm::kNose.count; ++k) set(imm::kNose.begin + k, 320, 210 + 8.0f * k);
  return l;
}

FeatureLabel at(const cv::Mat& labels, int x, int y) { return static_cast<FeatureLabel>(labels.at<std::uint8_t>(y, x)); }

TEST(FeatureRegions, SyntheticFaceLabelsLandWhereTheFeaturesAre) {
  const FeatureRegionConfig config;
  const FeaturePolygons polygons = feature_polygons(synthetic_face(), config);
  EXPECT_NEAR(polygons.inter_ocular_px, 170.0f, 1e-3);
  const cv::Mat labels = rasterize_feature_labels(polygons, {640, 480}, config);
  EXPECT_EQ(at(labels, 380, 200), FeatureLabel::kEyes);
  EXPECT_EQ(at(labels, 260, 200), FeatureLabel::kEyes);
  EXPECT_EQ(at(labels, 380, 168), FeatureLabel::kBrows);
  EXPECT_EQ(at(labels, 320, 330), FeatureLabel::kLips);
  EXPECT_EQ(at(labels, 320, 260), FeatureLabel::kSkin);  // nose
  EXPECT_EQ(at(labels, 200, 300), FeatureLabel::kSkin);  // cheek
  EXPECT_EQ(at(labels, 320, 90), FeatureLabel::kSkin);   // forehead, 0.6 IOD above the brows
  EXPECT_EQ(at(labels, 10, 10), FeatureLabel::kNone);
  // The margin (0.05 IOD = 8.5 px) extends the eye region beyond the contour.
  EXPECT_EQ(at(labels, 380, 216), FeatureLabel::kEyes);
  EXPECT_NE(at(labels, 380, 225), FeatureLabel::kEyes);
}

TEST(FeatureRegions, RealImmAnnotationLabelsLipsBelowEyesAndBrowsAbove) {
  const auto dir = FACESTREAM_REQUIRE_DATASET("imm");
  const FeatureRegionConfig config;
  const Landmarks l = read_asf(dir / "01-1m.asf");
  const cv::Mat labels = rasterize_feature_labels(feature_polygons(l, config), {640, 480}, config);
  cv::Moments eyes = cv::moments(labels == static_cast<int>(FeatureLabel::kEyes), true);
  cv::Moments brows = cv::moments(labels == static_cast<int>(FeatureLabel::kBrows), true);
  cv::Moments lips = cv::moments(labels == static_cast<int>(FeatureLabel::kLips), true);
  ASSERT_GT(eyes.m00, 100);
  ASSERT_GT(brows.m00, 100);
  ASSERT_GT(lips.m00, 100);
  EXPECT_LT(brows.m01 / brows.m00, eyes.m01 / eyes.m00);  // image y grows downwards
  EXPECT_GT(lips.m01 / lips.m00, eyes.m01 / eyes.m00);
}

// The raster as painted on the whole image (each region's mask the image's
// size, filled, dilated, then set): what rasterize_feature_labels did before
// it painted each region in its own window, and must still give pixel for pixel.
cv::Mat whole_image_labels(const FeaturePolygons& p, cv::Size size, const FeatureRegionConfig& config) {
  const auto mask = [&](const std::vector<std::vector<cv::Point2f>>& polygons, float margin_px) {
    cv::Mat m = cv::Mat::zeros(size, CV_8U);
    for (const auto& polygon : polygons) {
      std::vector<cv::Point> fixed;
      for (const cv::Point2f& q : polygon) fixed.emplace_back(cvRound(q.x * 256), cvRound(q.y * 256));
      const cv::Point* pts = fixed.data();
      const int count = static_cast<int>(fixed.size());
      cv::fillPoly(m, &pts, &count, 1, cv::Scalar(255), cv::LINE_8, 8);
    }
    const int r = static_cast<int>(std::lround(margin_px));
    if (r > 0) cv::dilate(m, m, cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * r + 1, 2 * r + 1}));
    return m;
  };
  const float margin = config.margin_rel_iod * p.inter_ocular_px;
  cv::Mat labels(size, CV_8U, cv::Scalar(static_cast<int>(FeatureLabel::kNone)));
  labels.setTo(static_cast<int>(FeatureLabel::kSkin), mask({p.face}, 0.0f));
  labels.setTo(static_cast<int>(FeatureLabel::kBrows), mask(p.brows, margin));
  labels.setTo(static_cast<int>(FeatureLabel::kEyes), mask(p.eyes, margin));
  labels.setTo(static_cast<int>(FeatureLabel::kLips), mask({p.lips}, margin));
  return labels;
}

// Each region is filled and dilated in a window around it only; the pixels
// are those of painting on the whole image, for real IMM annotations, the
// synthetic face, and faces pushed across every edge of the image.
TEST(FeatureRegions, WindowedPaintingEqualsPaintingTheWholeImage) {
  FeatureRegionConfig config;
  std::vector<Landmarks> faces = {synthetic_face()};
  if (has_dataset(test::data_root(), "imm")) {
    const auto dir = test::data_root().path / "imm";
    for (const char* name : {"01-1m", "02-2m", "05-3m", "10-6f"})
      if (std::filesystem::exists(dir / (std::string(name) + ".asf"))) faces.push_back(read_asf(dir / (std::string(name) + ".asf")));
  }
  const std::size_t base = faces.size();
  for (std::size_t f = 0; f < base; ++f)
    for (const cv::Point2f shift : {cv::Point2f(-300.5f, 0), cv::Point2f(290.25f, 0), cv::Point2f(0, -260.75f), cv::Point2f(0, 240)}) {
      Landmarks l = faces[f];
      for (std::size_t i = 0; i < l.size(); ++i) {
        l.x[i] += shift.x;
        l.y[i] += shift.y;
      }
      faces.push_back(l);
    }
  for (const float margin : {0.0f, 0.05f, 0.12f}) {
    config.margin_rel_iod = margin;
    for (std::size_t f = 0; f < faces.size(); ++f) {
      const FeaturePolygons p = feature_polygons(faces[f], config);
      const cv::Mat expected = whole_image_labels(p, {640, 480}, config);
      const cv::Mat got = rasterize_feature_labels(p, {640, 480}, config);
      EXPECT_EQ(cv::countNonZero(expected != got), 0) << "face " << f << ", margin " << margin;
    }
  }
}

// A 100×100 grid of points on the plane z = 0 with 1 mm spacing; the view
// sees only the even columns (a sparse index image, like a dense cloud where
// several points share a pixel), labelled eyes in its left half.
TEST(FeatureRegions, PointsTakeTheirPixelsLabelAndUnseenNeighboursInherit) {
  Surfels cloud;
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x) cloud.positions.push_back({x * 1e-3f, y * 1e-3f, 0.0f});
  // A far-away point nobody sees and that is not near anything seen.
  cloud.positions.push_back({1.0f, 1.0f, 1.0f});
  LabelledView view{cv::Mat(100, 100, CV_8U, cv::Scalar(static_cast<int>(FeatureLabel::kSkin))),
                    cv::Mat(100, 100, CV_32S, cv::Scalar(-1))};
  view.labels(cv::Rect(0, 0, 50, 100)).setTo(static_cast<int>(FeatureLabel::kEyes));
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; x += 2) view.point_index.at<std::int32_t>(y, x) = y * 100 + x;
  FeatureRegionConfig config;
  config.propagation_radius_rel_spacing = 1.5f;  // 1.5 mm: odd columns reach an even one
  const std::vector<LabelledView> views{view};
  const LabellingStats stats = label_points(cloud, views, config);
  EXPECT_EQ(stats.seen, 5000u);
  EXPECT_EQ(stats.inherited, 5000u);  // every odd column, not the far point
  EXPECT_NEAR(stats.propagation_radius_m, 1.5e-3f, 1e-6);
  EXPECT_EQ(cloud.labels[10 * 100 + 21], static_cast<std::uint8_t>(FeatureLabel::kEyes));  // odd column, left half
  EXPECT_EQ(cloud.labels[10 * 100 + 71], static_cast<std::uint8_t>(FeatureLabel::kSkin));
  EXPECT_EQ(cloud.labels.back(), static_cast<std::uint8_t>(FeatureLabel::kNone));
  EXPECT_FLOAT_EQ(cloud.weights[10 * 100 + 21], 0.5f);
  EXPECT_FLOAT_EQ(cloud.weights[10 * 100 + 71], 1.0f);
  // Column 49 is 1 mm from an eye column and a skin column: either label is right.
  EXPECT_GE(stats.feature_points(), 4900u);
  EXPECT_LE(stats.feature_points(), 5000u);
}

TEST(FeatureRegions, AFeatureSeenInAnyViewWinsOverSkin) {
  Surfels cloud;
  cloud.positions = {{0, 0, 0}, {1, 0, 0}};
  cv::Mat index(1, 2, CV_32S);
  index.at<std::int32_t>(0, 0) = 0;
  index.at<std::int32_t>(0, 1) = 1;
  const LabelledView skin{cv::Mat(1, 2, CV_8U, cv::Scalar(1)), index};
  const LabelledView lips{cv::Mat(1, 2, CV_8U, cv::Scalar(4)), index};
  const std::vector<LabelledView> views{lips, skin};
  FeatureRegionConfig config;
  label_points(cloud, views, config);
  EXPECT_EQ(cloud.labels[0], static_cast<std::uint8_t>(FeatureLabel::kLips));
}

TEST(FeatureRegions, ApplyLabelsReportsOnlyPointsWhoseWeightChanged) {
  Surfels cloud;
  cloud.positions.resize(4);
  cloud.labels = {1, 1, 2, 4};
  cloud.weights = {1.0f, 1.0f, 0.5f, 0.5f};
  const std::vector<std::uint8_t> next{1, 2, 2, 1};
  const auto changed = apply_labels(cloud, next, FeatureRegionConfig{});
  EXPECT_EQ(changed, (std::vector<std::uint32_t>{1, 3}));
  EXPECT_FLOAT_EQ(cloud.weights[1], 0.5f);
  EXPECT_FLOAT_EQ(cloud.weights[3], 1.0f);
}

TEST(FeatureRegions, BadInputIsRejected) {
  Landmarks few;
  few.x = {1, 2};
  few.y = {1, 2};
  EXPECT_THROW(feature_polygons(few, {}), std::invalid_argument);
  Surfels cloud;
  cloud.positions = {{0, 0, 0}};
  cv::Mat index(1, 1, CV_32S, cv::Scalar(7));
  const std::vector<LabelledView> views{{cv::Mat(1, 1, CV_8U, cv::Scalar(1)), index}};
  EXPECT_THROW(label_points(cloud, views, {}), std::invalid_argument);
  const ConfigNode root = ConfigNode::parse("features:\n  feature_weight: 0\n", "f.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureRegionConfig::from_config(root), ErrorCode::kConfig, "f.yaml:2: features.feature_weight: must be in (0, 1]");
}

TEST(FeatureRegions, ShippedConfigLoads) {
  // The `features:` section lives in the chain's config (its only user).
  const ConfigNode root = ConfigNode::load_file(project_config_dir() / "feature-adaptive.yaml");
  const FeatureRegionConfig c = FeatureRegionConfig::from_config(root);
  EXPECT_FLOAT_EQ(c.feature_weight, 0.5f);
}

}  // namespace
}  // namespace facestream
