// The short rig recording and quick AAM that the streaming tests replay.
#pragma once

#include <filesystem>

#include "facestream/core/data_root.h"

namespace facestream::test {

/// What make_test_rig_recording writes.
struct TestRigRecording {
  std::filesystem::path sequence;   ///< the recording's directory (a SequenceReader opens it)
  std::filesystem::path aam_model;  ///< the IMM-58 DoG AAM
};

/// Renders 0.8 s of configs/rig-2cam.yaml (24 frames per camera, through the
/// first jawOpen pulse, 60k surfels) into `dir`/sequence and trains the
/// IMM-58 DoG AAM of configs/aam.yaml on every IMM photo but type 5 into
/// `dir`/dog.model (~10 s and ~4 s of CPU in release). Needs the ict-facekit
/// and imm datasets under `root` (the caller checks and skips); throws what
/// the rig and the training throw.
TestRigRecording make_test_rig_recording(const DataRoot& root, const std::filesystem::path& dir);

}  // namespace facestream::test
