// FacePointModel: the virtual rig's face as a coloured point model in its
// own (head) frame, at the neutral expression — what the streaming pipeline
// labels, simplifies and renders, posed by the tracked head.
//
// It is the same face the rig records (replay/RIG.md): the ICT FaceKit mesh
// coloured from an IMM photograph when both datasets are present, else the
// procedural head; sampled with the same stratified sampler. Colours are the
// unlit albedo (the rig bakes its lights into the recorded images only), so
// the renderer's own shading applies.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "facestream/core/data_root.h"
#include "facestream/core/progress.h"
#include "facestream/geometry/surfels.h"
#include "facestream/replay/virtual_rig.h"

namespace facestream {

struct FacePointModel {
  std::string description;          ///< "ict-facekit + imm/01-1m.jpg" or "procedural"
  /// Model frame (the rig's head frame, metres, +y up, the face looks down
  /// +z): positions, normals, sRGB albedo, eq. 6 splat radii. The rig's
  /// ground-truth head pose maps this frame to the world.
  Surfels points;
  std::vector<glm::vec3> landmarks_ibug68;  ///< the 68 Multi-PIE landmarks, model frame
  glm::vec3 pivot{0.0f};            ///< the head's rotation centre, model frame
};

/// Builds the neutral point model of `face` (model, points, imm_image,
/// texture_px are used) with sampling seed `seed`, from datasets under
/// `data`. Throws as VirtualRig's constructor (Error(kData) naming the
/// missing dataset when face.model is ict).
FacePointModel load_face_point_model(const RigConfig::Face& face, std::uint64_t seed, const DataRoot& data,
                                     const ProgressFn& progress = {});

}  // namespace facestream
