# facestream_core: errors, typed YAML configs, the data root, progress reporting.
# Every other library links it; it depends on nothing of ours.
add_library(facestream_core
  src/error.cpp
  src/clock.cpp
  src/exit_report.cpp
  src/config.cpp
  src/data_root.cpp
  src/progress.cpp
  src/plot.cpp
  src/plot_svg.cpp
  src/heap.cpp
  src/jpeg_header.cpp)
target_include_directories(facestream_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facestream_core
  PUBLIC fmt::fmt
  PRIVATE ${FACESTREAM_YAML} facestream_warnings)
target_compile_definitions(facestream_core PRIVATE
  FACESTREAM_SOURCE_DIR="${FACESTREAM_SOURCE_DIR}"
  FACESTREAM_INSTALL_BIN_TO_DATA="${FACESTREAM_INSTALL_BIN_TO_DATA}")
facestream_install_library(facestream_core)
