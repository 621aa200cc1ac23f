// Piecewise-affine warp by per-pixel tables (Matthews & Baker, IJCV 2004,
// sec. 4.1.1): each reference-frame pixel stores its triangle and barycentric
// coordinates once; a warp is then 6 multiply-adds and one bilinear sample
// per pixel, with no per-fit rebuild.
#include "aam_warp.h"
#include "dot.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "facestream/core/error.h"

namespace facestream::aam_detail {

cv::Mat to_gray_u8(const cv::Mat& image) {
  if (image.empty()) return {};
  if (image.depth() != CV_8U) precondition_failed("AAM: expected an 8-bit image, got depth {}", image.depth());
  if (image.channels() == 1) return image;
  cv::Mat g;
  if (image.channels() == 3) {
    cv::cvtColor(image, g, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, g, cv::COLOR_BGRA2GRAY);
  } else {
    precondition_failed("AAM: expected 1, 3 or 4 channels, got {}", image.channels());
  }
  return g;
}

FaceCrop make_face_crop(const cv::Mat& gray_u8, std::span<const float> shape_xy, float scale, float margin) {
  FaceCrop crop;
  if (gray_u8.empty() || shape_xy.size() < 2 || !(scale > 0) || !std::isfinite(scale)) return crop;
  float minx = 1e30f, miny = 1e30f, maxx = -1e30f, maxy = -1e30f;
  for (std::size_t i = 0; i + 1 < shape_xy.size(); i += 2) {
    minx = std::min(minx, shape_xy[i]), maxx = std::max(maxx, shape_xy[i]);
    miny = std::min(miny, shape_xy[i + 1]), maxy = std::max(maxy, shape_xy[i + 1]);
  }
  if (!std::isfinite(minx) || !std::isfinite(maxy)) return crop;
  const float pad = margin * std::max(maxx - minx, maxy - miny) + 2.0f;
  const int x0 = std::max(0, static_cast<int>(std::floor(minx - pad)));
  const int y0 = std::max(0, static_cast<int>(std::floor(miny - pad)));
  const int x1 = std::min(gray_u8.cols, static_cast<int>(std::ceil(maxx + pad)) + 1);
  const int y1 = std::min(gray_u8.rows, static_cast<int>(std::ceil(maxy + pad)) + 1);
  if (x1 - x0 < 4 || y1 - y0 < 4) return crop;
  const cv::Rect roi(x0, y0, x1 - x0, y1 - y0);
  const int w = std::max(4, static_cast<int>(std::lround(roi.width * scale)));
  const int h = std::max(4, static_cast<int>(std::lround(roi.height * scale)));
  cv::Mat resized;
  // INTER_AREA averages the source pixels under each target pixel, the
  // anti-aliasing a plain bilinear shrink lacks.
  cv::resize(gray_u8(roi), resized, cv::Size(w, h), 0, 0, scale < 1.0f ? cv::INTER_AREA : cv::INTER_LINEAR);
  resized.convertTo(crop.gray, CV_32F);
  crop.origin_x = static_cast<float>(x0);
  crop.origin_y = static_cast<float>(y0);
  crop.fx = static_cast<float>(w) / roi.width;
  crop.fy = static_cast<float>(h) / roi.height;
  return crop;
}

// Pixel centres: crop pixel c covers image [origin + c/f, origin + (c+1)/f),
// so its centre c maps to origin + (c + 0.5)/f − 0.5 in image pixel centres.
void image_to_crop(const FaceCrop& crop, std::span<const float> image_xy, std::span<float> crop_xy) {
  for (std::size_t i = 0; i + 1 < image_xy.size(); i += 2) {
    crop_xy[i] = (image_xy[i] - crop.origin_x + 0.5f) * crop.fx - 0.5f;
    crop_xy[i + 1] = (image_xy[i + 1] - crop.origin_y + 0.5f) * crop.fy - 0.5f;
  }
}

void crop_to_image(const FaceCrop& crop, std::span<const float> crop_xy, std::span<float> image_xy) {
  for (std::size_t i = 0; i + 1 < crop_xy.size(); i += 2) {
    image_xy[i] = (crop_xy[i] + 0.5f) / crop.fx - 0.5f + crop.origin_x;
    image_xy[i + 1] = (crop_xy[i + 1] + 0.5f) / crop.fy - 0.5f + crop.origin_y;
  }
}

void build_warp_table(AamLevel& level, const std::vector<int>& triangles) {
  const int w = level.frame_width, h = level.frame_height;
  std::vector<int> owner(static_cast<std::size_t>(w) * h, -1);
  std::vector<float> bary(3 * owner.size(), 0.0f);
  const auto& s = level.base_shape;
  for (std::size_t t = 0; t < triangles.size() / 3; ++t) {
    const int i0 = triangles[3 * t], i1 = triangles[3 * t + 1], i2 = triangles[3 * t + 2];
    const double x0 = s[2 * i0], y0 = s[2 * i0 + 1], x1 = s[2 * i1], y1 = s[2 * i1 + 1], x2 = s[2 * i2], y2 = s[2 * i2 + 1];
    const double det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
    if (std::abs(det) < 1e-9) continue;
    const int bx0 = std::max(0, static_cast<int>(std::floor(std::min({x0, x1, x2}))));
    const int bx1 = std::min(w - 1, static_cast<int>(std::ceil(std::max({x0, x1, x2}))));
    const int by0 = std::max(0, static_cast<int>(std::floor(std::min({y0, y1, y2}))));
    const int by1 = std::min(h - 1, static_cast<int>(std::ceil(std::max({y0, y1, y2}))));
    for (int y = by0; y <= by1; ++y)
      for (int x = bx0; x <= bx1; ++x) {
        const double b1 = ((x - x0) * (y2 - y0) - (x2 - x0) * (y - y0)) / det;
        const double b2 = ((x1 - x0) * (y - y0) - (x - x0) * (y1 - y0)) / det;
        const double b0 = 1.0 - b1 - b2;
        // A small tolerance so pixel centres on shared edges are not lost;
        // the first triangle to claim a pixel keeps it.
        if (b0 < -1e-6 || b1 < -1e-6 || b2 < -1e-6) continue;
        const std::size_t p = static_cast<std::size_t>(y) * w + x;
        if (owner[p] >= 0) continue;
        owner[p] = static_cast<int>(t);
        bary[3 * p] = static_cast<float>(b0);
        bary[3 * p + 1] = static_cast<float>(b1);
        bary[3 * p + 2] = static_cast<float>(b2);
      }
  }
  level.pixel_index.clear();
  level.pixel_triangle.clear();
  level.pixel_barycentric.clear();
  for (std::size_t p = 0; p < owner.size(); ++p) {  // row-major: warps read the source image in order
    if (owner[p] < 0) continue;
    level.pixel_index.push_back(static_cast<std::int32_t>(p));
    level.pixel_triangle.push_back(owner[p]);
    level.pixel_barycentric.insert(level.pixel_barycentric.end(), {bary[3 * p], bary[3 * p + 1], bary[3 * p + 2]});
  }
}

void warp_to_frame(const cv::Mat& feature, const AamLevel& level, const std::vector<int>& triangles,
                   std::span<const float> shape_xy, std::vector<float>& corners, float* out) {
  const std::size_t tri_count = triangles.size() / 3;
  corners.resize(6 * tri_count);
  for (std::size_t t = 0; t < tri_count; ++t)
    for (int k = 0; k < 3; ++k) {
      corners[6 * t + 2 * k] = shape_xy[2 * triangles[3 * t + k]];
      corners[6 * t + 2 * k + 1] = shape_xy[2 * triangles[3 * t + k] + 1];
    }
  const int c = level.channels;
  const int cols = feature.cols, rows = feature.rows;
  const float max_x = static_cast<float>(cols - 1) - 1e-3f, max_y = static_cast<float>(rows - 1) - 1e-3f;
  const auto* data = reinterpret_cast<const float*>(feature.data);
  const std::size_t stride = feature.step1();
  const std::size_t p_count = level.pixel_index.size();
  const float* bary = level.pixel_barycentric.data();
  const std::int32_t* tri = level.pixel_triangle.data();
  for (std::size_t i = 0; i < p_count; ++i) {
    const float* q = corners.data() + 6 * tri[i];
    const float b0 = bary[3 * i], b1 = bary[3 * i + 1], b2 = bary[3 * i + 2];
    // Clamping = replicate the crop border for samples that leave it.
    const float x = std::clamp(b0 * q[0] + b1 * q[2] + b2 * q[4], 0.0f, max_x);
    const float y = std::clamp(b0 * q[1] + b1 * q[3] + b2 * q[5], 0.0f, max_y);
    const int xi = static_cast<int>(x), yi = static_cast<int>(y);
    const float ax = x - xi, ay = y - yi;
    const float* p00 = data + yi * stride + xi * c;
    const float* p10 = p00 + stride;
    for (int ch = 0; ch < c; ++ch) {
      const float top = p00[ch] + ax * (p00[c + ch] - p00[ch]);
      const float bottom = p10[ch] + ax * (p10[c + ch] - p10[ch]);
      out[i * c + ch] = top + ay * (bottom - top);
    }
  }
}

bool normalise_appearance(float* v, std::size_t n) {
  if (n == 0) return false;
  const double mean = sum<double>(v, n) / n;
  const double var = dot<double>(v, v, n) / n - mean * mean;
  if (!(var > 1e-10)) return false;
  const float inv = static_cast<float>(1.0 / std::sqrt(var));
  const float m = static_cast<float>(mean);
  for (std::size_t i = 0; i < n; ++i) v[i] = (v[i] - m) * inv;
  return true;
}

}  // namespace facestream::aam_detail
