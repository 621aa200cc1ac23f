#include "facestream/runtime/feature_adaptive_chain.h"

#include <chrono>
#include <cmath>

#include <glm/geometric.hpp>
#include <opencv2/imgproc.hpp>

#include "facestream/core/data_root.h"
#include "facestream/core/error.h"
#include "facestream/resample/color_regression.h"

namespace facestream {

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

glm::dvec3 axis_from_name(const ConfigNode& node, const std::string& name) {
  if (name == "+z") return {0, 0, 1};
  if (name == "-z") return {0, 0, -1};
  if (name == "+x") return {1, 0, 0};
  if (name == "-x") return {-1, 0, 0};
  node.fail("front_axis", "unknown axis '" + name + "' (accepted: +z, -z, +x, -x)");
}

}  // namespace

FeatureAdaptiveChainConfig FeatureAdaptiveChainConfig::from_config(const ConfigNode& root) {
  FeatureAdaptiveChainConfig c;
  const ConfigNode node = root.child("chain");
  if (node.has("views")) {
    c.views.clear();
    for (const ConfigNode& v : node.children("views")) {
      ChainView view;
      v.require("id", view.id);
      v.read("yaw_deg", view.yaw_deg);
      v.read("pitch_deg", view.pitch_deg);
      if (std::abs(view.yaw_deg) > 90 || std::abs(view.pitch_deg) > 60)
        v.fail("yaw_deg", "views must face the subject: |yaw_deg| <= 90 and |pitch_deg| <= 60");
      c.views.push_back(view);
    }
    if (c.views.empty()) node.fail("views", "needs at least one view");
  }
  node.read("width_px", c.width_px);
  node.read("height_px", c.height_px);
  node.read("fov_y_deg", c.fov_y_deg);
  node.read("target_rel", c.target_rel);
  node.read("frame_height_m", c.frame_height_m);
  node.read("front_axis", c.front_axis);
  (void)axis_from_name(node, c.front_axis);
  node.read("aam_model", c.aam_model);
  node.read_enum("render_method", c.render_method,
                 {{"splat", SplatMethod::kSplat}, {"compute", SplatMethod::kCompute}, {"points", SplatMethod::kPoints}});
  node.read("min_fit_confidence", c.min_fit_confidence);
  node.read("fit_failure_residual_rms", c.fit_failure_residual_rms);
  if (!(c.fit_failure_residual_rms > 0))
    node.fail("fit_failure_residual_rms", fmt::format("must be > 0, got {}", c.fit_failure_residual_rms));
  if (c.width_px < 64 || c.height_px < 64) node.fail("width_px", "views must be at least 64×64 pixels");
  if (!(c.fov_y_deg > 1 && c.fov_y_deg < 120)) node.fail("fov_y_deg", fmt::format("must be in (1, 120), got {}", c.fov_y_deg));
  if (c.target_rel.size() != 3) node.fail("target_rel", "expected 3 values (x, y, z relative to the bounding box)");
  if (!(c.frame_height_m > 0)) node.fail("frame_height_m", fmt::format("must be > 0, got {}", c.frame_height_m));
  if (!(c.min_fit_confidence >= 0 && c.min_fit_confidence <= 1))
    node.fail("min_fit_confidence", fmt::format("must be in [0, 1], got {}", c.min_fit_confidence));
  c.features = FeatureRegionConfig::from_config(root);
  return c;
}

FeatureAdaptiveChainConfig FeatureAdaptiveChainConfig::load(const std::filesystem::path& file) {
  const ConfigNode root = ConfigNode::load_file(file);
  FeatureAdaptiveChainConfig c = from_config(root);
  root.reject_unknown_keys();
  c.aam_model = resolve_project_path(c.aam_model);
  return c;
}

