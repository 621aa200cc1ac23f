# The single facestream binary (build/facestream). Each subcommand lives in
# its own cmd_<name>.cpp and is registered in main.cpp.
file(GLOB FACESTREAM_CLI_COMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(facestream main.cpp bench_render_plot.cpp chain_setup.cpp cli_io.cpp pipeline_plots.cpp stop_signals.cpp ${FACESTREAM_CLI_COMMANDS})
set_target_properties(facestream PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_include_directories(facestream PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# One facestream library per line (each added by the change that adds its commands).
target_link_libraries(facestream PRIVATE
  facestream_core
  facestream_geometry
  facestream_detect
  facestream_aam
  facestream_gpu
  facestream_render_bench
  facestream_replay
  facestream_capture_calibration
  facestream_capture_decode
  facestream_capture
  facestream_capture_record
  facestream_network
  facestream_network_netns
  facestream_resample
  facestream_features
  facestream_runtime
  facestream_track
  facestream_avatar
  CLI11::CLI11 spdlog::spdlog nlohmann_json::nlohmann_json ${FACESTREAM_YAML}
  facestream_flann TBB::tbb PkgConfig::LZ4
  facestream_warnings)
target_compile_definitions(facestream PRIVATE
  FACESTREAM_YAML_CPP_VERSION="${yaml-cpp_VERSION}"
  FACESTREAM_TINYGLTF_VERSION="${TinyGLTF_VERSION}"
  FACESTREAM_TINYOBJLOADER_VERSION="${tinyobjloader_VERSION}")
