facestream_test(runtime_test SOURCES frame_sync_test.cpp metrics_test.cpp tracking_accuracy_test.cpp LIBS facestream_runtime)
facestream_test(stream_graph_test SOURCES stream_graph_test.cpp LIBS facestream_runtime)
# The avatar drawn with the live render's settings (configs/avatar-replay.yaml) on llvmpipe:
# an open mouth shows no dark speckles; the images stay in build/tests/runtime/avatar_render/.
facestream_test(avatar_render_test SOURCES avatar_render_test.cpp
  LIBS facestream_runtime facestream_avatar facestream_resample opencv_imgproc opencv_imgcodecs
  LABELS gl)
target_compile_definitions(avatar_render_test PRIVATE FACESTREAM_TEST_IMAGE_DIR="${CMAKE_CURRENT_BINARY_DIR}/avatar_render")
# The chain tests share one expensive fixture (AAM training, scan sampling),
# so ctest runs the executable once rather than once per TEST. A skipped
# TEST makes the entry exit 77 (--ctest-skip-exit-code), which ctest reports
# as skipped rather than passed; a failure still fails it.
add_executable(chain_test feature_adaptive_chain_test.cpp)
target_link_libraries(chain_test PRIVATE facestream_test_support facestream_runtime opencv_imgcodecs facestream_warnings)
add_test(NAME FeatureAdaptiveChain COMMAND chain_test --ctest-skip-exit-code)
set_tests_properties(FeatureAdaptiveChain PROPERTIES LABELS gl SKIP_RETURN_CODE 77)
if(FACESTREAM_SANITIZE)  # see facestream_test: Mesa's driver leaks at unload
  set_tests_properties(FeatureAdaptiveChain PROPERTIES
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1")
endif()

# The streaming graph on a short rig recording: one fixture (recording + AAM
# training) for all its tests, so one ctest entry (skips reported as above).
add_executable(streaming_pipeline_test streaming_pipeline_test.cpp)
target_link_libraries(streaming_pipeline_test PRIVATE facestream_test_support facestream_test_rig facestream_runtime facestream_replay
  facestream_features opencv_imgcodecs facestream_warnings)
add_test(NAME StreamingPipeline COMMAND streaming_pipeline_test --ctest-skip-exit-code)
set_tests_properties(StreamingPipeline PROPERTIES LABELS gl SKIP_RETURN_CODE 77)
if(FACESTREAM_SANITIZE)
  set_tests_properties(StreamingPipeline PROPERTIES
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1")
endif()
