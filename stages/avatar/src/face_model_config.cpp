#include "facestream/avatar/face_model_config.h"

#include <fmt/format.h>

namespace facestream {

FaceModelConfig FaceModelConfig::from_config(const ConfigNode& node, const FaceModelConfig& defaults) {
  FaceModelConfig f = defaults;
  node.read_enum("model", f.model, {{"auto", Model::kAuto}, {"ict", Model::kIct}, {"procedural", Model::kProcedural}});
  std::uint64_t points = f.points;
  node.read("points", points);
  if (points < 1000 || points > 5'000'000) node.fail("points", fmt::format("must be in [1000, 5e6], got {}", points));
  f.points = static_cast<std::size_t>(points);
  node.read("imm_image", f.imm_image);
  node.read("texture_px", f.texture_px);
  if (f.texture_px < 128 || f.texture_px > 4096)
    node.fail("texture_px", fmt::format("must be in [128, 4096], got {}", f.texture_px));
  node.read("identity", f.identity);
  if (f.identity < -1 || f.identity > 9)
    node.fail("identity", fmt::format("must be -1 (the generic face) or an ICT identity 0 ... 9, got {}", f.identity));
  node.read("identity_weight", f.identity_weight);
  // PCA modes: far beyond ±5 the shape is no longer a plausible face.
  if (!(f.identity_weight >= -5.0f && f.identity_weight <= 5.0f))
    node.fail("identity_weight", fmt::format("must be in [-5, 5], got {}", f.identity_weight));
  return f;
}

}  // namespace facestream
