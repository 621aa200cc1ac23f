# facestream_resample: feature-adaptive spectral simplification (Kim et al.
# 2012, section III), colour regression (eq. 5), incremental re-sampling for
# the streaming stage, the baselines it is compared with and the metrics.
add_library(facestream_resample
  src/spectral_engine.cpp
  src/spectral_sampler.cpp
  src/surface_spreading.cpp
  src/color_regression.cpp
  src/baselines.cpp
  src/simplification_metrics.cpp
  src/resample_config.cpp)
target_include_directories(facestream_resample PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facestream_resample
  PUBLIC facestream_core facestream_geometry glm::glm
  PRIVATE TBB::tbb facestream_warnings)
facestream_install_library(facestream_resample)
