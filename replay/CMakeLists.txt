# facestream_replay: recorded multi-camera sequences (replay/FORMAT.md):
# the crash-safe writer, the validating reader, the replay source that stands
# in for cameras, and (rig/) the virtual capture rig.
# Matroska/FFV1 go through FFmpeg's libraries directly (not OpenCV's
# VideoWriter) so the writer controls clusters and flushing.
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale)

add_library(facestream_replay
  src/sequence.cpp
  src/timestamps_file.cpp
  src/av_support.cpp
  src/sequence_writer.cpp
  src/sequence_reader.cpp
  src/sequence_recorder.cpp
  src/replay_source.cpp
  src/rig/rig_config.cpp
  src/rig/virtual_rig.cpp
  src/rig/aam_training_renders.cpp
  src/rig/calibration_board_renderer.cpp
  src/rig/illumination_benchmark.cpp
  src/sequence_calibration.cpp)
target_include_directories(facestream_replay PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facestream_replay
  PUBLIC facestream_core facestream_geometry facestream_avatar facestream_capture_calibration opencv_core glm::glm
  PRIVATE facestream_aam facestream_gpu PkgConfig::FFMPEG nlohmann_json::nlohmann_json opencv_imgproc opencv_imgcodecs
          opencv_calib3d facestream_warnings)
facestream_install_library(facestream_replay)