std::vector<PinholeCamera> chain_cameras(const FeatureAdaptiveChainConfig& config, const Bounds& bounds) {
  const glm::dvec3 front = config.front_axis == "+z"   ? glm::dvec3(0, 0, 1)
                           : config.front_axis == "-z" ? glm::dvec3(0, 0, -1)
                           : config.front_axis == "+x" ? glm::dvec3(1, 0, 0)
                                                       : glm::dvec3(-1, 0, 0);
  const glm::dvec3 up(0, 1, 0);
  // The subject's left, as seen by a camera in front of it (x right in the image).
  const glm::dvec3 left = glm::cross(up, front);
  const glm::dvec3 target = glm::dvec3(bounds.min) + glm::dvec3(config.target_rel[0], config.target_rel[1],
                                                                 config.target_rel[2]) * glm::dvec3(bounds.extent());
  const double distance = 0.5 * config.frame_height_m / std::tan(0.5 * config.fov_y_deg * M_PI / 180.0);
  std::vector<PinholeCamera> cameras;
  for (const ChainView& view : config.views) {
    const double yaw = view.yaw_deg * M_PI / 180.0, pitch = view.pitch_deg * M_PI / 180.0;
    const glm::dvec3 horizontal = std::cos(yaw) * front + std::sin(yaw) * left;
    const glm::dvec3 direction = std::cos(pitch) * horizontal + std::sin(pitch) * up;
    cameras.push_back(PinholeCamera::look_at(target + distance * direction, target, up, config.fov_y_deg,
                                             config.width_px, config.height_px, view.id));
  }
  return cameras;
}

cv::Mat render_bgr(SplatRenderer& renderer, const PinholeCamera& camera, SplatMethod method, cv::Mat* point_index) {
  renderer.render(camera, method);
  const RenderImages images = renderer.read_images(point_index ? ReadBack::kColorDepthIndex : ReadBack::kColor);
  cv::Mat rgba(images.height, images.width, CV_8UC4, const_cast<glm::u8vec4*>(images.color.data()));
  cv::Mat bgr;
  cv::cvtColor(rgba, bgr, cv::COLOR_RGBA2BGR);
  if (point_index) {
    point_index->create(images.height, images.width, CV_32SC1);
    for (int y = 0; y < images.height; ++y) {
      std::int32_t* row = point_index->ptr<std::int32_t>(y);
      for (int x = 0; x < images.width; ++x) {
        const std::uint32_t i = images.index[images.pixel(x, y)];
        row[x] = i == RenderImages::kNoSample ? -1 : static_cast<std::int32_t>(i);
      }
    }
  }
  return bgr;
}

FeatureLabelling label_features(const Surfels& cloud, const FeatureAdaptiveChainConfig& config,
                                SplatRenderer& renderer, const IcAamFitter& fitter, FaceDetector& detector,
                                const ProgressFn& progress) {
  cloud.validate();
  if (cloud.empty()) precondition_failed("label_features: empty cloud");
  FeatureLabelling out;
  out.cloud = cloud;
  const auto cameras = chain_cameras(config, bounds_of(cloud.positions));

  // 1. Frame buffers with point-index images.
  auto t0 = std::chrono::steady_clock::now();
  renderer.upload(cloud);
  for (std::size_t v = 0; v < cameras.size(); ++v) {
    ChainViewResult view;
    view.camera = cameras[v];
    view.rendered_bgr = render_bgr(renderer, view.camera, config.render_method, &view.point_index);
    out.views.push_back(std::move(view));
    report(progress, 0.3 * static_cast<double>(v + 1) / static_cast<double>(cameras.size()), "render views");
  }
  out.seconds_render = seconds_since(t0);

  // 2. Viola–Jones, then the AAM from the detection box, per view.
  t0 = std::chrono::steady_clock::now();
  std::size_t faces = 0, fitted = 0;
  std::string fit_summary;
  for (ChainViewResult& view : out.views) {
    const auto box = detector.detect_largest(view.rendered_bgr);
    if (!box) {
      fit_summary += fmt::format(" {}: no face;", view.camera.id);
      continue;
    }
    ++faces;
    view.face_found = true;
    view.face_box = *box;
    view.fit = fitter.fit_from_box(view.rendered_bgr, *box);
    view.used = !view.fit.failed && view.fit.confidence >= config.min_fit_confidence;
    fit_summary += fmt::format(" {}: residual {:.3f}, confidence {:.2f}, {} iterations{};", view.camera.id,
                               view.fit.residual_rms, view.fit.confidence, view.fit.iterations,
                               view.used ? "" : " (rejected)");
    if (view.used) ++fitted;
  }
  out.seconds_fit = seconds_since(t0);
  report(progress, 0.6, "detect and fit");
  if (faces == 0)
    fail(ErrorCode::kDetection,
         "no face detected in any of the {} rendered views (cascade {}); check chain.target_rel, "
         "chain.frame_height_m and chain.front_axis in the config so the views frame the face",
         out.views.size(), detector.config().cascade_path.string());
  if (fitted == 0)
    fail(ErrorCode::kFit, "the AAM fit did not converge with confidence >= {} in any view:{}",
         config.min_fit_confidence, fit_summary);

  // 3–4. Regions per view, through the index images onto the points.
  t0 = std::chrono::steady_clock::now();
  std::vector<LabelledView> labelled;
  for (ChainViewResult& view : out.views) {
    if (!view.used) continue;
    view.labels = rasterize_feature_labels(feature_polygons(view.fit.landmarks, config.features),
                                           view.rendered_bgr.size(), config.features);
    labelled.push_back({view.labels, view.point_index});
  }
  out.stats = label_points(out.cloud, labelled, config.features);
  out.seconds_label = seconds_since(t0);
  report(progress, 1.0, "label points");
  if (out.stats.feature_points() == 0)
    fail(ErrorCode::kFit, "no point received a feature label ({} points seen in {} fitted views)", out.stats.seen,
         labelled.size());
  return out;
}

