# stages/network: cameras on other machines (RTP over UDP with GStreamer,
# capture times on the sender's clock; facestream/network/rtp_camera.h).
pkg_check_modules(GSTREAMER REQUIRED IMPORTED_TARGET gstreamer-1.0 gstreamer-net-1.0 gstreamer-rtp-1.0
                  gstreamer-app-1.0 gio-2.0)
add_library(facestream_network src/depayloaded_frame.cpp src/source_frame.cpp src/rtp_frame_loss_counter.cpp src/rtp_format_check.cpp src/network_config.cpp
            src/gst_support.cpp src/clock_follower.cpp src/rtp_sender.cpp src/rtp_receiver.cpp)
target_include_directories(facestream_network PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
target_link_libraries(facestream_network PUBLIC facestream_core opencv_core
                      PRIVATE PkgConfig::GSTREAMER opencv_imgcodecs spdlog::spdlog fmt::fmt facestream_warnings)
facestream_install_library(facestream_network)

# Namespaces and sender processes on one machine (tests, `bench network`).
add_library(facestream_network_netns testing/src/netns_lab.cpp)
target_include_directories(facestream_network_netns PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/testing/include>)
target_link_libraries(facestream_network_netns PUBLIC facestream_core PRIVATE fmt::fmt facestream_warnings)
