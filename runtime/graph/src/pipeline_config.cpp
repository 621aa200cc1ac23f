#include "facestream/runtime/pipeline_config.h"

#include <fmt/format.h>

#include "facestream/core/data_root.h"

namespace facestream {
namespace {

void make_absolute(std::filesystem::path& p) { p = resolve_project_path(p); }

}  // namespace

PipelineConfig PipelineConfig::from_config(const ConfigNode& root) {
  PipelineConfig c;
  const ConfigNode p = root.child("pipeline");
  if (const auto s = p.optional_child("source")) {
    s->read_enum("kind", c.source.kind,
                 {{"replay", Source::Kind::kReplay}, {"v4l2", Source::Kind::kV4l2}, {"network", Source::Kind::kNetwork}});
    if (c.source.kind == Source::Kind::kNetwork) c.source.network = network::ReceiveConfig::from_config(s->child("network"));
    s->read("sequence", c.source.sequence);
    std::string mode = c.source.realtime ? "realtime" : "fast";
    s->read("mode", mode);
    if (mode != "realtime" && mode != "fast") s->fail("mode", "unknown value '" + mode + "' (accepted: realtime, fast)");
    c.source.realtime = mode == "realtime";
    s->read("loop", c.source.loop);
    s->read("frames", c.source.frames);
    std::uint64_t prefetch = c.source.prefetch_frames;
    s->read("prefetch_frames", prefetch);
    if (prefetch > 64) s->fail("prefetch_frames", "must be in [0, 64]");
    c.source.prefetch_frames = static_cast<std::size_t>(prefetch);
    s->read("max_lateness_ms", c.source.max_lateness_ms);
    if (!(c.source.max_lateness_ms >= 0)) s->fail("max_lateness_ms", "must be >= 0");
    s->read("capture_config", c.source.capture_config);
    s->read("calibration", c.source.calibration);
    s->read("fov_y_deg", c.source.fov_y_deg);
    if (!(c.source.fov_y_deg > 5 && c.source.fov_y_deg < 150)) s->fail("fov_y_deg", "must be in (5, 150)");
  }
  if (const auto s = p.optional_child("sync")) {
    s->read("tolerance_periods", c.sync_tolerance_periods);
    s->read("stall_periods", c.sync_stall_periods);
    if (!(c.sync_tolerance_periods > 0 && c.sync_tolerance_periods <= 1))
      s->fail("tolerance_periods", fmt::format("must be in (0, 1], got {}", c.sync_tolerance_periods));
    if (!(c.sync_stall_periods > c.sync_tolerance_periods))
      s->fail("stall_periods", "must exceed tolerance_periods");
  }
  std::uint64_t in_flight = c.max_in_flight, warmup = c.warmup_frames;
  p.read("max_in_flight", in_flight);
  p.read("warmup_frames", warmup);
  if (in_flight < 1 || in_flight > 64) p.fail("max_in_flight", "must be in [1, 64]");
  c.max_in_flight = static_cast<std::size_t>(in_flight);
  c.warmup_frames = static_cast<std::size_t>(warmup);
  p.read("heap_trim_interval_s", c.heap_trim_interval_s);
  if (!(c.heap_trim_interval_s >= 0)) p.fail("heap_trim_interval_s", "must be >= 0 (0 = never)");
  if (const auto t = p.optional_child("tracking")) {
    t->read("aam_config", c.aam_config);
    t->read("aam_model", c.aam_model);
    t->read("fit_failure_residual_rms", c.fit_failure_residual_rms);
    t->read("max_gap_frames", c.max_gap_frames);
    if (t->has("method")) {
      std::string method;
      t->read("method", method);
      if (method == "multiview") c.tracking_method = PipelineConfig::TrackingMethod::kMultiView;
      else if (method == "per_camera") c.tracking_method = PipelineConfig::TrackingMethod::kPerCamera;
      else t->fail("method", "must be multiview or per_camera");
    }
    if (const auto m = t->optional_child("multiview")) c.multiview = MultiViewTrackerConfig::from_config(*m);
    if (c.max_gap_frames < 1) t->fail("max_gap_frames", "must be >= 1");
    if (!(c.fit_failure_residual_rms > 0)) t->fail("fit_failure_residual_rms", "must be > 0");
  }
  if (const auto m = p.optional_child("model")) {
    c.face = FaceModelConfig::from_config(*m, c.face);
    m->read("seed", c.face_seed);
  }
  if (const auto f = p.optional_child("fusion")) c.fusion = LandmarkFusionConfig::from_config(*f);
  p.read("pose_anchors_ibug", c.pose_anchors_ibug);
  for (int i : c.pose_anchors_ibug)
    if (i < 0 || i >= 68) p.fail("pose_anchors_ibug", fmt::format("iBUG index {} outside [0, 68)", i));
  if (p.has("features")) c.features = FeatureRegionConfig::from_config(p);
  if (const auto m = p.optional_child("model_frame")) c.model_frame = ModelLabelConfig::from_config(*m);
  if (const auto r = p.optional_child("resample")) {
    r->read("config", c.resample_config);
    std::uint64_t target = c.target_splats;
    r->read("target_splats", target);
    if (target < 100) r->fail("target_splats", "must be >= 100");
    r->read("min_interval_ms", c.resample_min_interval_ms);
    if (!(c.resample_min_interval_ms >= 0)) r->fail("min_interval_ms", "must be >= 0");
    r->read("thread_nice", c.resample_nice);
    if (c.resample_nice < 0 || c.resample_nice > 19) r->fail("thread_nice", "must be in [0, 19]");
    c.target_splats = static_cast<std::size_t>(target);
    r->read_enum("positions", c.resample_positions,
                 {{"input", SpectralPositions::kInput}, {"surface", SpectralPositions::kSurface}, {"sampler", std::nullopt}});
  }
  if (const auto r = p.optional_child("render")) {
    r->read("config", c.render_config);
    r->read_enum("method", c.render_method,
                 {{"splat", SplatMethod::kSplat}, {"compute", SplatMethod::kCompute}, {"points", SplatMethod::kPoints}});
    r->read("view_camera", c.view_camera);
    if (c.view_camera < 0) r->fail("view_camera", "must be >= 0");
    r->read("scale", c.render_scale);
    r->read("max_hole_px", c.render_max_hole_px);
    r->read("cull_back_facing", c.render_cull_back_facing);
    r->read("point_size_px", c.render_point_size_px);
    if (c.render_point_size_px != -1.0f && !(c.render_point_size_px >= 1.0f && c.render_point_size_px <= 64.0f))
      r->fail("point_size_px", fmt::format("must be -1 or in [1, 64], got {}", c.render_point_size_px));
    if (c.render_max_hole_px < -1 || c.render_max_hole_px > 64) r->fail("max_hole_px", "must be in [-1, 64]");
    r->read("llvmpipe_threads", c.llvmpipe_threads);
    if (c.llvmpipe_threads < -1 || c.llvmpipe_threads > 64) r->fail("llvmpipe_threads", "must be in [-1, 64]");
    if (!(c.render_scale > 0 && c.render_scale <= 1)) r->fail("scale", fmt::format("must be in (0, 1], got {}", c.render_scale));
  }
  if (const auto o = p.optional_child("output")) {
    o->read("side_by_side", c.side_by_side);
    o->read("video_codec", c.video_codec);
    if (c.video_codec != "mjpeg" && c.video_codec != "ffv1")
      o->fail("video_codec", "unknown value '" + c.video_codec + "' (accepted: mjpeg, ffv1)");
    o->read("video_height_px", c.video_height_px);
    if (c.video_height_px < 0 || c.video_height_px > 4320) o->fail("video_height_px", "must be in [0, 4320] (0: the camera's height)");
    o->read("window_width", c.window_width);
    o->read("window_height", c.window_height);
    if (c.window_width < 64 || c.window_height < 64) o->fail("window_width", "windows must be at least 64x64 pixels");
  }
  if (const auto a = p.optional_child("avatar")) {
    a->read("enabled", c.avatar.enabled);
    if (const auto f = a->optional_child("fit")) c.avatar.fit = ExpressionFitter::Config::from_config(*f);
    a->read_enum("fit_from", c.avatar.fit_from, {{"world", Avatar::FitFrom::kWorld}, {"pixels", Avatar::FitFrom::kPixels}});
    a->read("ignore_ibug", c.avatar.ignore_ibug);
    for (int i : c.avatar.ignore_ibug)
      if (i < 0 || i >= 68) a->fail("ignore_ibug", fmt::format("iBUG index {} outside [0, 68)", i));
    a->read("identity", c.avatar.identity);
    a->read("identity_weight", c.avatar.identity_weight);
    if (c.avatar.identity < -1 || c.avatar.identity > 9) a->fail("identity", "must be -1 (generic) or 0 ... 9");
  }
  for (auto* path : {&c.source.sequence, &c.source.capture_config, &c.source.calibration, &c.aam_config, &c.aam_model,
                     &c.resample_config, &c.render_config})
    make_absolute(*path);
  return c;
}

RenderConfig PipelineConfig::live_render_config(RenderConfig base) const {
  if (render_max_hole_px >= 0) base.hole_fill.max_hole_px = render_max_hole_px;
  if (render_cull_back_facing) base.culling.back_facing = true;
  if (render_point_size_px > 0) base.points.point_size_px = render_point_size_px;
  return base;
}

PipelineConfig PipelineConfig::load(const std::filesystem::path& file) {
  const ConfigNode root = ConfigNode::load_file(file);
  PipelineConfig c = from_config(root);
  root.reject_unknown_keys();
  return c;
}

}  // namespace facestream
