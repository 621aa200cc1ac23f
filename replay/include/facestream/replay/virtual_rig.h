// VirtualRig: renders a recorded sequence from N calibrated virtual cameras
// looking at an animated, expressive face, with ground truth (replay/RIG.md).
//
// What is simulated, per frame t = i / fps:
//  * the face: the ICT FaceKit model (26,719 vertices, 53 ARKit expression
//    shapes, 68 Multi-PIE landmark vertices), densely sampled into surfels
//    bound barycentrically to its triangles, so blend-shape weights deform
//    the points; colour from a real IMM photograph warped into the ICT UV
//    layout through the IMM-58 ↔ ICT-68 landmark correspondence
//    (replay/RIG.md). Without the datasets: a procedural head that the
//    stock Viola–Jones cascade detects.
//  * head motion: yaw/pitch/roll and translation as sums of sines;
//  * expressions: ARKit weights as raised-cosine pulses on a schedule, plus
//    blinks;
//  * lighting, baked per surfel in linear light: ambient + a key light
//    whose direction and intensity drift, and a hard-edged spot light that
//    switches on and sweeps across the face;
//  * the sensor: the ideal pinhole image from SplatRenderer, lens distortion
//    applied by remapping, then shot + read noise (8-bit).
// Ground truth per frame: head pose, expression weights, 3D landmarks and
// their projections (with distortion) and visibility in every camera.
//
// YAML: the `rig:` section of configs/rig-*.yaml (RigConfig).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <glm/vec3.hpp>
#include <memory>
#include <optional>
#include <opencv2/core/mat.hpp>

#include "facestream/core/config.h"
#include "facestream/core/data_root.h"
#include "facestream/avatar/expressive_face.h"
#include "facestream/avatar/face_model_config.h"
#include "facestream/core/progress.h"
#include "facestream/replay/sequence.h"

namespace facestream {

struct RigConfig {
  double duration_s = 10.0;   ///< rig.duration_s, > 0
  double fps = 30.0;          ///< rig.fps, (0, 240]
  std::uint64_t seed = 1;     ///< rig.seed: noise and sampling
  /// rig.video_codec: utvideo | ffv1, the lossless codec of the recording
  /// (SequenceWriter::Config::lossless_codec). UT Video decodes ~5× faster,
  /// which live replay needs; FFV1 checks every frame with a CRC.
  bool video_utvideo = true;

  /// rig.cameras: where the virtual cameras stand (all look at the head's pivot).
  struct Cameras {
    enum class Layout { kStereo, kRing } layout = Layout::kStereo;  ///< stereo | ring
    int count = 2;                ///< cameras, [1, 16]; stereo needs 2
    int width_px = 640;
    int height_px = 480;
    double fov_y_deg = 36.0;      ///< vertical field of view, (5, 120)
    double distance_m = 0.55;     ///< from the head pivot, > 0.1
    double baseline_m = 0.12;     ///< stereo: distance between the two centres
    double ring_span_deg = 90.0;  ///< ring: angle from the first to the last camera
    double height_m = 0.03;       ///< camera centres above the pivot
    std::vector<double> distortion{-0.08, 0.02, 0.0, 0.0, 0.0};  ///< OpenCV k1 k2 p1 p2 k3
  } cameras;

  /// rig.face: the model and how densely it is sampled.
  using Face = FaceModelConfig;
  Face face;

  /// rig.motion: head pose over time, sums of sines (amplitude, period).
  struct Motion {
    double yaw_deg = 22.0, yaw_period_s = 7.0;
    double pitch_deg = 9.0, pitch_period_s = 5.3;
    double roll_deg = 5.0, roll_period_s = 9.1;
    double sway_m = 0.02, sway_period_s = 6.1;   ///< sideways/vertical translation
  } motion;

  /// rig.expressions: raised-cosine pulses of ARKit shapes.
  struct Pulse {
    std::string shape;        ///< an ICT/ARKit expression name ("jawOpen")
    double start_s = 0;       ///< when it starts rising
    double length_s = 1;      ///< rise + fall, > 0
    double weight = 1;        ///< peak weight, [0, 1]
  };
  std::vector<Pulse> pulses;
  double blink_interval_s = 3.1;  ///< rig.blink_interval_s: eyeBlink_L/R pulses of 0.25 s; 0 = none

