// PipelineConfig: everything `facestream run CONFIG` reads (the `pipeline:`
// section; configs/demo.yaml is the shipped example, every key there with
// its unit). Relative paths are relative to the project root, like the
// other configs.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "facestream/core/config.h"
#include "facestream/avatar/expression_fitter.h"
#include "facestream/avatar/face_model_config.h"
#include "facestream/features/feature_regions.h"
#include "facestream/features/model_labels.h"
#include "facestream/gpu/render_config.h"
#include "facestream/network/rtp_camera.h"
#include "facestream/resample/spectral_sampler.h"
#include "facestream/track/landmark_fusion.h"
#include "facestream/track/multiview_face_tracker.h"

namespace facestream {

struct PipelineConfig {
  /// pipeline.source: where frames come from.
  struct Source {
    enum class Kind { kReplay, kV4l2, kNetwork } kind = Kind::kReplay;  ///< replay | v4l2 | network
    std::filesystem::path sequence = "out/demo/sequence";     ///< replay: a recorded sequence directory
    bool realtime = true;            ///< replay: mode realtime (recorded rhythm) | fast (as fast as the graph takes them)
    bool loop = false;               ///< replay: start again at the end
    std::uint64_t frames = 0;        ///< frames per camera, 0 = all (live: until stopped)
    std::size_t prefetch_frames = 2; ///< replay: frames decoded ahead per camera, [0, 64]
    /// replay, realtime: a frame this late (milliseconds past its recorded
    /// time) is dropped ("source_skipped"), undecoded where possible, as a live
    /// camera overruns; 0 = deliver every frame however late.
    double max_lateness_ms = 66.0;
    /// v4l2: the `capture:` section of this file lists the cameras
    /// (configs/capture.yaml); their calibration comes from `calibration`
    /// (a sequence.yaml with matching camera ids) or, if empty, from
    /// `fov_y_deg` with every camera at the world origin.
    std::filesystem::path capture_config = "configs/capture.yaml";
    /// network: the `network:` block, cameras on capture hosts running
    /// `facestream send` (configs/network.yaml); calibration and fov_y_deg
    /// as for v4l2.
    network::ReceiveConfig network;
    std::filesystem::path calibration;
    double fov_y_deg = 55.0;
  } source;
  /// pipeline.sync: nearest match within tolerance_periods · frame period;
  /// a camera lagging by more than stall_periods is left out until it catches up.
  double sync_tolerance_periods = 0.5;
  double sync_stall_periods = 3.0;
  std::size_t max_in_flight = 2;     ///< pipeline.max_in_flight: synchronised sets between sync and render, ≥ 1
  std::size_t warmup_frames = 15;    ///< pipeline.warmup_frames: left out of the latency summaries
  /// pipeline.heap_trim_interval_s: seconds between two returns of freed heap
  /// pages to the system (glibc malloc_trim), ≥ 0, 0 = never. The renderer's
  /// driver (Mesa llvmpipe: tens of thousands of short-lived allocations a
  /// frame) and the kNN searches churn the per-thread malloc arenas, which
  /// keep freed pages resident: without trimming, resident memory creeps up
  /// by ~0.2 MiB a minute while the live heap stays flat (measured with
  /// heaptrack).
  double heap_trim_interval_s = 10.0;
  /// pipeline.tracking
  std::filesystem::path aam_config = "configs/aam.yaml";    ///< detect + aam.fit + aam.tracker
  std::filesystem::path aam_model = "out/aam/dog.model";    ///< a model from `facestream aam train`
  /// pipeline.tracking.max_gap_frames: a camera whose last tracked frame is
  /// further back than this (frames dropped in between) is re-detected, ≥ 1.
  std::uint64_t max_gap_frames = 3;
  float fit_failure_residual_rms = 1.0f;  ///< replaces aam.fit.failure_residual_rms, > 0: above it a tracked frame is re-detected
  /// pipeline.tracking.method: multiview (one 3D face fitted in every
  /// camera at once, facestream/track/multiview_face_tracker.h; its
  /// expression weights drive the avatar) | per_camera (a 2D AAM tracker per
  /// camera, then fusion and, for the avatar, a fit to the fused landmarks).
  enum class TrackingMethod { kMultiView, kPerCamera };
  TrackingMethod tracking_method = TrackingMethod::kPerCamera;
  MultiViewTrackerConfig multiview;  ///< pipeline.tracking.multiview
  /// pipeline.model: the head-frame point model that is labelled, simplified
  /// and rendered (facestream/avatar/deformable_face.h): FaceModelConfig's
  /// keys (model, points, imm_image, texture_px) and the sampling seed. For a
  /// rig recording, the rig's own face (configs/rig-2cam.yaml rig.face, seed).
  FaceModelConfig face;
  std::uint64_t face_seed = 7;
  /// pipeline.fusion + pipeline.pose_anchors_ibug: iBUG-68 landmarks whose
  /// IMM partners fix the head pose (eye corners and nose: they do not move
  /// with expressions).
  LandmarkFusionConfig fusion;
  std::vector<int> pose_anchors_ibug{27, 33, 36, 39, 42, 45, 48, 54};
  /// pipeline.features (FeatureRegionConfig keys) and its model_frame block.
  FeatureRegionConfig features;
  ModelLabelConfig model_frame;
  /// pipeline.resample
  std::filesystem::path resample_config = "configs/resample.yaml";
  std::size_t target_splats = 20000;  ///< pipeline.resample.target_splats: samples of the first full pass, ≥ 100
  /// pipeline.resample.min_interval_ms: least time between the starts of two
  /// incremental passes, ≥ 0. Changes arriving in between are merged into the
  /// next pass; the interval leaves CPU to tracking and rendering.
  double resample_min_interval_ms = 250.0;
  /// pipeline.resample.thread_nice: the nice value of the re-sampling
  /// thread, [0, 19]. A pass takes a few hundred milliseconds of one core;
  /// at 19 it runs on what tracking and rendering leave, so it never starves
  /// them (the drawn samples get older instead: `counts.sample_age_frames`).
  int resample_nice = 19;
  /// pipeline.resample.positions: where the live samples lie, overriding the
  /// sampler config's `positions`: input (the input points), surface (moved
  /// over the surface, issue 26) or sampler (the config's own). Input by
  /// default: moving an update's ~10k new samples cost the stream's
  /// incremental pass 5x its time (realtime rig-2cam, p50 338 vs 68 ms) and
  /// the drawn samples three times the age (15 vs 5 frames), at 30 fps either way.
  std::optional<SpectralPositions> resample_positions = SpectralPositions::kInput;
  /// pipeline.render
  std::filesystem::path render_config = "configs/render.yaml";
  SplatMethod render_method = SplatMethod::kSplat;
  int view_camera = 0;                ///< the calibrated camera whose viewpoint the model is drawn from
  double render_scale = 1.0;          ///< pipeline.render.scale: render size as a fraction of that camera's, (0, 1]
  /// pipeline.render.max_hole_px: replaces render.hole_fill.max_hole_px for
  /// the live render, pixels; −1 keeps the render config's. A small live
  /// render of ~23k 3-px points has gaps of up to ~4 px where the deformed
  /// skin stretches or turns away, and the resolve's hole walk costs in
  /// proportion to this reach.
  int render_max_hole_px = -1;
  /// pipeline.render.cull_back_facing: true turns render.culling.back_facing
  /// on for the live render (false keeps the render config's). The head
  /// model is an oriented mesh, so its back-facing surfels (the inner lining
  /// of the lips, the back of the head) are never the visible surface; drawn
  /// two-sided they show through pixel gaps of a sparse sample set as dark
  /// speckles on lips and forehead.
  bool render_cull_back_facing = false;
  /// pipeline.render.point_size_px: replaces render.points.point_size_px
  /// for the live render, pixels, [1, 64]; −1 keeps the render config's.
  /// Poisson-even samples of ~23k on a head at 320×240 lie up to ~3 px
  /// apart: 2-pixel points leave gaps that show the mouth's gums and teeth
  /// behind the lips (tests/runtime avatar_render_test measures it).
  float render_point_size_px = -1.0f;
  /// pipeline.render.llvmpipe_threads: Mesa llvmpipe's rasteriser threads
  /// (LP_NUM_THREADS), −1 = Mesa's default (one per core). 0 rasterises on
  /// the render thread itself: on two cores shared with tracking, llvmpipe's
  /// own threads cost more in hand-offs than they gain (measured: the points
  /// pass of 23.6k splats at 320×240 in 4.4 ms on one thread, 6.8–8 ms with
  /// one or two). Mesa reads it when the process creates its first GL
  /// context, so it applies only if the environment does not set it and the
  /// pipeline's context is the first; a GPU driver ignores it.
  int llvmpipe_threads = -1;
  /// pipeline.output
  bool side_by_side = true;           ///< video frames: camera view with landmarks | render (else the render only)
  std::string video_codec = "mjpeg";  ///< mjpeg | ffv1 (Matroska)
  /// Video frames' height, pixels (0: the camera image's). Side by side, the
  /// camera view is scaled to it and the render drawn at it, so at the
  /// render's own height nothing is upscaled and the encoder sees a quarter
  /// of a full-size frame's pixels.
  int video_height_px = 0;
  int window_width = 1280;            ///< --window size, pixels
  int window_height = 480;
  /// pipeline.avatar: expression-driven avatar. When enabled, the 53 ICT
  /// expression weights and the head pose are fitted to the fused landmarks
  /// every frame (stages/avatar) and the simplified model is drawn deformed
  /// by them; otherwise the model stays neutral and follows the head pose.
  struct Avatar {
    bool enabled = false;
    ExpressionFitter::Config fit;  ///< pipeline.avatar.fit (see expression_fitter.h)
    /// pipeline.avatar.fit_from: `world` fits the fused 3D landmarks when two
    /// or more cameras tracked (fit_3d), `pixels` always fits the 2D landmarks
    /// of the first tracked camera (fit_2d); one camera always uses pixels.
    enum class FitFrom { kWorld, kPixels } fit_from = FitFrom::kWorld;
    /// pipeline.avatar.ignore_ibug: iBUG-68 landmarks left out of the fit:
    /// the jaw's sides, which a 68-point AAM places worst (the face's
    /// silhouette). An IMM-58 model's jaw is never fitted, whatever this
    /// lists: its contour is spaced unlike iBUG's 2–14 (replay/RIG.md;
    /// LandmarkCorrespondence::at_the_ibug_point).
    std::vector<int> ignore_ibug{2, 3, 4, 5, 11, 12, 13, 14};
    int identity = -1;             ///< ICT identity shape 0 … 9, −1 = the generic face
    float identity_weight = 1.0f;  ///< its weight, unitless
  } avatar;

  /// The render config of the live render: `base` (the file render_config
  /// names) with pipeline.render's overrides (max_hole_px,
  /// cull_back_facing, point_size_px) applied.
  RenderConfig live_render_config(RenderConfig base) const;

  /// Reads `pipeline:` of `root` (absent keys keep the defaults above;
  /// unknown keys are errors naming file and line).
  static PipelineConfig from_config(const ConfigNode& root);
  static PipelineConfig load(const std::filesystem::path& file);
};

}  // namespace facestream
