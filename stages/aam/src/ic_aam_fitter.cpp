// Project-out inverse compositional AAM fitting (Matthews & Baker, "Active
// Appearance Models Revisited", IJCV 60(2), 2004, sec. 4.1.3 and 4.2).
#include "facestream/aam/ic_aam_fitter.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "aam_warp.h"
#include "dot.h"
#include "facestream/core/error.h"

namespace facestream {

IcAamFitter::Config IcAamFitter::Config::from_config(const ConfigNode& f) {
  Config c;
  f.read("max_iterations_per_level", c.max_iterations_per_level);
  f.read("convergence_px", c.convergence_px);
  f.read("shape_clamp_sigma", c.shape_clamp_sigma);
  f.read("failure_residual_rms", c.failure_residual_rms);
  f.read("failure_shape_mahalanobis", c.failure_shape_mahalanobis);
  f.read("init_hypotheses", c.init_hypotheses);
  f.read("init_jitter_scale", c.init_jitter_scale);
  f.read("init_jitter_shift", c.init_jitter_shift);
  if (c.max_iterations_per_level < 1)
    f.fail("max_iterations_per_level", fmt::format("must be >= 1, got {}", c.max_iterations_per_level));
  if (!(c.convergence_px > 0)) f.fail("convergence_px", fmt::format("must be > 0, got {}", c.convergence_px));
  if (!(c.shape_clamp_sigma > 0)) f.fail("shape_clamp_sigma", fmt::format("must be > 0, got {}", c.shape_clamp_sigma));
  if (!(c.failure_residual_rms > 0))
    f.fail("failure_residual_rms", fmt::format("must be > 0, got {}", c.failure_residual_rms));
  if (!(c.failure_shape_mahalanobis > 0))
    f.fail("failure_shape_mahalanobis", fmt::format("must be > 0, got {}", c.failure_shape_mahalanobis));
  if (c.init_hypotheses != 1 && c.init_hypotheses != 3 && c.init_hypotheses != 5)
    f.fail("init_hypotheses", fmt::format("must be 1, 3 or 5, got {}", c.init_hypotheses));
  if (!(c.init_jitter_scale >= 0 && c.init_jitter_scale < 0.5f))
    f.fail("init_jitter_scale", fmt::format("must be in [0, 0.5), got {}", c.init_jitter_scale));
  if (!(c.init_jitter_shift >= 0 && c.init_jitter_shift < 0.5f))
    f.fail("init_jitter_shift", fmt::format("must be in [0, 0.5), got {}", c.init_jitter_shift));
  return c;
}

IcAamFitter::IcAamFitter(std::shared_ptr<const AamModel> model, Config config)
    : model_(std::move(model)), config_(config) {
  if (!model_ || model_->levels.empty()) precondition_failed("IcAamFitter: a model with at least one level is required");
  const auto& tris = model_->shape.triangles();
  vertex_triangles_.assign(model_->shape.point_count(), {});
  for (std::size_t t = 0; t < tris.size() / 3; ++t)
    for (int k = 0; k < 3; ++k) vertex_triangles_[tris[3 * t + k]].push_back(static_cast<int>(t));
  // Per level and triangle: v0 and the inverse of [v1−v0, v2−v0], so that a
  // frame point's barycentric coordinates cost 6 multiply-adds.
  for (const AamLevel& l : model_->levels) {
    std::vector<float> inv(6 * (tris.size() / 3));
    for (std::size_t t = 0; t < tris.size() / 3; ++t) {
      const float* s = l.base_shape.data();
      const int i0 = tris[3 * t], i1 = tris[3 * t + 1], i2 = tris[3 * t + 2];
      const double a = s[2 * i1] - s[2 * i0], b = s[2 * i2] - s[2 * i0];
      const double c = s[2 * i1 + 1] - s[2 * i0 + 1], d = s[2 * i2 + 1] - s[2 * i0 + 1];
      const double det = a * d - b * c;
      inv[6 * t + 0] = static_cast<float>(d / det);
      inv[6 * t + 1] = static_cast<float>(-b / det);
      inv[6 * t + 2] = static_cast<float>(-c / det);
      inv[6 * t + 3] = static_cast<float>(a / det);
      inv[6 * t + 4] = s[2 * i0];
      inv[6 * t + 5] = s[2 * i0 + 1];
    }
    base_inverse_.push_back(std::move(inv));
  }
}

Landmarks IcAamFitter::initial_shape(const cv::Rect2f& box) const {
  const Similarity pose = model_->pose_from_box(box.x, box.y, box.width, box.height);
  const std::vector<float> p(model_->shape.component_count(), 0.0f);
  return Landmarks::from_interleaved(model_->shape.synthesize(pose, p));
}

AamFitResult IcAamFitter::fit(const cv::Mat& image, const Landmarks& initial, int start_level,
                              const AamShapeConstraint* constraint) const {
  const std::size_t points = model_->shape.point_count();
  if (initial.size() != points || initial.y.size() != initial.x.size())
    precondition_failed("IcAamFitter::fit: initial shape has {} points, the model {}", initial.size(), points);
  if (constraint && (constraint->target.size() != points || constraint->target.y.size() != points ||
                     constraint->weight.size() != points))
    precondition_failed("IcAamFitter::fit: the constraint has {} targets and {} weights, the model {} points",
                        constraint->target.size(), constraint->weight.size(), points);
  if (constraint && !(constraint->prior_scale >= 0.0f && std::isfinite(constraint->prior_scale)))
    precondition_failed("IcAamFitter::fit: the constraint's prior_scale must be finite and >= 0, got {}",
                        constraint->prior_scale);
  if (image.empty()) return {};
  return fit_gray(aam_detail::to_gray_u8(image), initial.interleaved(), start_level, constraint);
}

AamFitResult IcAamFitter::fit_from_box(const cv::Mat& image, const cv::Rect2f& box) const {
  if (image.empty() || model_->box_init.samples <= 0) return {};
  const cv::Mat gray = aam_detail::to_gray_u8(image);
  const std::vector<float> p(model_->shape.component_count(), 0.0f);
  const Similarity base = model_->pose_from_box(box.x, box.y, box.width, box.height);
  AamFitResult best;
  for (int h = 0; h < config_.init_hypotheses; ++h) {
    // Hypotheses: as detected; smaller/larger; shifted up/down (the
    // detector's vertical placement varies most with the face's proportions).
    Similarity pose = base;
    const float js = config_.init_jitter_scale, jt = config_.init_jitter_shift * box.width;
    if (h == 1 || h == 2) {
      const float f = h == 1 ? 1.0f - js : 1.0f + js;
      pose.a *= f;
      pose.b *= f;
    } else if (h == 3 || h == 4) {
      pose.ty += h == 3 ? -jt : jt;
    }
    AamFitResult r = fit_gray(gray, model_->shape.synthesize(pose, p), -1);
    if (h == 0 || (r.status != AamFitStatus::kFailed &&
                   (best.status == AamFitStatus::kFailed || r.residual_rms < best.residual_rms))) {
      const int total = best.iterations + r.iterations;
      best = std::move(r);
      best.iterations = total;  // the work done over all hypotheses
    } else {
      best.iterations += r.iterations;
    }
  }
  return best;
}

AamFitResult IcAamFitter::fit_gray(const cv::Mat& gray, std::vector<float> shape_xy, int start_level,
                                   const AamShapeConstraint* constraint) const {
  const AamModel& m = *model_;
  const ShapeModel& sm = m.shape;
  const auto& tris = sm.triangles();
  const std::size_t dim = sm.mean().size();
  const std::size_t n = sm.component_count();
  const std::size_t k = 4 + n;
  const int coarsest = static_cast<int>(m.levels.size()) - 1;
  const int first = start_level < 0 || start_level > coarsest ? coarsest : start_level;

  AamFitResult result;
  for (float v : shape_xy)
    if (!std::isfinite(v)) return result;
  std::vector<float> params(n), corners, crop_xy(dim), next_crop(dim), delta(dim), dp(k), appearance;
  Similarity pose;
  float mahalanobis = 0;
  bool converged = false;
  // Returns false if the shape has degenerated (scale zero or not finite).
  const auto project_onto_model = [&](std::vector<float>& xy) {
    sm.decompose(xy, pose, params);
    if (!(pose.scale() > 1e-3f) || !std::isfinite(pose.scale())) return false;
    mahalanobis = sm.mahalanobis(params);
    for (std::size_t j = 0; j < n; ++j) {
      const float limit = config_.shape_clamp_sigma * std::sqrt(sm.eigenvalues()[j]);
      params[j] = std::clamp(params[j], -limit, limit);
    }
    xy = sm.synthesize(pose, params);
    return true;
  };
  if (!project_onto_model(shape_xy)) return result;
  // The shape prior's centre in shape parameters (model units).
  const float prior_scale = constraint ? constraint->prior_scale : 1.0f;
  const std::vector<float> prior_centre = constraint && constraint->prior_at_start ? params : std::vector<float>(n, 0.0f);

  // Projected-out residual RMS at `xy_crop`, appearance parameters into `lambda`
  // (nullptr: not needed). Returns a negative value for a flat appearance.
  const auto residual_rms = [&](const cv::Mat& feature, const AamLevel& level, const std::vector<float>& xy_crop,
                                std::vector<float>* lambda) {
    const std::size_t pc = level.pixel_count() * level.channels;
    appearance.resize(pc);
    aam_detail::warp_to_frame(feature, level, tris, xy_crop, corners, appearance.data());
    if (!aam_detail::normalise_appearance(appearance.data(), pc)) return -1.0f;
    for (std::size_t q = 0; q < pc; ++q) appearance[q] -= level.mean_appearance[q];
    const std::size_t ma = level.appearance_components();
    if (lambda) lambda->assign(ma, 0.0f);
    double e2 = aam_detail::dot<double>(appearance.data(), appearance.data(), pc);
    for (std::size_t a = 0; a < ma + 2; ++a) {
      // The A_i, then the bias and gain directions: all orthonormal, so
      // |e − QQᵀe|² = |e|² − |Qᵀe|².
      const float* qa = a < ma ? level.appearance_basis.data() + a * pc : level.normalisation_basis.data() + (a - ma) * pc;
      const double d = aam_detail::dot<double>(qa, appearance.data(), pc);
      if (lambda && a < ma) (*lambda)[a] = static_cast<float>(d);
      e2 -= d * d;
    }
    return static_cast<float>(std::sqrt(std::max(0.0, e2) / static_cast<double>(pc)));
  };

  for (int li = first; li >= 0; --li) {
    const AamLevel& level = m.levels[li];
    const std::size_t pc = level.pixel_count() * level.channels;
    const aam_detail::FaceCrop crop =
        aam_detail::make_face_crop(gray, shape_xy, level.frame_scale / pose.scale(), m.crop_margin);
    if (crop.gray.empty()) return result;
    const cv::Mat feature = compute_feature_image(crop.gray, m.variant, m.features.at_level(li));
    aam_detail::image_to_crop(crop, shape_xy, crop_xy);
    appearance.resize(pc);
    const float* inv = base_inverse_[li].data();
    // Accept a level's result only if it lowers the objective: a diverging
    // fit (project-out IC has no step control) falls back to its start.
    const std::vector<float> start_xy = shape_xy;
    const Similarity start_pose = pose;
    const std::vector<float> start_params = params;
    const float start_mahalanobis = mahalanobis;
    const float start_rms = residual_rms(feature, level, crop_xy, nullptr);
    if (start_rms < 0) return result;
    converged = false;
    for (int it = 0; it < config_.max_iterations_per_level; ++it) {
      aam_detail::warp_to_frame(feature, level, tris, crop_xy, corners, appearance.data());
      if (!aam_detail::normalise_appearance(appearance.data(), pc)) return result;  // flat: nothing to fit
      // Δp = H⁻¹ SD'ᵀ (I(W(x;p)) − A0): the projected-out SD images make the
      // appearance variation drop out of the update (M&B eq. 44).
      for (std::size_t q = 0; q < pc; ++q) appearance[q] -= level.mean_appearance[q];
      for (std::size_t j = 0; j < k; ++j) dp[j] = aam_detail::dot(level.update_matrix.data() + j * pc, appearance.data(), pc);
      // Shape prior: + M·σ²Λ⁻¹·(p − p₀) with p in frame pixels (frame_scale × model units).
      for (std::size_t j = 0; j < k; ++j) {
        const float* g = level.prior_matrix.data() + j * k;
        float acc = 0;
        for (std::size_t i = 0; i < n; ++i) acc += g[4 + i] * (params[i] - prior_centre[i]);
        dp[j] += acc * level.frame_scale * prior_scale;
      }
      // W(x; Δp)⁻¹ to first order moves the base vertices by −Σ Δp_j b_j.
      std::fill(delta.begin(), delta.end(), 0.0f);
      for (std::size_t j = 0; j < k; ++j) {
        const float* b = sm.basis().data() + j * dim;
        for (std::size_t c = 0; c < dim; ++c) delta[c] -= dp[j] * b[c];
      }
      float max_move = 0;
      for (std::size_t v = 0; v < dim / 2; ++v) max_move = std::max(max_move, std::hypot(delta[2 * v], delta[2 * v + 1]));
      // Compose W(x;p) ∘ W(x;Δp)⁻¹ (M&B sec. 4.1.3): carry each displaced
      // base vertex through every triangle around it and average.
      for (std::size_t v = 0; v < dim / 2; ++v) {
        const float qx = level.base_shape[2 * v] + delta[2 * v];
        const float qy = level.base_shape[2 * v + 1] + delta[2 * v + 1];
        float sx = 0, sy = 0;
        for (int t : vertex_triangles_[v]) {
          const float* g = inv + 6 * t;
          const float ux = qx - g[4], uy = qy - g[5];
          const float b1 = g[0] * ux + g[1] * uy, b2 = g[2] * ux + g[3] * uy, b0 = 1.0f - b1 - b2;
          const int i0 = tris[3 * t], i1 = tris[3 * t + 1], i2 = tris[3 * t + 2];
          sx += b0 * crop_xy[2 * i0] + b1 * crop_xy[2 * i1] + b2 * crop_xy[2 * i2];
          sy += b0 * crop_xy[2 * i0 + 1] + b1 * crop_xy[2 * i1 + 1] + b2 * crop_xy[2 * i2 + 1];
        }
        const float inv_count = 1.0f / static_cast<float>(vertex_triangles_[v].size());
        next_crop[2 * v] = sx * inv_count;
        next_crop[2 * v + 1] = sy * inv_count;
      }
      aam_detail::crop_to_image(crop, next_crop, shape_xy);
      ++result.iterations;
      if (constraint) {
        // The constraint's proximal step, vertex by vertex, in image pixels.
        for (std::size_t v = 0; v < dim / 2; ++v) {
          const float kv = constraint->weight[v];
          if (!(kv > 0.0f)) continue;
          shape_xy[2 * v] = (shape_xy[2 * v] + kv * constraint->target.x[v]) / (1.0f + kv);
          shape_xy[2 * v + 1] = (shape_xy[2 * v + 1] + kv * constraint->target.y[v]) / (1.0f + kv);
        }
      }
      if (!project_onto_model(shape_xy)) return result;
      if (constraint) {
        // The appearance step alone never vanishes while the constraint
        // pulls against it: converged means the constrained shape stopped.
        max_move = 0;
        for (std::size_t c = 0; c + 1 < dim; c += 2) {
          next_crop[c] = crop_xy[c];
          next_crop[c + 1] = crop_xy[c + 1];
        }
        aam_detail::image_to_crop(crop, shape_xy, crop_xy);
        for (std::size_t v = 0; v < dim / 2; ++v)
          max_move = std::max(max_move, std::hypot(crop_xy[2 * v] - next_crop[2 * v], crop_xy[2 * v + 1] - next_crop[2 * v + 1]));
      } else {
        aam_detail::image_to_crop(crop, shape_xy, crop_xy);
      }
      if (max_move < config_.convergence_px) {
        converged = true;
        break;
      }
    }
    float rms = residual_rms(feature, level, crop_xy, li == 0 ? &result.appearance_params : nullptr);
    if (rms < 0) return result;
    if (rms > start_rms) {
      shape_xy = start_xy;
      pose = start_pose;
      params = start_params;
      mahalanobis = start_mahalanobis;
      aam_detail::image_to_crop(crop, shape_xy, crop_xy);
      rms = residual_rms(feature, level, crop_xy, li == 0 ? &result.appearance_params : nullptr);
      converged = false;
    }
    result.residual_rms = rms;
  }
  result.status = converged ? AamFitStatus::kConverged : AamFitStatus::kMaxIterations;
  result.landmarks = Landmarks::from_interleaved(shape_xy);
  result.pose = pose;
  result.shape_params = params;
  result.shape_mahalanobis = mahalanobis;
  const bool implausible =
      result.residual_rms > config_.failure_residual_rms || mahalanobis > config_.failure_shape_mahalanobis;
  result.failed = implausible;
  result.confidence = implausible ? 0.0f : 1.0f - result.residual_rms / config_.failure_residual_rms;
  return result;
}

}  // namespace facestream
