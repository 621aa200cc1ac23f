# Network cameras (stages/network). Everything here carries the label
# "net": the loopback cases and the namespace tests (netns_test, root only,
# reported as skipped elsewhere).
facestream_test(network_rtp_camera_test SOURCES rtp_camera_test.cpp LIBS facestream_network opencv_imgcodecs
  LABELS net)
