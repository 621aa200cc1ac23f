# facestream_track: tracked 2D landmarks of several calibrated cameras fused
# into 3D landmarks and a head pose (triangulation, or PnP with one camera);
# the multi-view 2D+3D AAM tracker that fits one 3D face in every camera.
add_library(facestream_track src/aam_model_links.cpp src/landmark_fusion.cpp src/multiview_face_tracker.cpp src/monocular_face_fitter.cpp)
target_include_directories(facestream_track PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facestream_track
  PUBLIC facestream_core facestream_geometry facestream_aam facestream_avatar facestream_detect glm::glm
  PRIVATE opencv_core opencv_calib3d TBB::tbb facestream_warnings)
facestream_install_library(facestream_track)