Surfels simplify_with_weights(const Surfels& labelled, const SampleTarget& target, const ResampleConfig& resample,
                              SpectralSampling* sampling, double* seconds_color, const ProgressFn& progress) {
  if (!labelled.has_weights()) precondition_failed("simplify_with_weights: the cloud carries no weights");
  SpectralSampling s = SpectralSampler(resample.spectral)(labelled, target, progress);
  Surfels out = sampled_points(labelled, s);
  const auto t0 = std::chrono::steady_clock::now();
  if (labelled.has_colors()) {
    const KernelBandwidths kernel{s.sigma_p_mm, resample.spectral.sigma_n, resample.spectral.sigma_c_rgb};
    // eq. 5 at the samples' own positions, normals and weights (input
    // points or, with positions: surface, new ones).
    out.colors = to_srgb8(regress_colors(labelled, out, kernel, resample.color_regression, progress).colors);
  }
  if (seconds_color) *seconds_color = seconds_since(t0);
  if (sampling) *sampling = std::move(s);
  return out;
}

cv::Mat draw_view_overlay(const ChainViewResult& view) {
  cv::Mat out = view.rendered_bgr.clone();
  if (!view.labels.empty()) {
    // BGR tints: eyes blue, brows green, lips red; skin left as rendered.
    const cv::Scalar tint[5] = {{0, 0, 0}, {0, 0, 0}, {255, 120, 0}, {0, 200, 0}, {0, 0, 255}};
    cv::Mat layer = out.clone();
    for (int label = 2; label <= 4; ++label) layer.setTo(tint[label], view.labels == label);
    cv::addWeighted(out, 0.6, layer, 0.4, 0.0, out);
  }
  if (view.face_found) cv::rectangle(out, view.face_box, {0, 255, 255}, 1);
  const Landmarks& l = view.fit.landmarks;
  if (l.size() == imm::kPointCount) {
    for (const imm::Range& path : imm::kPaths) {
      std::vector<cv::Point> polyline;
      for (std::size_t i = path.begin; i < path.begin + path.count; ++i)
        polyline.emplace_back(cvRound(l.x[i]), cvRound(l.y[i]));
      const bool closed = path.begin == imm::kLeftEye.begin || path.begin == imm::kRightEye.begin ||
                          path.begin == imm::kMouth.begin;
      cv::polylines(out, polyline, closed, {255, 255, 255}, 1, cv::LINE_AA);
    }
    for (std::size_t i = 0; i < l.size(); ++i)
      cv::circle(out, {cvRound(l.x[i]), cvRound(l.y[i])}, 2, {0, 0, 255}, cv::FILLED, cv::LINE_AA);
  }
  cv::putText(out, fmt::format("{}: {}", view.camera.id,
                               !view.face_found ? "no face" : view.used ? "fitted" : "fit rejected"),
              {8, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.55, {0, 0, 0}, 1, cv::LINE_AA);
  return out;
}

}  // namespace facestream
