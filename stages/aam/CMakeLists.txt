# facestream_aam: active appearance models (Matthews & Baker, IJCV 2004) on
# feature images (Kim et al., ETRI J. 2012, sec. II): IMM/.pts landmarks,
# training, project-out inverse compositional fitting, tracking, and the IMM
# evaluation with OpenCV's FacemarkAAM as the anchor.
add_library(facestream_aam
  src/landmarks.cpp
  src/shape_model.cpp
  src/feature_image.cpp
  src/aam_warp.cpp
  src/aam_model.cpp
  src/aam_training.cpp
  src/ic_aam_fitter.cpp
  src/aam_tracker.cpp
  src/aam_eval.cpp
  src/illumination_eval.cpp
  src/aam_settings.cpp)
target_include_directories(facestream_aam PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facestream_aam
  PUBLIC facestream_core facestream_detect opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE opencv_face nlohmann_json::nlohmann_json facestream_warnings)
facestream_install_library(facestream_aam)
