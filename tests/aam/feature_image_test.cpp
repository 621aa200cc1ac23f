// Feature images: intensity, DoG (Kim et al. 2012 eq. 4), Canny, IGO.
#include "facestream/aam/feature_image.h"

#include <cmath>

#include <gtest/gtest.h>

#include "test_support.h"

namespace facestream {
namespace {

cv::Mat ramp_with_square() {
  // A left-to-right brightness ramp (a "spot light") plus a dark square.
  cv::Mat g(64, 64, CV_32F);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) g.at<float>(y, x) = 50.0f + 2.0f * x - ((x >= 24 && x < 40 && y >= 24 && y < 40) ? 40.0f : 0.0f);
  return g;
}

TEST(FeatureImage, DogCancelsALinearRamp) {
  const cv::Mat f = compute_feature_image(ramp_with_square(), FeatureVariant::kDog, FeatureConfig{});
  ASSERT_EQ(f.type(), CV_32FC1);
  // Far from the square and the border the ramp is linear: both blurs keep it, D ≈ 0.
  EXPECT_NEAR(f.at<float>(10, 32), 0.0f, 1e-2);
  // On the square's edge the band-pass responds.
  EXPECT_GT(std::abs(f.at<float>(32, 24)) + std::abs(f.at<float>(32, 23)), 1.0f);
}

// The same texture under a light that falls from 1 to 0.1 across the image:
// DoG on linear grey levels scales with the light, so the dark side's
// response is ~10x weaker; a power law first (γ = 0.3) narrows that gap to
// about 0.1^0.3 = 0.5, which is what dog_gamma is for.
TEST(FeatureImage, DogGammaEvensOutAMultiplicativeLight) {
  cv::Mat g(64, 128, CV_32F);
  for (int y = 0; y < g.rows; ++y)
    for (int x = 0; x < g.cols; ++x) {
      const float texture = 120.0f + 60.0f * ((x / 4 + y / 4) % 2);  // 4-px checkerboard
      const float light = 1.0f - 0.9f * static_cast<float>(x) / static_cast<float>(g.cols - 1);
      g.at<float>(y, x) = texture * light;
    }
  const auto bright_over_dark = [&](float gamma) {
    FeatureConfig c;
    c.dog_gamma = gamma;
    const cv::Mat f = compute_feature_image(g, FeatureVariant::kDog, c);
    const auto rms = [&](int x0) {
      double s = 0;
      for (int y = 8; y < 56; ++y)
        for (int x = x0; x < x0 + 16; ++x) s += static_cast<double>(f.at<float>(y, x)) * f.at<float>(y, x);
      return std::sqrt(s / (48.0 * 16.0));
    };
    return rms(8) / rms(104);
  };
  const double linear = bright_over_dark(1.0f), compressed = bright_over_dark(0.3f);
  EXPECT_GT(linear, 3.0);
  EXPECT_LT(compressed, 0.6 * linear);
  EXPECT_GT(compressed, 1.0);  // still darker on the dark side: γ compresses, it does not invert
}

TEST(FeatureImage, IgoIsUnitLengthOrientation) {
  const cv::Mat f = compute_feature_image(ramp_with_square(), FeatureVariant::kIgo, FeatureConfig{});
  ASSERT_EQ(f.type(), CV_32FC2);
  const cv::Vec2f v = f.at<cv::Vec2f>(10, 32);  // the ramp: gradient along +x
  EXPECT_NEAR(v[0], 1.0f, 1e-3);
  EXPECT_NEAR(v[1], 0.0f, 1e-3);
  const cv::Vec2f flat = compute_feature_image(cv::Mat(8, 8, CV_32F, cv::Scalar(7)), FeatureVariant::kIgo, FeatureConfig{})
                             .at<cv::Vec2f>(4, 4);
  EXPECT_EQ(flat[0], 0.0f);  // no gradient, no orientation
}

TEST(FeatureImage, CannyMarksTheSquareEdgesOnly) {
  FeatureConfig c;
  c.canny_blur_sigma_px = 0;
  const cv::Mat f = compute_feature_image(ramp_with_square(), FeatureVariant::kCanny, c);
  EXPECT_EQ(f.at<float>(10, 32), 0.0f);
  float edge = 0;
  for (int x = 21; x <= 26; ++x) edge = std::max(edge, f.at<float>(32, x));
  EXPECT_EQ(edge, 255.0f);
}

TEST(FeatureImage, VariantNamesRoundTrip) {
  for (FeatureVariant v : {FeatureVariant::kIntensity, FeatureVariant::kDog, FeatureVariant::kCanny, FeatureVariant::kIgo})
    EXPECT_EQ(parse_feature_variant(to_string(v)), v);
  EXPECT_FACESTREAM_ERROR(parse_feature_variant("sift"), ErrorCode::kInput, "accepted: intensity, dog, canny, igo");
  EXPECT_TRUE(compute_feature_image(cv::Mat(), FeatureVariant::kDog, FeatureConfig{}).empty());
}

TEST(FeatureConfig, RejectsBadValuesNamingTheKey) {
  const ConfigNode n = ConfigNode::parse("f:\n  canny_low: 50\n  canny_high: 40\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(n.child("f")), ErrorCode::kConfig, "canny_high");
  const ConfigNode g = ConfigNode::parse("f:\n  dog_gamma: 0\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(g.child("f")), ErrorCode::kConfig, "dog_gamma");
}

// dog_lcn's coarse-level σ (lcn_dog_coarse_sigma_px) replaces its σ at every
// level but the finest, and nothing else; 0 keeps one σ for all levels. The
// coarser level's feature image then is the one a σ-1 model computes there.
TEST(FeatureConfig, CoarseLevelsTakeDogLcnsCoarseSigma) {
  const ConfigNode n = ConfigNode::parse("f:\n  lcn_dog_sigma_px: 0.6\n  lcn_dog_coarse_sigma_px: 1.0\n", "aam.yaml");
  const FeatureConfig c = FeatureConfig::from_config(n.child("f"));
  EXPECT_EQ(c.at_level(0).lcn_dog_sigma_px, 0.6f);
  EXPECT_EQ(c.at_level(1).lcn_dog_sigma_px, 1.0f);
  EXPECT_EQ(c.at_level(2).lcn_dog_sigma_px, 1.0f);
  EXPECT_EQ(c.at_level(1).lcn_sigma_px, c.lcn_sigma_px);
  EXPECT_EQ(c.at_level(1).dog_sigma_px, c.dog_sigma_px);
  FeatureConfig one_sigma;
  one_sigma.lcn_dog_sigma_px = 1.0f;
  const cv::Mat g = ramp_with_square();
  const cv::Mat coarse = compute_feature_image(g, FeatureVariant::kDogLcn, c.at_level(1));
  EXPECT_EQ(cv::norm(coarse, compute_feature_image(g, FeatureVariant::kDogLcn, one_sigma), cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(compute_feature_image(g, FeatureVariant::kDogLcn, c.at_level(0)), coarse, cv::NORM_INF), 0.0);
  const FeatureConfig same = FeatureConfig::from_config(ConfigNode::parse("f:\n  lcn_dog_sigma_px: 0.6\n", "aam.yaml").child("f"));
  EXPECT_EQ(same.at_level(1).lcn_dog_sigma_px, 0.6f);
  const ConfigNode bad = ConfigNode::parse("f:\n  lcn_dog_coarse_sigma_px: -1\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(bad.child("f")), ErrorCode::kConfig, "lcn_dog_coarse_sigma_px");
}

}  // namespace
}  // namespace facestream
