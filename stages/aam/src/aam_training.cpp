// AAM training (Matthews & Baker, IJCV 60(2), 2004, sec. 2 and 4.2).
#include "facestream/aam/aam_training.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "aam_warp.h"
#include "facestream/core/error.h"

namespace facestream {

using aam_detail::FaceCrop;

AamTrainingConfig AamTrainingConfig::from_config(const ConfigNode& aam) {
  AamTrainingConfig c;
  if (auto f = aam.optional_child("features")) c.features = FeatureConfig::from_config(*f);
  if (auto s = aam.optional_child("shape")) {
    s->read("retained_variance", c.shape.retained_variance);
    s->read("max_components", c.shape.max_components);
    s->read("procrustes_iterations", c.shape.procrustes_iterations);
    if (!(c.shape.retained_variance > 0 && c.shape.retained_variance <= 1))
      s->fail("retained_variance", fmt::format("must be in (0, 1], got {}", c.shape.retained_variance));
    if (c.shape.max_components < 1) s->fail("max_components", fmt::format("must be >= 1, got {}", c.shape.max_components));
    if (c.shape.procrustes_iterations < 1)
      s->fail("procrustes_iterations", fmt::format("must be >= 1, got {}", c.shape.procrustes_iterations));
  }
  if (auto r = aam.optional_child("reference")) {
    r->read("mean_shape_width_px", c.mean_shape_width_px);
    r->read("levels", c.levels);
    r->read("level_scale", c.level_scale);
    r->read("frame_margin_px", c.frame_margin_px);
    r->read("crop_margin", c.crop_margin);
    if (!(c.mean_shape_width_px >= 16))
      r->fail("mean_shape_width_px", fmt::format("must be >= 16, got {}", c.mean_shape_width_px));
    if (c.levels < 1 || c.levels > 4) r->fail("levels", fmt::format("must be in 1..4, got {}", c.levels));
    if (!(c.level_scale > 0 && c.level_scale < 1)) r->fail("level_scale", fmt::format("must be in (0, 1), got {}", c.level_scale));
    if (!(c.frame_margin_px >= 1)) r->fail("frame_margin_px", fmt::format("must be >= 1, got {}", c.frame_margin_px));
    if (!(c.crop_margin >= 0.05f)) r->fail("crop_margin", fmt::format("must be >= 0.05, got {}", c.crop_margin));
  }
  if (auto a = aam.optional_child("appearance")) {
    a->read("retained_variance", c.appearance_retained_variance);
    a->read("max_components", c.appearance_max_components);
    a->read("residual_variance", c.appearance_residual_variance);
    if (!(c.appearance_residual_variance >= 0))
      a->fail("residual_variance", fmt::format("must be >= 0, got {}", c.appearance_residual_variance));
    if (!(c.appearance_retained_variance > 0 && c.appearance_retained_variance <= 1))
      a->fail("retained_variance", fmt::format("must be in (0, 1], got {}", c.appearance_retained_variance));
    if (c.appearance_max_components < 1)
      a->fail("max_components", fmt::format("must be >= 1, got {}", c.appearance_max_components));
  }
  return c;
}

bool detection_matches_shape(const cv::Rect2f& box, const Landmarks& shape) {
  if (shape.empty()) return false;
  float cx = 0, cy = 0;
  for (std::size_t i = 0; i < shape.size(); ++i) cx += shape.x[i], cy += shape.y[i];
  cx /= static_cast<float>(shape.size());
  cy /= static_cast<float>(shape.size());
  const auto [minx, maxx] = std::minmax_element(shape.x.begin(), shape.x.end());
  const float width = *maxx - *minx;
  return box.contains(cv::Point2f(cx, cy)) && box.width >= 0.5f * width && box.width <= 2.0f * width;
}

namespace {

float median(std::vector<float> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Reference frame of one level: s0 scaled so the mean shape is
// `width_px` wide, shifted to leave `margin_px` on every side.
AamLevel make_level(const ShapeModel& shape, float width_px, float margin_px, int channels) {
  const auto& s0 = shape.mean();
  float minx = 1e30f, miny = 1e30f, maxx = -1e30f, maxy = -1e30f;
  for (std::size_t i = 0; i < s0.size(); i += 2) {
    minx = std::min(minx, s0[i]), maxx = std::max(maxx, s0[i]);
    miny = std::min(miny, s0[i + 1]), maxy = std::max(maxy, s0[i + 1]);
  }
  AamLevel l;
  l.channels = channels;
  l.frame_scale = width_px / (maxx - minx);
  l.frame_offset_x = margin_px - l.frame_scale * minx;
  l.frame_offset_y = margin_px - l.frame_scale * miny;
  l.frame_width = static_cast<int>(std::ceil(width_px + 2 * margin_px)) + 1;
  l.frame_height = static_cast<int>(std::ceil(l.frame_scale * (maxy - miny) + 2 * margin_px)) + 1;
  l.base_shape.resize(s0.size());
  for (std::size_t i = 0; i < s0.size(); i += 2) {
    l.base_shape[i] = l.frame_scale * s0[i] + l.frame_offset_x;
    l.base_shape[i + 1] = l.frame_scale * s0[i + 1] + l.frame_offset_y;
  }
  return l;
}

// Steepest-descent images ∇A0·∂W/∂p (M&B eq. 31–33), projected out of the
// appearance subspace (eq. 41), the Hessian (eq. 43) and H⁻¹·SDᵀ.
void precompute_project_out(AamLevel& l, const ShapeModel& shape, double residual_variance) {
  const int c = l.channels;
  const std::size_t p_count = l.pixel_count();
  const std::size_t pc = p_count * c;
  const std::size_t dim = shape.mean().size();
  const std::size_t k = 4 + shape.component_count();
  const auto& tris = shape.triangles();
  const int w = l.frame_width, h = l.frame_height;

  // A0 as a masked frame image, and its gradient: central differences where
  // both neighbours are inside, one-sided at the border of the mask.
  std::vector<float> image(static_cast<std::size_t>(w) * h * c, 0.0f);
  std::vector<char> inside(static_cast<std::size_t>(w) * h, 0);
  for (std::size_t i = 0; i < p_count; ++i) {
    inside[l.pixel_index[i]] = 1;
    for (int ch = 0; ch < c; ++ch) image[l.pixel_index[i] * c + ch] = l.mean_appearance[i * c + ch];
  }
  std::vector<float> gx(pc, 0.0f), gy(pc, 0.0f);
  for (std::size_t i = 0; i < p_count; ++i) {
    const int idx = l.pixel_index[i];
    const int x = idx % w, y = idx / w;
    const auto at = [&](int xx, int yy) { return xx >= 0 && yy >= 0 && xx < w && yy < h && inside[yy * w + xx]; };
    for (int ch = 0; ch < c; ++ch) {
      const auto v = [&](int xx, int yy) { return image[(yy * w + xx) * c + ch]; };
      const bool l1 = at(x - 1, y), r1 = at(x + 1, y), u1 = at(x, y - 1), d1 = at(x, y + 1);
      gx[i * c + ch] = l1 && r1 ? 0.5f * (v(x + 1, y) - v(x - 1, y)) : r1 ? v(x + 1, y) - v(x, y) : l1 ? v(x, y) - v(x - 1, y) : 0.0f;
      gy[i * c + ch] = u1 && d1 ? 0.5f * (v(x, y + 1) - v(x, y - 1)) : d1 ? v(x, y + 1) - v(x, y) : u1 ? v(x, y) - v(x, y - 1) : 0.0f;
    }
  }
  // ∂W/∂p_j at a pixel = Σ_corners barycentric · b_j[corner] (M&B eq. 30):
  // basis vectors are unit displacement fields in frame pixels.
  cv::Mat sd(static_cast<int>(k), static_cast<int>(pc), CV_64F);
  const auto& basis = shape.basis();
  for (std::size_t j = 0; j < k; ++j) {
    const float* b = basis.data() + j * dim;
    double* row = sd.ptr<double>(static_cast<int>(j));
    for (std::size_t i = 0; i < p_count; ++i) {
      const int t = l.pixel_triangle[i];
      double dwx = 0, dwy = 0;
      for (int corner = 0; corner < 3; ++corner) {
        const int v = tris[3 * t + corner];
        dwx += l.pixel_barycentric[3 * i + corner] * b[2 * v];
        dwy += l.pixel_barycentric[3 * i + corner] * b[2 * v + 1];
      }
      for (int ch = 0; ch < c; ++ch) row[i * c + ch] = gx[i * c + ch] * dwx + gy[i * c + ch] * dwy;
    }
  }
  // The bias and gain directions (constant vector, A0), orthonormalised
  // against the appearance basis and each other.
  const std::size_t m = l.appearance_components();
  l.normalisation_basis.assign(2 * pc, 0.0f);
  for (int u = 0; u < 2; ++u) {
    std::vector<double> v(pc);
    for (std::size_t q = 0; q < pc; ++q) v[q] = u == 0 ? 1.0 : l.mean_appearance[q];
    for (int pass = 0; pass < 2; ++pass) {
      for (std::size_t a = 0; a < m + u; ++a) {
        const float* ai = a < m ? l.appearance_basis.data() + a * pc : l.normalisation_basis.data() + (a - m) * pc;
        double d = 0;
        for (std::size_t q = 0; q < pc; ++q) d += ai[q] * v[q];
        for (std::size_t q = 0; q < pc; ++q) v[q] -= d * ai[q];
      }
    }
    double norm = 0;
    for (double x : v) norm += x * x;
    norm = std::sqrt(norm);
    if (norm < 1e-9) continue;  // already spanned: nothing more to project out
    for (std::size_t q = 0; q < pc; ++q) l.normalisation_basis[u * pc + q] = static_cast<float>(v[q] / norm);
  }
  // Project out span(A_i) and the normalisation directions:
  // SD' = SD − Σ_i (A_i·SD) A_i (M&B eq. 41).
  for (std::size_t j = 0; j < k; ++j) {
    double* row = sd.ptr<double>(static_cast<int>(j));
    for (std::size_t a = 0; a < m + 2; ++a) {
      const float* ai = a < m ? l.appearance_basis.data() + a * pc : l.normalisation_basis.data() + (a - m) * pc;
      double d = 0;
      for (std::size_t q = 0; q < pc; ++q) d += ai[q] * row[q];
      for (std::size_t q = 0; q < pc; ++q) row[q] -= d * ai[q];
    }
  }
  // MAP update with the Gaussian shape prior (the eigenvalues in frame
  // pixels², since a unit step along b_j moves the frame shape by one pixel
  // norm): M = (H + σ²Λ⁻¹)⁻¹. Project-out IC on a generic model drifts along
  // weakly textured shape modes without it (Gross, Matthews & Baker, "Generic
  // vs. person specific AAMs", IVC 23(12), 2005).
  cv::Mat hessian = sd * sd.t();
  cv::Mat prior = cv::Mat::zeros(static_cast<int>(k), static_cast<int>(k), CV_64F);
  for (std::size_t j = 0; j < shape.component_count(); ++j) {
    const double lambda_px = static_cast<double>(shape.eigenvalues()[j]) * l.frame_scale * l.frame_scale;
    prior.at<double>(static_cast<int>(4 + j), static_cast<int>(4 + j)) = residual_variance / lambda_px;
  }
  hessian += prior;
  cv::Mat inverse;
  cv::invert(hessian, inverse, cv::DECOMP_SVD);  // SVD: robust if a direction has no texture
  const cv::Mat prior_update = inverse * prior;
  l.prior_matrix.resize(k * k);
  for (std::size_t a = 0; a < k; ++a)
    for (std::size_t b = 0; b < k; ++b)
      l.prior_matrix[a * k + b] = static_cast<float>(prior_update.at<double>(static_cast<int>(a), static_cast<int>(b)));
  const cv::Mat update = inverse * sd;
  l.update_matrix.resize(k * pc);
  for (std::size_t j = 0; j < k; ++j)
    for (std::size_t q = 0; q < pc; ++q) l.update_matrix[j * pc + q] = static_cast<float>(update.at<double>(static_cast<int>(j), static_cast<int>(q)));
  l.inverse_hessian.resize(k * k);
  for (std::size_t a = 0; a < k; ++a)
    for (std::size_t b = 0; b < k; ++b) l.inverse_hessian[a * k + b] = static_cast<float>(inverse.at<double>(static_cast<int>(a), static_cast<int>(b)));
}

// `gray`'s appearance at shape `xy` (image pixels) warped into `level`'s
// reference frame and normalised into `row` (P·C values), as training and
// fitting see it: the face crop at the level's scale, its feature image, the
// piecewise-affine warp. False if the shape is degenerate, the crop empty or
// the appearance flat.
bool warp_sample_appearance(const cv::Mat& gray, const std::vector<float>& xy, const AamModel& model,
                            const AamLevel& level, const FeatureConfig& features, std::vector<float>& corners,
                            std::vector<float>& row) {
  Similarity pose;
  std::vector<float> params(model.shape.component_count());
  model.shape.decompose(xy, pose, params);
  if (!(pose.scale() > 1e-3f) || !std::isfinite(pose.scale())) return false;
  const FaceCrop crop = aam_detail::make_face_crop(gray, xy, level.frame_scale / pose.scale(), model.crop_margin);
  if (crop.gray.empty()) return false;
  const cv::Mat feature = compute_feature_image(crop.gray, model.variant, features);
  std::vector<float> in_crop(xy.size());
  aam_detail::image_to_crop(crop, xy, in_crop);
  const std::size_t pc = level.pixel_count() * static_cast<std::size_t>(level.channels);
  row.resize(pc);
  aam_detail::warp_to_frame(feature, level, model.shape.triangles(), in_crop, corners, row.data());
  return aam_detail::normalise_appearance(row.data(), pc);
}

// The residual variance σ² a level's shape prior was built with, from its
// stored matrices: prior_matrix = M·σ²Λ⁻¹, so σ²Λ⁻¹ = M⁻¹·prior_matrix, and
// Λ_jj = λ_j·frame_scale² (precompute_project_out). 0 for a plain
// project-out level (or a model without shape components).
double trained_residual_variance(const AamLevel& l, const ShapeModel& shape) {
  const int k = static_cast<int>(4 + shape.component_count());
  if (shape.component_count() == 0 || l.inverse_hessian.size() != static_cast<std::size_t>(k * k) ||
      l.prior_matrix.size() != static_cast<std::size_t>(k * k))
    return 0.0;
  cv::Mat m(k, k, CV_64F), g(k, k, CV_64F);
  for (int a = 0; a < k; ++a)
    for (int b = 0; b < k; ++b) {
      m.at<double>(a, b) = l.inverse_hessian[static_cast<std::size_t>(a * k + b)];
      g.at<double>(a, b) = l.prior_matrix[static_cast<std::size_t>(a * k + b)];
    }
  cv::Mat m_inv;
  cv::invert(m, m_inv, cv::DECOMP_SVD);
  const cv::Mat prior = m_inv * g;
  const double lambda_px = static_cast<double>(shape.eigenvalues()[0]) * l.frame_scale * l.frame_scale;
  return std::max(0.0, prior.at<double>(4, 4) * lambda_px);
}

}  // namespace

AamModel adapt_mean_appearance(const AamModel& generic, std::span<const AamTrainingSample> samples, double blend) {
  if (!(blend >= 0.0 && blend <= 1.0)) precondition_failed("adapt_mean_appearance: blend {} outside [0, 1]", blend);
  const std::size_t points = generic.shape.point_count();
  for (const AamTrainingSample& s : samples)
    if (s.landmarks.size() != points)
      precondition_failed("adapt_mean_appearance: a sample has {} points, the model {}", s.landmarks.size(), points);
  AamModel adapted = generic;
  if (blend == 0.0 || samples.empty()) return adapted;
  std::vector<cv::Mat> gray(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i)
    if (!samples[i].image.empty()) gray[i] = aam_detail::to_gray_u8(samples[i].image);
  std::vector<float> corners, row;
  for (std::size_t li = 0; li < adapted.levels.size(); ++li) {
    AamLevel& level = adapted.levels[li];
    const std::size_t pc = level.pixel_count() * static_cast<std::size_t>(level.channels);
    const FeatureConfig features = generic.features.at_level(static_cast<int>(li));
    std::vector<double> sum(pc, 0.0);
    int used = 0;
    for (std::size_t i = 0; i < samples.size(); ++i) {
      if (gray[i].empty() ||
          !warp_sample_appearance(gray[i], samples[i].landmarks.interleaved(), generic, level, features, corners, row))
        continue;
      for (std::size_t q = 0; q < pc; ++q) sum[q] += row[q];
      ++used;
    }
    if (used == 0) continue;
    const double residual_variance = trained_residual_variance(level, generic.shape);
    for (std::size_t q = 0; q < pc; ++q)
      level.mean_appearance[q] =
          static_cast<float>((1.0 - blend) * level.mean_appearance[q] + blend * sum[q] / static_cast<double>(used));
    precompute_project_out(level, generic.shape, residual_variance);
  }
  return adapted;
}

AamModel train_aam(std::span<const AamTrainingSample> samples, const AamTrainingConfig& config,
                   const ProgressFn& progress) {
  if (samples.size() < 2) precondition_failed("train_aam: needs >= 2 samples, got {}", samples.size());
  std::vector<Landmarks> shapes;
  shapes.reserve(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    if (samples[i].image.empty()) fail(ErrorCode::kInput, "train_aam: training image {} is empty", i);
    shapes.push_back(samples[i].landmarks);
  }
  AamModel model;
  model.variant = config.variant;
  model.features = config.features;
  model.crop_margin = config.crop_margin;
  model.shape = ShapeModel::train(shapes, config.shape);
  report(progress, 0.05, "shape model");

  std::vector<cv::Mat> gray(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) gray[i] = aam_detail::to_gray_u8(samples[i].image);

  const int channels = feature_channels(config.variant);
  std::vector<float> corners, row;
  for (int li = 0; li < config.levels; ++li) {
    const float width = config.mean_shape_width_px * std::pow(config.level_scale, static_cast<float>(li));
    AamLevel level = make_level(model.shape, width, config.frame_margin_px, channels);
    const FeatureConfig level_features = config.features.at_level(li);
    aam_detail::build_warp_table(level, model.shape.triangles());
    const std::size_t pc = level.pixel_count() * channels;
    cv::Mat data(static_cast<int>(samples.size()), static_cast<int>(pc), CV_32F);
    int rows = 0;
    for (std::size_t i = 0; i < samples.size(); ++i) {
      // A sample whose crop is empty or whose appearance is flat carries none.
      if (warp_sample_appearance(gray[i], shapes[i].interleaved(), model, level, level_features, corners, row))
        std::copy(row.begin(), row.end(), data.ptr<float>(rows++));
      report(progress, 0.05 + 0.9 * (li + (i + 1.0) / samples.size()) / config.levels,
             fmt::format("appearance level {}", li));
    }
    if (rows < 2) fail(ErrorCode::kInput, "train_aam: fewer than 2 usable training appearances at level {}", li);
    const cv::Mat used = data.rowRange(0, rows);
    cv::PCA pca(used, cv::noArray(), cv::PCA::DATA_AS_ROW, config.appearance_retained_variance);
    const int m = std::min({pca.eigenvectors.rows, config.appearance_max_components, rows - 1});
    level.mean_appearance.assign(pca.mean.ptr<float>(0), pca.mean.ptr<float>(0) + pc);
    level.appearance_basis.resize(static_cast<std::size_t>(m) * pc);
    level.appearance_eigenvalues.resize(m);
    for (int a = 0; a < m; ++a) {
      const float* e = pca.eigenvectors.ptr<float>(a);
      std::copy(e, e + pc, level.appearance_basis.begin() + static_cast<std::ptrdiff_t>(a * pc));
      level.appearance_eigenvalues[a] = pca.eigenvalues.at<float>(a);
    }
    precompute_project_out(level, model.shape, config.appearance_residual_variance);
    model.levels.push_back(std::move(level));
  }

  // Box → pose: the similarity of each ground-truth shape relative to its
  // matched detection box, median over the training set (robust to a few
  // loose boxes).
  std::vector<float> scale, dx, dy;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    if (!samples[i].detection || !detection_matches_shape(*samples[i].detection, shapes[i])) continue;
    const cv::Rect2f& b = *samples[i].detection;
    const Similarity t = fit_similarity(model.shape.mean(), shapes[i].interleaved());
    scale.push_back(t.scale() / b.width);
    dx.push_back((t.tx - (b.x + 0.5f * b.width)) / b.width);
    dy.push_back((t.ty - (b.y + 0.5f * b.height)) / b.width);
  }
  model.box_init.samples = static_cast<std::int32_t>(scale.size());
  model.box_init.scale_per_box_width = median(scale);
  model.box_init.dx_per_box_width = median(dx);
  model.box_init.dy_per_box_width = median(dy);
  report(progress, 1.0, "done");
  return model;
}

AamTrainingSample load_training_sample(const std::filesystem::path& image, const std::filesystem::path& annotation,
                                       FaceDetector& detector) {
  AamTrainingSample t;
  t.image = cv::imread(image.string(), cv::IMREAD_GRAYSCALE);
  if (t.image.empty()) fail(ErrorCode::kData, "cannot decode training image '{}'", image.string());
  t.landmarks = read_landmarks(annotation, t.image.cols, t.image.rows);
  for (const auto& box : detector.detect(t.image))
    if (detection_matches_shape(box, t.landmarks)) {
      t.detection = box;
      break;
    }
  return t;
}

}  // namespace facestream