  /// rig.lighting, linear-light intensities.
  struct Lighting {
    double ambient = 0.35;
    double key_intensity = 0.75;
    double key_drift_deg = 35.0;      ///< key light swings this far around the vertical axis
    double key_period_s = 8.0;
    double dim_start_s = 6.0;         ///< ambient + key scaled by dim_factor from here to dim_end_s
    double dim_end_s = 7.5;
    double dim_factor = 0.55;
    double spot_start_s = 3.0;        ///< hard spot light on from here
    double spot_end_s = 5.5;          ///< to here
    double spot_intensity = 1.6;
    double spot_cone_deg = 9.0;       ///< half angle of the hard-edged cone
    double spot_sweep_deg = 14.0;     ///< the cone's axis sweeps this far across the face
  } lighting;

  /// rig.noise: sensor noise on 8-bit values.
  struct Noise {
    double read_sigma = 1.5;      ///< Gaussian read noise, grey levels
    double shot_gain = 0.06;      ///< shot-noise variance per grey level (σ² = read² + gain·I)
  } noise;

  /// Reads a `rig:` mapping; absent keys keep their defaults; errors name file, line, key.
  static RigConfig from_config(const ConfigNode& node);
  /// Loads `file`, reads its `rig:` section and rejects unknown keys.
  static RigConfig load(const std::filesystem::path& file);
};

/// What a rig run produced.
struct RigReport {
  std::string face_model;            ///< "ict-facekit + imm/01-1m.jpg" or "procedural"
  std::size_t points = 0;
  std::uint64_t frames = 0;          ///< per camera
  std::size_t cameras = 0;
  double seconds = 0;                ///< wall time
  std::vector<std::string> files;    ///< what was written besides the sequence (textures, previews)
};

/// The rig's head rotation: yaw about +y, then pitch about +x, then roll
/// about +z (R = R_y · R_x · R_z), radians, head → world.
glm::dmat3 rig_head_rotation(double yaw_rad, double pitch_rad, double roll_rad);

/// The cameras a config describes (stereo pair or ring, all looking at the
/// head pivot at the world origin; +y up in the world, the face looks down +z).
std::vector<PinholeCamera> rig_cameras(const RigConfig& config);

/// The rig itself: loads the face once, owns a headless GL context and the
/// splat renderer, and renders any frame on demand (frames are independent:
/// every quantity is a function of t = frame / fps).
class VirtualRig {
 public:
  /// One rendered instant, all cameras.
  struct Frame {
    FrameGroundTruth truth;
    std::vector<cv::Mat> images;   ///< per camera: CV_8UC3 BGR, distorted and noisy (what is recorded)
    std::vector<cv::Mat> index;    ///< per camera: CV_32SC1 surfel index seen at each pixel, −1 = none (distorted like the image)
    std::vector<cv::Mat> depth;    ///< per camera: CV_32FC1 camera z in metres, 0 = background (distorted)
    std::vector<glm::vec3> surfels_world;  ///< the surfels' world positions at this instant (index → position)
    std::vector<float> surfel_radii;       ///< their splat radii, metres (eq. 6, from the neutral face)
  };

