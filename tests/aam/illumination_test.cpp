// Illumination robustness of the feature images and the fit (issue 25): the
// robust variant ignores a global gain and offset, and a shading ramp across
// a real face moves its fit by little.
#include <cmath>
#include <algorithm>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "facestream/aam/aam_settings.h"
#include "facestream/aam/feature_image.h"
#include "facestream/aam/ic_aam_fitter.h"
#include "facestream/aam/illumination_eval.h"
#include "facestream/core/data_root.h"
#include "imm_subset.h"
#include "test_support.h"

namespace facestream {
namespace {

// A 96x96 face-sized patch of smooth random texture (what a face crop holds:
// structure at a few pixels' scale), grey levels ~40..200.
cv::Mat textured_patch() {
  cv::Mat noise(96, 96, CV_32F);
  cv::RNG rng(25);
  rng.fill(noise, cv::RNG::NORMAL, 0.0, 1.0);
  cv::Mat smooth;
  cv::GaussianBlur(noise, smooth, cv::Size(0, 0), 2.0);
  double lo = 0, hi = 0;
  cv::minMaxLoc(smooth, &lo, &hi);
  return (smooth - lo) * (160.0 / (hi - lo)) + 40.0;
}

double rms_difference(const cv::Mat& a, const cv::Mat& b) {
  const cv::Mat d = a - b;
  return std::sqrt(cv::mean(d.mul(d))[0]);
}
double rms(const cv::Mat& a) { return std::sqrt(cv::mean(a.mul(a))[0]); }

// A camera's exposure or gain change is a global a·I + b on the grey levels.
// dog_lcn stretches the crop to its quantiles before anything else, so it
// must give the same feature image up to the quantile estimate and
// rounding: within 2 % of the feature image's RMS for gain 0.5 and offset
// +40 (a darker, foggier exposure).
TEST(IlluminationFeatures, DogLcnIgnoresAGlobalGainAndOffset) {
  const cv::Mat g = textured_patch();
  const cv::Mat darker = g * 0.5 + 40.0;
  const FeatureConfig c;
  const cv::Mat f0 = compute_feature_image(g, FeatureVariant::kDogLcn, c);
  const cv::Mat f1 = compute_feature_image(darker, FeatureVariant::kDogLcn, c);
  ASSERT_EQ(f0.type(), CV_32FC1);
  EXPECT_LT(rms_difference(f0, f1), 0.02 * rms(f0));
  FeatureConfig lifted = c;
  lifted.lcn_gamma = 0.5f;  // the power law acts on the stretched levels, so it keeps the invariance
  EXPECT_LT(rms_difference(compute_feature_image(g, FeatureVariant::kDogLcn, lifted),
                           compute_feature_image(darker, FeatureVariant::kDogLcn, lifted)),
            0.02 * rms(compute_feature_image(g, FeatureVariant::kDogLcn, lifted)));
  // The reference: the paper's DoG on linear grey levels halves with the gain.
  const cv::Mat d0 = compute_feature_image(g, FeatureVariant::kDog, c);
  const cv::Mat d1 = compute_feature_image(darker, FeatureVariant::kDog, c);
  EXPECT_NEAR(rms(d1) / rms(d0), 0.5, 0.01);
}

// Half the patch in shadow (light x 0.15): the local contrast normalisation
// gives the shadowed half the contrast of the lit one (RMS ratio near 1),
// where eq. 4 alone passes the shadow on (ratio ~ 0.15).
TEST(IlluminationFeatures, DogLcnEvensOutAShadowedHalf) {
  cv::Mat g = textured_patch();
  for (int y = 0; y < g.rows; ++y)
    for (int x = g.cols / 2; x < g.cols; ++x) g.at<float>(y, x) *= 0.15f;
  const auto half_ratio = [&](FeatureVariant v) {
    const cv::Mat f = compute_feature_image(g, v, FeatureConfig{});
    const cv::Rect lit(8, 8, 32, 80), dark(56, 8, 32, 80);  // 8 px clear of the shadow's edge
    return rms(f(dark).clone()) / rms(f(lit).clone());
  };
  EXPECT_LT(half_ratio(FeatureVariant::kDog), 0.25);
  EXPECT_GT(half_ratio(FeatureVariant::kDogLcn), 0.7);
}

TEST(IlluminationFeatures, DistanceTransformCannyHasAGradientAwayFromEdges) {
  FeatureConfig c;
  c.canny_blur_sigma_px = 0;
  c.canny_map = CannyMap::kDistance;
  c.canny_distance_px = 6.0f;
  cv::Mat g(64, 64, CV_32F, cv::Scalar(60));
  g(cv::Rect(32, 0, 32, 64)).setTo(200);  // one vertical edge at x = 32
  const cv::Mat f = compute_feature_image(g, FeatureVariant::kCanny, c);
  // 0 on the edge, rising by 1 per pixel away from it, flat at 6 beyond.
  EXPECT_LT(std::min(f.at<float>(32, 31), f.at<float>(32, 32)), 0.5f);
  EXPECT_NEAR(f.at<float>(32, 27) - f.at<float>(32, 28), 1.0f, 0.2f);
  EXPECT_FLOAT_EQ(f.at<float>(32, 10), 6.0f);
}

// The soft Canny maps (canny_map): (1) magnitude keeps the edge's gradient
// magnitude on it, so an edge of twice the step weighs twice as much, and
// is 0 away from it; (2) falloff is 255 on the edge and 255/e at λ from it,
// still sloping well beyond λ (where the truncated distance is flat).
TEST(IlluminationFeatures, SoftCannyMapsWeighAndReachTheEdges) {
  FeatureConfig c;
  c.canny_blur_sigma_px = 0;
  const auto edge_of_step = [](float step) {
    cv::Mat g(64, 64, CV_32F, cv::Scalar(60));
    g(cv::Rect(32, 0, 32, 64)).setTo(60 + step);  // one vertical edge at x = 32
    return g;
  };
  c.canny_map = CannyMap::kMagnitude;
  const cv::Mat weak = compute_feature_image(edge_of_step(70), FeatureVariant::kCanny, c);
  const cv::Mat strong = compute_feature_image(edge_of_step(140), FeatureVariant::kCanny, c);
  double weak_max = 0, strong_max = 0;
  cv::minMaxLoc(weak, nullptr, &weak_max);
  cv::minMaxLoc(strong, nullptr, &strong_max);
  EXPECT_NEAR(strong_max / weak_max, 2.0, 0.05);
  EXPECT_FLOAT_EQ(strong.at<float>(32, 10), 0.0f);

  c.canny_map = CannyMap::kFalloff;
  c.canny_falloff_px = 4.0f;
  const cv::Mat f = compute_feature_image(edge_of_step(140), FeatureVariant::kCanny, c);
  const int edge_x = f.at<float>(32, 31) > f.at<float>(32, 32) ? 31 : 32;
  EXPECT_FLOAT_EQ(f.at<float>(32, edge_x), 255.0f);
  EXPECT_NEAR(f.at<float>(32, edge_x - 4), 255.0f / std::exp(1.0f), 2.0f);
  EXPECT_GT(f.at<float>(32, edge_x - 12) - f.at<float>(32, edge_x - 13), 0.5f);
}

TEST(IlluminationEvalConfig, RejectsBadValuesNamingTheKey) {
  const ConfigNode n = ConfigNode::parse("e:\n  close_nme: 0\n", "eval-illumination.yaml");
  EXPECT_FACESTREAM_ERROR(IlluminationEvalConfig::from_config(n.child("e")), ErrorCode::kConfig, "close_nme");
  const ConfigNode v = ConfigNode::parse("e:\n  variants: [dog, sift]\n", "eval-illumination.yaml");
  EXPECT_FACESTREAM_ERROR(IlluminationEvalConfig::from_config(v.child("e")), ErrorCode::kConfig, "sift");
  const ConfigNode h = ConfigNode::parse("e:\n  init_hypotheses: 2\n", "eval-illumination.yaml");
  EXPECT_FACESTREAM_ERROR(IlluminationEvalConfig::from_config(h.child("e")), ErrorCode::kConfig, "init_hypotheses");
  const ConfigNode f = ConfigNode::parse("f:\n  lcn_sigma_px: 0\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(f.child("f")), ErrorCode::kConfig, "lcn_sigma_px");
  const ConfigNode m = ConfigNode::parse("f:\n  canny_map: hough\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(m.child("f")), ErrorCode::kConfig, "unknown value 'hough'");
  const ConfigNode d = ConfigNode::parse("f:\n  canny_map: falloff\n  canny_distance_px: 4\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(d.child("f")), ErrorCode::kConfig, "canny_distance_px");
  const ConfigNode l = ConfigNode::parse("f:\n  canny_map: falloff\n  canny_falloff_px: 0\n", "aam.yaml");
  EXPECT_FACESTREAM_ERROR(FeatureConfig::from_config(l.child("f")), ErrorCode::kConfig, "canny_falloff_px");
  // Without canny_map, canny_distance_px > 0 still means the distance map.
  const ConfigNode old = ConfigNode::parse("f:\n  canny_distance_px: 4\n", "aam.yaml");
  EXPECT_EQ(FeatureConfig::from_config(old.child("f")).canny_map, CannyMap::kDistance);
}

// IMM-trained (58-point) and render-trained (68-point) fits are scored on
// the same 46 iBUG points: (1) a 68-point fit keeps those points as they are
// and drops the other 22; (2) a 58-point fit is mapped by the table, so the
// 68-point fit's own IMM-58 version maps back onto the same 46 points;
// (3) another point count is refused.
TEST(IlluminationEval, ImmAndIbugFitsAreScoredOnTheSamePoints) {
  Landmarks ibug;
  for (int i = 0; i < 68; ++i) ibug.x.push_back(10.0f + 3.0f * static_cast<float>(i)), ibug.y.push_back(200.0f - 2.0f * static_cast<float>(i));
  const Landmarks kept = illumination_fit_points(ibug);
  ASSERT_EQ(kept.size(), 68u);
  std::size_t finite = 0;
  for (std::size_t i = 0; i < 68; ++i)
    if (std::isfinite(kept.x[i])) {
      ++finite;
      EXPECT_EQ(kept.x[i], ibug.x[i]);
      EXPECT_EQ(kept.y[i], ibug.y[i]);
    }
  EXPECT_EQ(finite, imm_to_ibug68().size());
  const auto imm = imm58_from_ibug68([&](std::size_t i) { return cv::Point2d(ibug.x[i], ibug.y[i]); });
  Landmarks imm58;
  for (const auto& p : imm) imm58.x.push_back(static_cast<float>(p.x)), imm58.y.push_back(static_cast<float>(p.y));
  const Landmarks mapped = illumination_fit_points(imm58);
  for (std::size_t i = 0; i < 68; ++i) {
    EXPECT_EQ(std::isfinite(mapped.x[i]), std::isfinite(kept.x[i])) << "iBUG point " << i;
    if (std::isfinite(kept.x[i])) {
      EXPECT_NEAR(mapped.x[i], kept.x[i], 1e-3f) << "iBUG point " << i;
    }
  }
  Landmarks ten;
  ten.x.assign(10, 1.0f);
  ten.y.assign(10, 1.0f);
  EXPECT_THROW(illumination_fit_points(ten), std::invalid_argument);
}

// A light that falls off across the face: the right half of the image
// multiplied by a ramp down to 0.3 of the light at the far edge (a side
// window), on held-out IMM faces. The robust variant's fit must move by less
// than 0.01 of the outer-eye-corner distance on average (~1 px at IMM's
// ~95 px eye spacing); intensity is printed beside it for reference. Both
// with the shipped feature settings (configs/aam.yaml: dog_lcn's finer σ at
// the finest level, σ 1 at the coarse one).
TEST(IlluminationFit, AShadingRampMovesTheDogLcnFitByLittle) {
  const auto imm = FACESTREAM_REQUIRE_DATASET("imm");
  const FeatureConfig shipped = AamSettings::load(project_config_dir() / "aam.yaml").training.features;
  const auto train = test::load_imm(imm, 1, 16, {1, 2, 3, 4, 6});
  const auto test_images = test::load_imm(imm, 37, 40, {1});
  ASSERT_EQ(test_images.size(), 4u);
  const auto moved = [&](FeatureVariant v) {
    AamTrainingConfig c;
    c.variant = v;
    c.features = shipped;
    const IcAamFitter fitter(std::make_shared<const AamModel>(train_aam(test::as_training(train), c)), IcAamFitter::Config{});
    double sum = 0;
    for (const auto& im : test_images) {
      const auto [x0, x1] = std::minmax_element(im.truth.x.begin(), im.truth.x.end());
      const auto [y0, y1] = std::minmax_element(im.truth.y.begin(), im.truth.y.end());
      const cv::Rect2f box(*x0, *y0, *x1 - *x0, *y1 - *y0);
      cv::Mat shaded = im.gray.clone();
      const float mid = 0.5f * (*x0 + *x1);
      for (int y = 0; y < shaded.rows; ++y)
        for (int x = 0; x < shaded.cols; ++x) {
          const float t = std::clamp((static_cast<float>(x) - mid) / (*x1 - mid), 0.0f, 1.0f);
          shaded.at<std::uint8_t>(y, x) = cv::saturate_cast<std::uint8_t>(shaded.at<std::uint8_t>(y, x) * (1.0f - 0.7f * t));
        }
      const AamFitResult a = fitter.fit_from_box(im.gray, box), b = fitter.fit_from_box(shaded, box);
      EXPECT_FALSE(a.landmarks.empty());
      EXPECT_FALSE(b.landmarks.empty());
      if (a.landmarks.empty() || b.landmarks.empty()) return 1.0;
      const float iod = std::hypot(im.truth.x[imm::kLeftEyeOuterCorner] - im.truth.x[imm::kRightEyeOuterCorner],
                                   im.truth.y[imm::kLeftEyeOuterCorner] - im.truth.y[imm::kRightEyeOuterCorner]);
      sum += test::mean_error_px(a.landmarks, b.landmarks) / iod;
    }
    return sum / static_cast<double>(test_images.size());
  };
  const double robust = moved(FeatureVariant::kDogLcn), intensity = moved(FeatureVariant::kIntensity);
  std::printf("shading ramp: the fit moves by NME %.4f (dog_lcn), %.4f (intensity)\n", robust, intensity);
  EXPECT_LT(robust, 0.01);  // 0.0031 measured (σ 1 at both levels: 0.0027; intensity 0.0126)
}

}  // namespace
}  // namespace facestream
