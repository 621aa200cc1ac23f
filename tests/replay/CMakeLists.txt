# Recorded sequences: format, writer/reader, recovery, replay source, crash safety.
facestream_test(replay_sequence_test SOURCES sequence_test.cpp LIBS facestream_replay opencv_imgcodecs opencv_imgproc)
facestream_test(replay_source_test SOURCES replay_source_test.cpp LIBS facestream_replay)
facestream_test(replay_crash_test SOURCES crash_test.cpp LIBS facestream_replay)
# The virtual rig renders through EGL (llvmpipe without a GPU); ICT tests skip without the datasets.
facestream_test(replay_rig_test SOURCES rig_test.cpp LIBS facestream_replay facestream_gpu opencv_imgproc opencv_objdetect LABELS gl)
# The recorder front of the writer (`facestream record`): threads, queue drops, flags.
facestream_test(replay_sequence_recorder_test SOURCES sequence_recorder_test.cpp LIBS facestream_replay opencv_imgcodecs)
# The calibration-board scene: analytic, no GL; detection through stages/capture's BoardDetector.
facestream_test(replay_calibration_board_test SOURCES calibration_board_renderer_test.cpp
  LIBS facestream_replay facestream_capture_calibration)
# The AAM training renders (single rig images + iBUG-68 .pts): config and split checks without data, renders through EGL.
facestream_test(replay_aam_training_renders_test SOURCES aam_training_renders_test.cpp
  LIBS facestream_replay facestream_aam facestream_gpu LABELS gl)
# The hard-light benchmark's stills (issue 25): reproducible from the config; ICT + IMM and EGL, else skipped.
facestream_test(replay_illumination_benchmark_test SOURCES illumination_benchmark_test.cpp
  LIBS facestream_replay facestream_gpu opencv_imgproc LABELS gl)
