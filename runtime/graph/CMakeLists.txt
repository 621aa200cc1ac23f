# facestream_runtime: metrics, timestamp sync, and the compositions of stages:
# the offline feature-adaptive chain and the streaming flow graph.
# Only this library includes more than one stage header.
add_library(facestream_runtime src/metrics.cpp src/stream_graph.cpp src/sync_stage.cpp src/feature_adaptive_chain.cpp src/simplification_eval.cpp
  src/pipeline_config.cpp src/stream_stages.cpp src/streaming_pipeline.cpp src/tracking_accuracy.cpp)
target_include_directories(facestream_runtime PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facestream_runtime
  PUBLIC facestream_core facestream_geometry facestream_aam facestream_detect facestream_features
         facestream_gpu facestream_resample facestream_track facestream_replay facestream_network nlohmann_json::nlohmann_json opencv_core
  PRIVATE facestream_capture facestream_capture_decode opencv_imgproc opencv_imgcodecs opencv_videoio opencv_quality
          TBB::tbb spdlog::spdlog facestream_warnings)
facestream_install_library(facestream_runtime)
