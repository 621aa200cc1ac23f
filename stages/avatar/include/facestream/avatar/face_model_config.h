// FaceModelConfig: which face the avatar's point model is (the ICT FaceKit
// face, optionally one of its identity shapes, coloured from an IMM photo, or
// the procedural head) and how densely it is sampled. The live pipeline reads it from `pipeline.model`, the virtual
// rig from `rig.face` (plus `rig.seed`); a rig recording replayed through the
// pipeline is tracked best with the same face (configs/demo.yaml repeats
// configs/rig-2cam.yaml's).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "facestream/core/config.h"

namespace facestream {

struct FaceModelConfig {
  enum class Model { kAuto, kIct, kProcedural } model = Model::kAuto;  ///< auto | ict | procedural
  std::size_t points = 150000;      ///< surfels, [1000, 5e6]
  std::string imm_image = "01-1m";  ///< IMM photo (without extension) that colours the ICT face
  int texture_px = 1024;            ///< edge of the UV texture made from the photo, [128, 4096]
  /// ICT FaceKit identity shape identity000.obj … identity009.obj (PCA modes
  /// stored as full meshes): the neutral becomes generic + identity_weight ·
  /// (identity − generic) before any expression. −1 = the generic face.
  /// Needs the ICT face (model ict, or auto with the datasets).
  int identity = -1;                ///< [-1, 9]
  float identity_weight = 1.0f;     ///< unitless, in units of the stored mode (1 = the stored mesh), [-5, 5]: the modes are small (1 moves the landmarks by ~1 mm), 3 makes a distinct face

  /// Reads the keys above from `node` (absent keys keep their values in
  /// `defaults`); a value out of range is an error naming file, line and key.
  static FaceModelConfig from_config(const ConfigNode& node, const FaceModelConfig& defaults);
};

}  // namespace facestream
