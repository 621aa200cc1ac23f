#include "test_rig_recording.h"

#include <vector>

#include "facestream/aam/aam_settings.h"
#include "facestream/aam/aam_training.h"
#include "facestream/aam/landmarks.h"
#include "facestream/detect/face_detector.h"
#include "facestream/replay/virtual_rig.h"

namespace facestream::test {

TestRigRecording make_test_rig_recording(const DataRoot& root, const std::filesystem::path& dir) {
  TestRigRecording out;
  RigConfig rig = RigConfig::load(project_config_dir() / "rig-2cam.yaml");
  rig.duration_s = 0.8;  // 24 frames per camera, through the first jawOpen pulse
  rig.face.points = 60000;
  out.sequence = dir / "sequence";
  run_virtual_rig(rig, out.sequence, root, "test", {});

  const AamSettings aam = AamSettings::load(project_config_dir() / "aam.yaml");
  FaceDetector detector(aam.detect);
  std::vector<AamTrainingSample> samples;
  for (const ImmSample& s : list_imm(root.path / "imm"))
    if (s.type != 5) samples.push_back(load_training_sample(s.image, s.annotation, detector));
  AamTrainingConfig training = aam.training;
  training.variant = FeatureVariant::kDog;
  out.aam_model = dir / "dog.model";
  train_aam(samples, training).save(out.aam_model);
  return out;
}

}  // namespace facestream::test
