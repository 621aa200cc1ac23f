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
# The loss and delivery figures are real time (a 20 ms jitter buffer, a
# resend's round trip): never beside network_netem, whose emulated VM takes
# a whole core. ctest -j2 had started the two together, and under the
# sanitizer build the raw camera then lost 9 of 94 frames with
# retransmission (the bound is 10 %) where alone it loses 0-3.
set_tests_properties(NetworkNamespaces PROPERTIES LABELS net SKIP_RETURN_CODE 77 TIMEOUT 120
  RESOURCE_LOCK realtime_network)
if(FACESTREAM_SANITIZE)  # GStreamer's process-lifetime registry (see tests/CMakeLists.txt)
  set_tests_properties(NetworkNamespaces PROPERTIES
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1")
endif()

# Packet faults (netem: loss, jitter and the reordering it brings) on a
# capture host's link, in namespaces inside the vivid VM: the host kernel
# has no sch_netem, Debian's has (tools/vivid-vm --module). Dynamically
# linked against only what it calls (the VM lends the host's /usr); one
# process plays every host, so no CLI has to be loaded under emulation.
pkg_get_variable(GST_PLUGINS_DIR gstreamer-1.0 pluginsdir)
add_executable(network_netem_test netem_test.cpp)
target_include_directories(network_netem_test PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_link_libraries(network_netem_test PRIVATE facestream_network facestream_network_netns GTest::gtest fmt::fmt
  facestream_warnings)
target_compile_definitions(network_netem_test PRIVATE FACESTREAM_GST_PLUGINS_DIR="${GST_PLUGINS_DIR}")
target_link_options(network_netem_test PRIVATE -Wl,--as-needed)
add_test(NAME network_netem
         COMMAND ${PROJECT_SOURCE_DIR}/tools/vivid-vm --binary $<TARGET_FILE:network_netem_test>
                 --module veth --module sch_netem --cache ${CMAKE_BINARY_DIR}/vivid-vm --timeout 240)
set_tests_properties(network_netem PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS "net;vm"
  RESOURCE_LOCK realtime_network)
# Instrumented, the emulated guest cannot carry the streams in real time
# (measured: 0.3-0.6 s latency, a quarter of the clean camera's frames
# lost), so the loss figures there would be the emulator's: each case then
# checks what holds at any speed (no damaged frame decoded, every capture
# time right) and is reported skipped for the rest. One case (the shortest)
# is enough for that under ASan; the release suite runs them all.
if(FACESTREAM_SANITIZE)  # GStreamer's process-lifetime registry (see tests/CMakeLists.txt)
  set_tests_properties(network_netem PROPERTIES
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1;GTEST_FILTER=*FivePercent*")
endif()

# Tracking accuracy on network cameras against local replay (issue 23's
# goal), the streaming pipeline on a short rig recording sent from a sender
# namespace, with and without 1 % loss (nftables): root, the ict-facekit and
# imm datasets and headless GL, else skipped (exit 77).
add_executable(network_netns_tracking_test netns_tracking_test.cpp)
target_link_libraries(network_netns_tracking_test PRIVATE facestream_test_support facestream_test_rig facestream_runtime facestream_replay
  facestream_network_netns fmt::fmt facestream_warnings)
target_compile_definitions(network_netns_tracking_test PRIVATE FACESTREAM_BINARY="$<TARGET_FILE:facestream>")
add_dependencies(network_netns_tracking_test facestream)
add_test(NAME NetworkTracking COMMAND network_netns_tracking_test --ctest-skip-exit-code)
set_tests_properties(NetworkTracking PROPERTIES LABELS "net;gl" SKIP_RETURN_CODE 77 TIMEOUT 300
  RESOURCE_LOCK realtime_network)
# Under ASan the pipeline tracks a few times slower than the 6 fps the
# sender plays at, so its drops (in_flight_limit) would decide the accuracy
# comparison: the instrumented run keeps the loss case, whose checks hold at
# any speed; the release suite runs both.
if(FACESTREAM_SANITIZE)  # GStreamer's and Mesa's process-lifetime state (see tests/CMakeLists.txt)
  set_tests_properties(NetworkTracking PROPERTIES
    ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1;GTEST_FILTER=*OnePercentLoss*")
endif()
