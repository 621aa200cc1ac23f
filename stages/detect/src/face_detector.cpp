// Viola & Jones (IJCV 2004) through cv::CascadeClassifier.
#include "facestream/detect/face_detector.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "facestream/core/error.h"

namespace facestream {

FaceDetector::Config FaceDetector::Config::from_config(const ConfigNode& detect) {
  Config c;
  detect.read("cascade_path", c.cascade_path);
  detect.read("scale_factor", c.scale_factor);
  detect.read("min_neighbors", c.min_neighbors);
  detect.read("min_face_size_px", c.min_face_size_px);
  detect.read("detect_downscale", c.detect_downscale);
  if (detect.has("contrast_passes")) {
    std::vector<std::string> names;
    detect.read("contrast_passes", names);
    c.contrast_passes.clear();
    for (const std::string& n : names) {
      if (n == "equalize") c.contrast_passes.push_back(Pass::kEqualize);
      else if (n == "clahe") c.contrast_passes.push_back(Pass::kClahe);
      else if (n == "lift") c.contrast_passes.push_back(Pass::kLift);
      else detect.fail("contrast_passes", fmt::format("unknown pass '{}' (accepted: equalize, clahe, lift)", n));
    }
    if (c.contrast_passes.empty()) detect.fail("contrast_passes", "must list at least one pass");
  }
  detect.read("clahe_clip_limit", c.clahe_clip_limit);
  detect.read("clahe_tiles", c.clahe_tiles);
  detect.read("lift_gamma", c.lift_gamma);
  detect.read("profile_cascade_path", c.profile_cascade_path);
  if (!(c.clahe_clip_limit > 0)) detect.fail("clahe_clip_limit", fmt::format("must be > 0, got {}", c.clahe_clip_limit));
  if (c.clahe_tiles < 1 || c.clahe_tiles > 64) detect.fail("clahe_tiles", fmt::format("must be in [1, 64], got {}", c.clahe_tiles));
  if (!(c.lift_gamma > 0 && c.lift_gamma < 1)) detect.fail("lift_gamma", fmt::format("must be in (0, 1), got {}", c.lift_gamma));
  if (!(c.scale_factor > 1.0)) detect.fail("scale_factor", fmt::format("must be > 1, got {}", c.scale_factor));
  if (c.min_neighbors < 0) detect.fail("min_neighbors", fmt::format("must be >= 0, got {}", c.min_neighbors));
  if (c.min_face_size_px <= 0)
    detect.fail("min_face_size_px", fmt::format("must be > 0, got {}", c.min_face_size_px));
  if (!(c.detect_downscale > 0.0 && c.detect_downscale <= 1.0))
    detect.fail("detect_downscale", fmt::format("must be in (0, 1], got {}", c.detect_downscale));
  return c;
}

namespace {

void load_cascade(cv::CascadeClassifier& cascade, const std::filesystem::path& path) {
  if (!std::filesystem::exists(path))
    fail(ErrorCode::kIo, "face cascade '{}' not found (Debian package opencv-data installs them under {})", path.string(),
         "/usr/share/opencv4/haarcascades");
  bool loaded = false;
  try {
    loaded = cascade.load(path.string());
  } catch (const cv::Exception& e) {
    // OpenCV throws for a file its XML/YAML reader cannot parse at all.
    fail(ErrorCode::kFormat, "'{}' is not an OpenCV cascade classifier: {}", path.string(), e.what());
  }
  if (!loaded) fail(ErrorCode::kFormat, "'{}' is not an OpenCV cascade classifier", path.string());
}

// The image a pass hands the cascade (8-bit grey in, 8-bit grey out).
cv::Mat contrast_pass(const cv::Mat& small, FaceDetector::Config::Pass pass, const FaceDetector::Config& c) {
  cv::Mat out;
  switch (pass) {
    case FaceDetector::Config::Pass::kEqualize:
      // Histogram equalisation is what the cascades were trained with; it also
      // makes the detector less sensitive to the spot light of IMM type 5.
      cv::equalizeHist(small, out);
      break;
    case FaceDetector::Config::Pass::kClahe: {
      const cv::Ptr<cv::CLAHE> clahe = cv::createCLAHE(c.clahe_clip_limit, cv::Size(c.clahe_tiles, c.clahe_tiles));
      clahe->apply(small, out);
      break;
    }
    case FaceDetector::Config::Pass::kLift: {
      cv::Mat lut(1, 256, CV_8U);
      for (int i = 0; i < 256; ++i) lut.at<std::uint8_t>(i) = cv::saturate_cast<std::uint8_t>(255.0 * std::pow(i / 255.0, c.lift_gamma));
      cv::Mat lifted;
      cv::LUT(small, lut, lifted);
      cv::equalizeHist(lifted, out);
      break;
    }
  }
  return out;
}

}  // namespace

FaceDetector::FaceDetector(Config config) : config_(std::move(config)) {
  load_cascade(cascade_, config_.cascade_path);
  if (!config_.profile_cascade_path.empty()) load_cascade(profile_, config_.profile_cascade_path);
  if (config_.contrast_passes.empty()) precondition_failed("FaceDetector: no contrast passes");
}

namespace {

cv::Mat to_gray(const cv::Mat& image) {
  if (image.channels() != 1 && image.channels() != 3)
    precondition_failed("FaceDetector: expected 1 or 3 channels, got {}", image.channels());
  if (image.depth() != CV_8U) precondition_failed("FaceDetector: expected an 8-bit image");
  if (image.channels() == 1) return image;
  cv::Mat gray;
  cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  return gray;
}

}  // namespace

std::vector<cv::Rect2f> FaceDetector::run_one(cv::CascadeClassifier& cascade, const cv::Mat& small, Mirror mirror,
                                              cv::Point2f origin, int min_side, int max_side) const {
  const double s = config_.detect_downscale;
  cv::Mat input = small;
  const bool mirrored = mirror == Mirror::kYes;
  if (mirrored) cv::flip(small, input, 1);
  std::vector<cv::Rect> hits;
  cascade.detectMultiScale(input, hits, config_.scale_factor, config_.min_neighbors, cv::CASCADE_SCALE_IMAGE,
                           cv::Size(min_side, min_side), cv::Size(max_side, max_side));
  std::vector<cv::Rect2f> faces;
  faces.reserve(hits.size());
  for (cv::Rect r : hits) {
    if (mirrored) r.x = small.cols - r.x - r.width;
    faces.emplace_back(static_cast<float>(origin.x + r.x / s), static_cast<float>(origin.y + r.y / s),
                       static_cast<float>(r.width / s), static_cast<float>(r.height / s));
  }
  return faces;
}

std::vector<cv::Rect2f> FaceDetector::run_cascade(const cv::Mat& gray, cv::Point2f origin, int min_side_px,
                                                  int max_side_px) {
  const double s = config_.detect_downscale;
  cv::Mat small;
  if (s < 1.0) {
    cv::resize(gray, small, cv::Size(), s, s, cv::INTER_AREA);
  } else {
    small = gray;
  }
  const int min_side = std::max(8, static_cast<int>(min_side_px * s));
  const int max_side = max_side_px > 0 ? std::max(min_side, static_cast<int>(max_side_px * s)) : 0;
  std::vector<cv::Rect2f> faces;
  // Frontal cascade on every pass in turn, then the profile cascade (both
  // ways round); the first that finds anything wins, so an evenly lit frame
  // costs exactly one cascade run.
  std::vector<cv::Mat> passes;
  for (const Config::Pass pass : config_.contrast_passes) {
    passes.push_back(contrast_pass(small, pass, config_));
    faces = run_one(cascade_, passes.back(), Mirror::kNo, origin, min_side, max_side);
    if (!faces.empty()) break;
  }
  if (faces.empty() && !profile_.empty()) {
    for (const cv::Mat& p : passes) {
      for (const Mirror mirror : {Mirror::kNo, Mirror::kYes}) {
        std::vector<cv::Rect2f> side = run_one(profile_, p, mirror, origin, min_side, max_side);
        faces.insert(faces.end(), side.begin(), side.end());
      }
      if (!faces.empty()) break;
    }
  }
  std::sort(faces.begin(), faces.end(), [](const cv::Rect2f& a, const cv::Rect2f& b) { return a.area() > b.area(); });
  return faces;
}

std::vector<cv::Rect2f> FaceDetector::detect(const cv::Mat& image) {
  if (image.empty()) return {};
  return run_cascade(to_gray(image), {0.0f, 0.0f}, config_.min_face_size_px, 0);
}

std::optional<cv::Rect2f> FaceDetector::detect_largest(const cv::Mat& image) {
  const auto faces = detect(image);
  if (faces.empty()) return std::nullopt;
  return faces.front();
}

std::optional<cv::Rect2f> FaceDetector::detect_near(const cv::Mat& image, const cv::Rect2f& around, double margin_rel) {
  if (!(margin_rel > 0)) precondition_failed("FaceDetector::detect_near: margin_rel must be > 0, got {}", margin_rel);
  if (image.empty() || !(around.width > 0 && around.height > 0)) return std::nullopt;
  const float mx = static_cast<float>(margin_rel) * around.width, my = static_cast<float>(margin_rel) * around.height;
  const cv::Rect region = cv::Rect(cv::Point(static_cast<int>(std::floor(around.x - mx)), static_cast<int>(std::floor(around.y - my))),
                                   cv::Point(static_cast<int>(std::ceil(around.x + around.width + mx)),
                                             static_cast<int>(std::ceil(around.y + around.height + my)))) &
                          cv::Rect(0, 0, image.cols, image.rows);
  if (region.empty()) return std::nullopt;
  const double side = std::max(around.width, around.height);
  const int min_side = std::max(config_.min_face_size_px, static_cast<int>(side / (1.0 + margin_rel)));
  const int max_side = static_cast<int>(std::ceil(side * (1.0 + margin_rel)));
  if (min_side > max_side) return std::nullopt;
  const auto faces = run_cascade(to_gray(image(region)), cv::Point2f(static_cast<float>(region.x), static_cast<float>(region.y)),
                                 min_side, max_side);
  if (faces.empty()) return std::nullopt;
  return faces.front();
}

}  // namespace facestream
