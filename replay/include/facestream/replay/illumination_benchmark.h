// The hard-light benchmark (issue 25): still, neutral ICT faces under one
// directional light at a time, swept over azimuth × elevation as a light stage
// or dome database does, seen from a frontal and two yawed cameras, with
// ground-truth landmarks. Rendered by the virtual rig (VirtualRig's
// single-light render, cast shadows included), seeded, so the same config
// gives the same images.
//
// Light direction: azimuth a, elevation e (degrees) point from the head
// towards the lamp at (sin a·cos e, sin e, cos a·cos e) in the world (+z the
// face's front, +y up, +x the face's left, i.e. the right of the image of the
// frontal camera). a = e = 0 is the frontal reference light.
//
// YAML: the `illumination.benchmark` block of configs/eval-illumination.yaml.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <opencv2/core/mat.hpp>

#include "facestream/core/config.h"
#include "facestream/core/data_root.h"
#include "facestream/core/progress.h"
#include "facestream/replay/aam_training_renders.h"

namespace facestream {

struct IlluminationBenchmarkConfig {
  std::uint64_t seed = 25;  ///< illumination.benchmark.seed: surfel sampling and sensor noise
  std::vector<double> azimuths_deg{-130, -97.5, -65, -32.5, 0, 32.5, 65, 97.5, 130};  ///< each in [-180, 180]
  std::vector<double> elevations_deg{-40, -7.5, 25, 57.5, 90};                       ///< each in [-90, 90]
  double ambient = 0.05;          ///< illumination.benchmark.ambient: linear light, [0, 4]
  double light_intensity = 1.1;   ///< illumination.benchmark.light_intensity: linear light on a facing surface, (0, 8]
  /// One benchmark face: an ICT identity shape coloured from an IMM photo.
  struct Face {
    int ict_identity = 0;          ///< identity000.obj … identity009.obj
    float identity_weight = 1.0f;  ///< in units of the stored mode
    std::string imm_image;         ///< IMM photo (no extension); its person must not train the AAM under test
  };
  std::vector<Face> faces{{1, 1.0f, "03-1m"}, {4, 1.0f, "14-1f"}, {7, 1.0f, "33-1m"}};
  int view_count = 3;             ///< illumination.benchmark.views.count: cameras on a ring around the head, [1, 9]
  double view_span_deg = 40.0;    ///< illumination.benchmark.views.span_deg: first to last camera (40: -20°, 0°, +20°), [0, 180]
  int width_px = 640;             ///< illumination.benchmark.camera.width_px
  int height_px = 480;            ///< illumination.benchmark.camera.height_px
  double fov_y_deg = 36.0;        ///< illumination.benchmark.camera.fov_y_deg
  double distance_m = 0.55;       ///< illumination.benchmark.camera.distance_m
  double height_m = 0.03;         ///< illumination.benchmark.camera.height_m: above the head pivot
  std::size_t points = 150000;    ///< illumination.benchmark.points: surfels of each face
  int texture_px = 1024;          ///< illumination.benchmark.texture_px: UV texture edge
  double read_sigma = 1.5;        ///< illumination.benchmark.noise.read_sigma: grey levels
  double shot_gain = 0.06;        ///< illumination.benchmark.noise.shot_gain: variance per grey level

  /// Reads an `illumination.benchmark` mapping; absent keys keep their
  /// defaults; a value out of range is Error(kConfig) naming file, line, key.
  static IlluminationBenchmarkConfig from_config(const ConfigNode& node);
};

/// One rendered still.
struct IlluminationStill {
  int face = 0;               ///< index into config.faces
  int view = 0;               ///< camera index on the ring (0 … view_count − 1, left to right)
  double view_yaw_deg = 0;    ///< the camera's angle around the head
  double azimuth_deg = 0;     ///< the light's
  double elevation_deg = 0;
  bool reference = false;     ///< the frontal reference light (azimuth = elevation = 0)
  cv::Mat image;              ///< CV_8UC3 BGR, noisy, undistorted
  std::vector<glm::dvec2> landmarks_px;      ///< the 68 iBUG (Multi-PIE) points, pixels
  std::vector<std::uint8_t> landmarks_visible;  ///< 1 = seen, 0 = self-occluded
};

/// The light's direction towards the lamp for azimuth/elevation in degrees (see the file comment).
glm::dvec3 light_direction(double azimuth_deg, double elevation_deg);

/// Renders every still of `config`: per face, the reference light then the
/// azimuth × elevation grid (elevation-major), every view of each. Calls
/// `sink` with each still as it is made (the caller keeps what it needs).
/// Needs the ICT FaceKit and IMM datasets under `data` (Error(kData)
/// naming the missing one) and a headless EGL context (Error(kGpu)).
void render_illumination_benchmark(const IlluminationBenchmarkConfig& config, const DataRoot& data,
                                   const std::function<void(IlluminationStill&&)>& sink,
                                   const ProgressFn& progress = {});

/// The IMM person of a benchmark face's photo stem "NN-Kx" (03-1m → 3).
/// Error(kConfig) naming the stem when it is not an IMM photo name.
int benchmark_face_imm_person(const IlluminationBenchmarkConfig::Face& face);

/// A model trained on renders must never have seen a benchmark face: throws
/// Error(kConfig), naming `renders_config_name`, the key and the face, when
/// `renders.split` may draw a benchmark face's ICT identity or IMM person
/// (its train lists hold one), or does not hold them out (its held-out lists
/// lack one, so a later edit of the train lists is not caught by the
/// split's own check).
void require_split_excludes_benchmark_faces(const IlluminationBenchmarkConfig& benchmark, const AamRenderConfig& renders,
                                            const std::string& renders_config_name);

/// The same check on what was rendered: reads `renders_dir`/renders.csv
/// (aam_training_renders.h) and throws Error(kData) naming the render whose
/// ICT identity or IMM photo's person is a benchmark face's. Error(kIo) if
/// renders.csv cannot be read, Error(kFormat) if a row lacks its columns.
/// Returns the images the manifest lists (its first column), in its order.
std::vector<std::string> require_renders_exclude_benchmark_faces(const IlluminationBenchmarkConfig& benchmark,
                                                                 const std::filesystem::path& renders_dir);

}  // namespace facestream
