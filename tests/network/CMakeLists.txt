# Network cameras (stages/network). Everything here carries the label
# "net": the loopback cases and the namespace tests (netns_test, root only,
# reported as skipped elsewhere).
facestream_test(network_rtp_camera_test SOURCES rtp_camera_test.cpp LIBS facestream_network opencv_imgcodecs
  LABELS net)

# The namespace tests: one ctest entry (the namespaces are made once for the
# suite), skipped (exit 77) where they cannot be made. Each case runs a few
# seconds; the senders are the real `facestream send`.
add_executable(network_netns_test netns_test.cpp)
target_include_directories(network_netns_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/replay)
target_link_libraries(network_netns_test PRIVATE facestream_test_support facestream_network facestream_network_netns facestream_replay
  fmt::fmt facestream_warnings)
target_compile_definitions(network_netns_test PRIVATE FACESTREAM_BINARY="$<TARGET_FILE:facestream>")
add_dependencies(network_netns_test facestream)
add_test(NAME NetworkNamespaces COMMAND network_netns_test --ctest-skip-exit-code)
set_tests_properties(NetworkNamespaces PROPERTIES LABELS net SKIP_RETURN_CODE 77 TIMEOUT 120)
if(FACESTREAM_SANITIZE)  # GStreamer's process-lifetime registry (see tests/CMakeLists.txt)
  set_tests_properties(NetworkNamespaces PROPERTIES
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1")
endif()
