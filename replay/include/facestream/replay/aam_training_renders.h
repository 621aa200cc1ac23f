// AAM training renders: single images of the virtual rig's face (replay/RIG.md)
// for training a 68-point (iBUG) AAM, with the rig's ground-truth landmarks
// as iBUG .pts files that `facestream aam train --images DIR` reads.
//
// Each render shows one face (an ICT FaceKit identity shape at a random
// weight, coloured from an IMM photo) at a random head pose, under a random
// sparse mix of ARKit expressions and a random key light, through the rig's
// camera model (lens distortion) and sensor noise. The face is built, lit
// and rendered by VirtualRig itself (one renderer, one face builder); only
// the scene (VirtualRig::Scene) is drawn at random.
//
// The split (configs/aam-training-renders.yaml, replay/RIG.md): identities
// and IMM persons are drawn only from `split.train_*`, and the config is
// rejected if a training entry is also held out, so the test faces
// (configs/rig-2cam.yaml: generic + IMM 01; configs/rig-4cam-wide.yaml:
// identity 8 + IMM 33) stay out of training.
//
// Output, in a new or empty directory: NNNNN.png (BGR), NNNNN.pts (iBUG,
// 68 points: the projections of the 68 landmark vertices, distortion
// applied, whether seen or self-occluded), renders.csv (per render: face,
// pose, visible landmarks, non-zero expression weights).
//
// YAML: the `aam_renders:` and `rig:` sections of configs/aam-training-renders.yaml.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "facestream/core/config.h"
#include "facestream/core/data_root.h"
#include "facestream/core/progress.h"
#include "facestream/replay/virtual_rig.h"

namespace facestream {

struct AamRenderConfig {
  std::uint64_t seed = 1;       ///< aam_renders.seed: every random draw (faces, poses, weights, lights)
  int count = 400;              ///< aam_renders.count: images, [1, 100000]
  int renders_per_face = 10;    ///< aam_renders.renders_per_face: images of one face before the next is drawn, [1, count]

  /// aam_renders.split: who may appear in training, and who must not.
  struct Split {
    std::vector<int> train_identities{0, 1, 2, 3, 4, 5, 6};     ///< ICT identities 0 … 9 drawn from
    std::vector<int> train_imm_persons{2,  3,  4,  5,  6,  7,  8,  9,  10, 11, 12, 13, 14, 15, 16,
                                       17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30};  ///< IMM persons 1 … 40 drawn from
    std::vector<int> held_out_identities{7, 8, 9};               ///< must not be in train_identities
    std::vector<int> held_out_imm_persons{1, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40};  ///< must not be in train_imm_persons
    int imm_photo_type = 1;       ///< IMM photo type that colours the face, 1 … 6 (1 = frontal, neutral, diffuse light)
  } split;
  double identity_weight_min = 1.0;   ///< aam_renders.identity_weight_min: |weight| drawn uniformly in [min, max], sign at random
  double identity_weight_max = 3.0;   ///< aam_renders.identity_weight_max, <= 5

  /// aam_renders.pose: uniform in ±, degrees; the pivot shifts uniformly in ±sway_m (x, y).
  struct Pose {
    double yaw_deg = 45, pitch_deg = 20, roll_deg = 10, sway_m = 0.02;
  } pose;

  /// aam_renders.expressions: a sparse mix per image.
  struct Expressions {
    /// Groups of ARKit shapes; a group's shapes share one weight
    /// ("mouthSmile_L+mouthSmile_R" smiles both sides).
    std::vector<std::string> groups{"jawOpen",     "mouthSmile_L+mouthSmile_R",   "mouthSmile_L",         "mouthSmile_R",
                                    "mouthPucker", "mouthFunnel",                 "browInnerUp_L+browInnerUp_R",
                                    "browDown_L+browDown_R", "eyeBlink_L+eyeBlink_R", "eyeBlink_L",
                                    "eyeSquint_L+eyeSquint_R"};
    int max_active = 3;         ///< groups active per image: uniform in 0 … max_active
    double weight_min = 0.2;    ///< an active group's weight, uniform in [min, max] ⊂ [0, 1]
    double weight_max = 1.0;
  } expressions;

  /// aam_renders.lighting: linear light, drawn uniformly.
  struct Lighting {
    double ambient_min = 0.2, ambient_max = 0.5;
    double key_intensity_min = 0.4, key_intensity_max = 1.0;
    double key_azimuth_deg = 60;       ///< key light around the vertical axis, ± degrees from the camera's side
    double key_elevation_min_deg = -15, key_elevation_max_deg = 50;
    /// aam_renders.lighting.hard: a fraction of the renders lit instead by one
    /// lamp with cast shadows over a low ambient term (VirtualRig's
    /// DirectionalLight, as the hard-light benchmark lights its faces), so
    /// that an appearance model sees half-lit faces. 0 (the default) draws no
    /// extra random numbers: the renders of a config without it are unchanged.
    struct Hard {
      double fraction = 0;                                 ///< of the renders, [0, 1]
      double ambient_min = 0.03, ambient_max = 0.15;       ///< linear light
      double intensity_min = 0.8, intensity_max = 1.3;     ///< linear light on a surface facing the lamp
      double azimuth_deg = 135;                            ///< ± degrees about the vertical from the front, [0, 180]
      double elevation_min_deg = -45, elevation_max_deg = 90;
    } hard;
  } lighting;

  /// rig: camera (one: cameras.count 1), face sampling (points, texture_px,
  /// model ict) and sensor noise; its face's imm_image and identity are drawn.
  RigConfig rig;

  /// Reads `aam_renders:` and `rig:` of `root`; errors name file, line and key
  /// (a training identity or person that is also held out, a rig key that
  /// does not apply to single renders).
  static AamRenderConfig from_config(const ConfigNode& root);
  /// Loads `file` and rejects unknown keys.
  static AamRenderConfig load(const std::filesystem::path& file);
};

/// What a render run produced.
struct AamRenderReport {
  std::size_t images = 0;
  std::size_t faces = 0;              ///< faces built (one rig each)
  double face_seconds = 0;            ///< wall time building faces
  double render_seconds = 0;          ///< wall time rendering and writing images
  double mean_visible_landmarks = 0;  ///< of 68, over the images
};

/// Renders `config.count` training images into `out_dir` (created; must be
/// absent or empty). Deterministic for a seed on one machine. Needs the
/// ict-facekit and imm datasets and a headless EGL context. Throws
/// Error(kData) naming a missing dataset or IMM photo, Error(kIo) for a
/// non-empty out_dir or a write failure, Error(kGpu) without GL.
AamRenderReport render_aam_training_set(const AamRenderConfig& config, const std::filesystem::path& out_dir,
                                        const DataRoot& data, const ProgressFn& progress);

}  // namespace facestream