  /// Everything one rendered instant shows besides the face and the
  /// cameras: what render(frame) derives from t = frame / fps (the rig's
  /// motion, expressions and lights, scene_at), and what other scenes set
  /// directly (the AAM training renders, aam_training_renders.h).
  /// A single directional light over a low ambient term, in linear light:
  /// what a light stage or dome lights a face with, one lamp at a time.
  struct DirectionalLight {
    /// Unit vector from the head towards the lamp, world frame (+z: towards
    /// the face's front, +y up, +x the face's left).
    glm::vec3 towards_light{0.0f, 0.0f, 1.0f};
    float intensity = 1.0f;  ///< linear-light gain of the lamp on a surface facing it, >= 0
    float ambient = 0.05f;   ///< linear-light ambient term, >= 0
  };
  struct Scene {
    glm::dmat3 head_R{1.0};                 ///< head rotation about its pivot, head → world
    glm::dvec3 pivot_world{0.0};            ///< where the head's pivot sits, world metres
    std::vector<float> expression_weights;  ///< one per expression_names() entry, [0, 1]
    float ambient = 0.35f;                  ///< linear light, unitless
    float key_intensity = 0.75f;            ///< linear light at normal incidence, unitless
    glm::vec3 key_direction{0.0f, 0.0f, 1.0f};  ///< unit, world: from the face towards the key light
    /// A hard-edged spot light (0.4° penumbra), falling off with distance².
    struct Spot {
      glm::vec3 position{0.0f};             ///< world, metres
      glm::vec3 axis{0.0f, 0.0f, -1.0f};    ///< unit, world
      float reference_distance_m = 1.0f;    ///< distance at which `intensity` applies
      float intensity = 0.0f;               ///< linear light
      float cone_deg = 9.0f;                ///< half angle of the cone
    };
    std::optional<Spot> spot;               ///< nullopt = off
    /// A single lamp (with cast shadows) in place of ambient, key and spot.
    std::optional<DirectionalLight> single_light;
  };

  /// Loads the face model (ICT + IMM colour, or the procedural head) and
  /// creates the GL context. `extra_shapes`: expression shapes to load
  /// besides those config.expressions and the blinks animate (for scenes
  /// set through render(Scene, ...)). Throws as run_virtual_rig.
  VirtualRig(const RigConfig& config, const DataRoot& data, const ProgressFn& progress,
             const std::vector<std::string>& extra_shapes = {});
  ~VirtualRig();
  VirtualRig(const VirtualRig&) = delete;
  VirtualRig& operator=(const VirtualRig&) = delete;

  const std::vector<PinholeCamera>& cameras() const noexcept;
  /// The sequence description (cameras, ground-truth schema) of what this rig renders.
  SequenceDescription description(const std::string& source_label) const;
  /// Frames in config.duration_s at config.fps.
  std::uint64_t frame_count() const noexcept;
  /// Capture time of `frame`, nanoseconds (a fixed origin plus frame / fps).
  std::int64_t capture_time_ns(std::uint64_t frame) const noexcept;
  /// "ict-facekit + imm/01-1m.jpg" or "procedural".
  const std::string& face_model() const noexcept;
  std::size_t surfel_count() const noexcept;
  /// The face's albedo texture in its UV layout (BGR, empty for the procedural head).
  const cv::Mat& face_texture() const noexcept;

  /// Every expression name of the face (the order of Scene::expression_weights
  /// and of the ground truth); shapes not loaded animate nothing.
  const std::vector<std::string>& expression_names() const noexcept;

  /// The scene of frame `frame` (< frame_count()) of the configured animation.
  Scene scene_at(std::uint64_t frame) const;
  /// Renders frame `frame` (< frame_count()): render(scene_at(frame), frame).
  Frame render(std::uint64_t frame);
  /// Renders `scene` from every camera; `frame` is the ground truth's
  /// frame_index and seeds the sensor noise (with rig.seed and the camera).
  /// Throws std::invalid_argument for a weight count other than
  /// expression_names().size().
  Frame render(const Scene& scene, std::uint64_t frame);

  /// Renders frame `frame` lit by `light` alone instead of the config's
  /// lighting programme (ambient, key, dimming and spot all replaced); pose,
  /// expressions and sensor noise are as in render(frame).
  Frame render(std::uint64_t frame, const DirectionalLight& light);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// Renders the sequence described by `config` into `out_dir` (a new or empty
/// directory; see SequenceWriter), using datasets under `data`. Needs an EGL
/// context (headless). Returns the report. Throws Error(kData) if
/// face.model is ict and the datasets are missing, Error(kGpu) without GL,
/// Error(kConfig) for an unknown expression name.
RigReport run_virtual_rig(const RigConfig& config, const std::filesystem::path& out_dir, const DataRoot& data,
                          const std::string& source_label, const ProgressFn& progress);


}  // namespace facestream
