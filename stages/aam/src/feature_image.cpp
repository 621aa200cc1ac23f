// Feature images: intensity, DoG (Kim et al. 2012, eq. 4), Canny (Canny,
// IEEE TPAMI 8(6), 1986) and image-gradient orientations (Tzimiropoulos,
// Zafeiriou, Pantic, IEEE TPAMI 34(12), 2012).
#include "facestream/aam/feature_image.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "facestream/core/error.h"

namespace facestream {

std::string_view to_string(FeatureVariant v) {
  switch (v) {
    case FeatureVariant::kIntensity: return "intensity";
    case FeatureVariant::kDog: return "dog";
    case FeatureVariant::kCanny: return "canny";
    case FeatureVariant::kIgo: return "igo";
    case FeatureVariant::kDogLcn: return "dog_lcn";
  }
  return "?";
}

FeatureVariant parse_feature_variant(std::string_view name) {
  for (FeatureVariant v : {FeatureVariant::kIntensity, FeatureVariant::kDog, FeatureVariant::kCanny, FeatureVariant::kIgo,
                           FeatureVariant::kDogLcn})
    if (to_string(v) == name) return v;
  fail(ErrorCode::kInput, "unknown AAM feature variant '{}' (accepted: intensity, dog, canny, igo, dog_lcn)", name);
}

std::string_view to_string(CannyMap m) {
  switch (m) {
    case CannyMap::kBlurred: return "blurred";
    case CannyMap::kDistance: return "distance";
    case CannyMap::kMagnitude: return "magnitude";
    case CannyMap::kFalloff: return "falloff";
  }
  return "?";
}

int feature_channels(FeatureVariant v) { return v == FeatureVariant::kIgo ? 2 : 1; }

FeatureConfig FeatureConfig::from_config(const ConfigNode& f) {
  FeatureConfig c;
  f.read("dog_sigma_px", c.dog_sigma_px);
  f.read("dog_k", c.dog_k);
  f.read("dog_gamma", c.dog_gamma);
  f.read("canny_low", c.canny_low);
  f.read("canny_high", c.canny_high);
  f.read("canny_blur_sigma_px", c.canny_blur_sigma_px);
  f.read("canny_distance_px", c.canny_distance_px);
  f.read("igo_sigma_px", c.igo_sigma_px);
  // Before canny_map existed, canny_distance_px > 0 alone chose the distance map.
  c.canny_map = c.canny_distance_px > 0 ? CannyMap::kDistance : CannyMap::kBlurred;
  f.read_enum("canny_map", c.canny_map,
              {{"blurred", CannyMap::kBlurred},
               {"distance", CannyMap::kDistance},
               {"magnitude", CannyMap::kMagnitude},
               {"falloff", CannyMap::kFalloff}});
  f.read("canny_falloff_px", c.canny_falloff_px);
  f.read("lcn_gamma", c.lcn_gamma);
  f.read("lcn_dog_sigma_px", c.lcn_dog_sigma_px);
  f.read("lcn_dog_k", c.lcn_dog_k);
  f.read("lcn_dog_coarse_sigma_px", c.lcn_dog_coarse_sigma_px);
  f.read("lcn_sigma_px", c.lcn_sigma_px);
  f.read("lcn_floor", c.lcn_floor);
  f.read("lcn_clip", c.lcn_clip);
  if (!(c.dog_sigma_px > 0)) f.fail("dog_sigma_px", fmt::format("must be > 0, got {}", c.dog_sigma_px));
  if (!(c.dog_k > 1)) f.fail("dog_k", fmt::format("must be > 1, got {}", c.dog_k));
  if (!(c.dog_gamma > 0 && c.dog_gamma <= 1)) f.fail("dog_gamma", fmt::format("must be in (0, 1], got {}", c.dog_gamma));
  if (!(c.canny_low >= 0)) f.fail("canny_low", fmt::format("must be >= 0, got {}", c.canny_low));
  if (!(c.canny_high > c.canny_low))
    f.fail("canny_high", fmt::format("must be > canny_low ({}), got {}", c.canny_low, c.canny_high));
  if (!(c.canny_blur_sigma_px >= 0)) f.fail("canny_blur_sigma_px", fmt::format("must be >= 0, got {}", c.canny_blur_sigma_px));
  if (!(c.igo_sigma_px >= 0)) f.fail("igo_sigma_px", fmt::format("must be >= 0, got {}", c.igo_sigma_px));
  if (!(c.canny_distance_px >= 0 && c.canny_distance_px <= 64))
    f.fail("canny_distance_px", fmt::format("must be in [0, 64], got {}", c.canny_distance_px));
  if ((c.canny_map == CannyMap::kDistance) != (c.canny_distance_px > 0))
    f.fail("canny_distance_px", fmt::format("is {} with canny_map {}: the distance map needs it > 0, the other maps ignore it (set 0)",
                                            c.canny_distance_px, to_string(c.canny_map)));
  if (!(c.canny_falloff_px > 0 && c.canny_falloff_px <= 64))
    f.fail("canny_falloff_px", fmt::format("must be in (0, 64], got {}", c.canny_falloff_px));
  if (!(c.lcn_gamma > 0 && c.lcn_gamma <= 1)) f.fail("lcn_gamma", fmt::format("must be in (0, 1], got {}", c.lcn_gamma));
  if (!(c.lcn_dog_sigma_px > 0)) f.fail("lcn_dog_sigma_px", fmt::format("must be > 0, got {}", c.lcn_dog_sigma_px));
  if (!(c.lcn_dog_k > 1)) f.fail("lcn_dog_k", fmt::format("must be > 1, got {}", c.lcn_dog_k));
  if (!(c.lcn_dog_coarse_sigma_px >= 0))
    f.fail("lcn_dog_coarse_sigma_px", fmt::format("must be >= 0 (0 = lcn_dog_sigma_px), got {}", c.lcn_dog_coarse_sigma_px));
  if (!(c.lcn_sigma_px > 0)) f.fail("lcn_sigma_px", fmt::format("must be > 0, got {}", c.lcn_sigma_px));
  if (!(c.lcn_floor >= 0 && c.lcn_floor <= 1)) f.fail("lcn_floor", fmt::format("must be in [0, 1], got {}", c.lcn_floor));
  if (!(c.lcn_clip > 0)) f.fail("lcn_clip", fmt::format("must be > 0, got {}", c.lcn_clip));
  return c;
}

FeatureConfig FeatureConfig::at_level(int level) const {
  FeatureConfig c = *this;
  if (level > 0 && lcn_dog_coarse_sigma_px > 0) c.lcn_dog_sigma_px = lcn_dog_coarse_sigma_px;
  return c;
}

namespace {

cv::Mat gaussian(const cv::Mat& src, float sigma) {
  if (sigma <= 0) return src.clone();
  cv::Mat dst;
  // Kernel radius 3σ: the tails beyond hold < 0.3% of the mass.
  const int radius = std::max(1, static_cast<int>(std::ceil(3.0f * sigma)));
  cv::GaussianBlur(src, dst, cv::Size(2 * radius + 1, 2 * radius + 1), sigma, sigma, cv::BORDER_REPLICATE);
  return dst;
}

// Eq. 4: D = L(kσ) − L(σ).
cv::Mat difference_of_gaussians(const cv::Mat& g, float sigma, float k) {
  const cv::Mat l1 = gaussian(g, sigma);
  const cv::Mat l2 = gaussian(l1, sigma * std::sqrt(k * k - 1.0f));
  return l2 - l1;  // blurring l1 by σ√(k²−1) gives L(kσ) at a smaller kernel
}

// `gray` mapped affinely so that its 0.5 and 99.5 % quantiles land on 0 and
// `top`, clipped to [0, top]: a global gain and offset of the input leave the
// result unchanged (quantiles rather than min/max, so a few noisy or
// specular pixels do not set the range). A flat image maps to 0.
cv::Mat stretch_to_quantiles(const cv::Mat& gray, float top) {
  std::vector<float> v(gray.begin<float>(), gray.end<float>());
  const auto at = [&](double q) {
    auto it = v.begin() + static_cast<std::ptrdiff_t>(q * static_cast<double>(v.size() - 1));
    std::nth_element(v.begin(), it, v.end());
    return *it;
  };
  const float lo = at(0.005), hi = at(0.995);
  cv::Mat out;
  if (!(hi > lo)) return cv::Mat::zeros(gray.size(), CV_32FC1);
  gray.convertTo(out, CV_32F, top / (hi - lo), -lo * top / (hi - lo));
  cv::min(cv::max(out, 0.0), static_cast<double>(top), out);
  return out;
}

// The paper's DoG made to hold under hard light (issue 25): a cast or
// attached shadow multiplies the face by a small factor, which eq. 4 alone
// passes on as a weak response; dividing by the local RMS gives the dark half
// the contrast of the lit one (local contrast normalisation), and the tanh
// keeps the strong shadow edges from dominating (Tan & Triggs 2010, eq. 5-7).
cv::Mat dog_local_contrast(const cv::Mat& gray, const FeatureConfig& config) {
  cv::Mat u = stretch_to_quantiles(gray, 1.0f);
  if (config.lcn_gamma != 1.0f) cv::pow(u, config.lcn_gamma, u);
  const cv::Mat d = difference_of_gaussians(u, config.lcn_dog_sigma_px, config.lcn_dog_k);
  cv::Mat d2 = d.mul(d);
  const double global_ms = cv::mean(d2)[0];
  cv::Mat local_ms = gaussian(d2, config.lcn_sigma_px);
  const double floor_ms = config.lcn_floor * config.lcn_floor * global_ms;
  local_ms = cv::max(local_ms, floor_ms > 0 ? floor_ms : 1e-12);
  cv::Mat rms;
  cv::sqrt(local_ms, rms);
  cv::Mat out = d / rms;
  const float clip = config.lcn_clip;
  for (int r = 0; r < out.rows; ++r) {
    float* o = out.ptr<float>(r);
    for (int c = 0; c < out.cols; ++c) o[c] = clip * std::tanh(o[c] / clip);
  }
  return out;
}

// Canny's binary edges as a map with a slope (CannyMap). The binary map is
// flat almost everywhere, so the fit's steepest-descent images vanish off
// the edges; each map gives a pixel near an edge a gradient towards it.
cv::Mat canny_edge_map(const cv::Mat& gray, const FeatureConfig& config) {
  cv::Mat u8;
  gray.convertTo(u8, CV_8U);
  cv::Mat edges;
  cv::Canny(u8, edges, config.canny_low, config.canny_high, 3, true);
  const auto edge_distance = [&] {
    cv::Mat d;
    const cv::Mat not_edges = edges == 0;
    cv::distanceTransform(not_edges, d, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
    return d;
  };
  cv::Mat f;
  switch (config.canny_map) {
    case CannyMap::kBlurred: edges.convertTo(f, CV_32F); break;
    case CannyMap::kDistance:
      // 0 on an edge, rising with slope 1; flat again beyond canny_distance_px.
      f = edge_distance();
      cv::min(f, static_cast<double>(config.canny_distance_px), f);
      break;
    case CannyMap::kMagnitude: {
      // The L2 gradient magnitude Canny itself thresholds (3x3 Sobel on the
      // same 8-bit image), kept where Canny marked an edge: the blur then
      // spreads a ridge whose height says how strong the edge is.
      cv::Mat gx, gy;
      cv::Sobel(u8, gx, CV_32F, 1, 0, 3, 1.0, 0.0, cv::BORDER_REPLICATE);
      cv::Sobel(u8, gy, CV_32F, 0, 1, 3, 1.0, 0.0, cv::BORDER_REPLICATE);
      cv::magnitude(gx, gy, f);
      f.setTo(0.0f, edges == 0);
      break;
    }
    case CannyMap::kFalloff:
      // 255 on an edge, 255/e at canny_falloff_px: unlike the truncated
      // distance, every pixel keeps a (fading) slope towards its edge.
      cv::exp(edge_distance() * (-1.0 / config.canny_falloff_px), f);
      f *= 255.0f;
      break;
  }
  return gaussian(f, config.canny_blur_sigma_px);
}

}  // namespace

cv::Mat compute_feature_image(const cv::Mat& gray, FeatureVariant variant, const FeatureConfig& config) {
  if (gray.empty()) return {};
  if (gray.type() != CV_32FC1) precondition_failed("compute_feature_image: expected CV_32FC1, got type {}", gray.type());
  switch (variant) {
    case FeatureVariant::kIntensity: return gray.clone();
    case FeatureVariant::kDog: {
      // Eq. 4: D = L(kσ) − L(σ). Smooth shading (the spot light) lies in the
      // low frequencies that both blurs keep, so it cancels.
      cv::Mat g = gray;
      if (config.dog_gamma != 1.0f) {
        cv::Mat unit = gray * (1.0f / 255.0f);
        cv::pow(unit, config.dog_gamma, g);
        g *= 255.0f;
      }
      return difference_of_gaussians(g, config.dog_sigma_px, config.dog_k);
    }
    case FeatureVariant::kDogLcn: return dog_local_contrast(gray, config);
    case FeatureVariant::kCanny: return canny_edge_map(gray, config);
    case FeatureVariant::kIgo: {
      const cv::Mat s = gaussian(gray, config.igo_sigma_px);
      cv::Mat gx, gy;
      cv::Sobel(s, gx, CV_32F, 1, 0, 3, 1.0, 0.0, cv::BORDER_REPLICATE);
      cv::Sobel(s, gy, CV_32F, 0, 1, 3, 1.0, 0.0, cv::BORDER_REPLICATE);
      cv::Mat out(gray.size(), CV_32FC2);
      for (int r = 0; r < gray.rows; ++r) {
        const float* px = gx.ptr<float>(r);
        const float* py = gy.ptr<float>(r);
        float* o = out.ptr<float>(r);
        for (int c = 0; c < gray.cols; ++c) {
          const float m = std::sqrt(px[c] * px[c] + py[c] * py[c]);
          // Flat regions have no orientation; (0, 0) keeps them neutral
          // instead of the arbitrary (1, 0) that atan2(0, 0) would give.
          if (m < 1e-3f) {
            o[2 * c] = 0.0f;
            o[2 * c + 1] = 0.0f;
          } else {
            o[2 * c] = px[c] / m;
            o[2 * c + 1] = py[c] / m;
          }
        }
      }
      return out;
    }
  }
  return {};
}

}  // namespace facestream
