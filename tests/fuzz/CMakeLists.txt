# Fuzz targets (libFuzzer entry points, one per input format).
#
# Normal builds compile each target with replay_main.cpp into
# `<name>_replay`, which ctest runs over the seed corpus and every kept
# crash input (regressions/<name>/), so a fixed crash stays fixed.
# With -DFACESTREAM_FUZZ=ON and clang (tools/fuzz), each target is linked
# with -fsanitize=fuzzer,address,undefined into `<name>` for real fuzzing.
function(facestream_fuzz_target name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS;INCLUDES" ${ARGN})
  if(FACESTREAM_FUZZ)
    add_executable(${name} ${F_SOURCES})
    target_include_directories(${name} PRIVATE ${F_INCLUDES})
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_libraries(${name} PRIVATE ${F_LIBS})
    set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  else()
    add_executable(${name}_replay ${F_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/replay_main.cpp)
    target_include_directories(${name}_replay PRIVATE ${F_INCLUDES})
    target_link_libraries(${name}_replay PRIVATE ${F_LIBS} facestream_warnings)
    set(dirs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
      list(APPEND dirs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    endif()
    add_test(NAME Fuzz.${name}.replay COMMAND ${name}_replay ${dirs})
    set_tests_properties(Fuzz.${name}.replay PROPERTIES LABELS fuzz)
  endif()
endfunction()

facestream_fuzz_target(fuzz_config SOURCES fuzz_config.cpp LIBS facestream_core facestream_geometry)
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_ply.cpp)
  facestream_fuzz_target(fuzz_ply SOURCES fuzz_ply.cpp LIBS facestream_geometry)
endif()

# The sequence reader and the AAM loader. The clang build compiles just the
# sources these targets exercise instead of linking facestream_replay and
# facestream_aam, which pull in the virtual rig, the GPU renderer, the
# detector and the trainer: that would multiply the ASan+UBSan build that CI
# pays for before it fuzzes. The normal build links the libraries it has built anyway.
if(FACESTREAM_FUZZ)
  pkg_check_modules(FUZZ_FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale)
  set(replay_src ${PROJECT_SOURCE_DIR}/replay/src)
  set(aam_src ${PROJECT_SOURCE_DIR}/stages/aam/src)
  set(sequence_reader_code ${replay_src}/sequence.cpp ${replay_src}/timestamps_file.cpp ${replay_src}/av_support.cpp
      ${replay_src}/sequence_reader.cpp)
  set(sequence_reader_libs facestream_core facestream_geometry PkgConfig::FUZZ_FFMPEG nlohmann_json::nlohmann_json
      opencv_core glm::glm)
  set(aam_loader_code ${aam_src}/aam_model.cpp ${aam_src}/shape_model.cpp ${aam_src}/feature_image.cpp
      ${aam_src}/landmarks.cpp)
  set(aam_loader_libs facestream_core opencv_core opencv_imgproc)
  set(reader_includes ${PROJECT_SOURCE_DIR}/replay/include ${PROJECT_SOURCE_DIR}/stages/aam/include)
else()
  set(sequence_reader_libs facestream_replay)
  set(aam_loader_libs facestream_aam)
  # Writes the committed seeds of both (see make_seeds.cpp); built on demand only.
  add_executable(fuzz_make_seeds EXCLUDE_FROM_ALL make_seeds.cpp)
  target_include_directories(fuzz_make_seeds PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../replay)
  target_link_libraries(fuzz_make_seeds PRIVATE facestream_replay facestream_aam opencv_imgcodecs opencv_imgproc
                        facestream_warnings)
endif()
facestream_fuzz_target(fuzz_sequence SOURCES fuzz_sequence.cpp ${sequence_reader_code} LIBS ${sequence_reader_libs}
                       INCLUDES ${reader_includes})
facestream_fuzz_target(fuzz_aam_model SOURCES fuzz_aam_model.cpp ${aam_loader_code} LIBS ${aam_loader_libs}
                       INCLUDES ${reader_includes})

# The network receiver's depayloaded-frame path (stages/network): the loss
# counter and the frame decoder only, without GStreamer (the RTP parsing
# before them is GStreamer's own).
set(network_src ${PROJECT_SOURCE_DIR}/stages/network/src)
if(FACESTREAM_FUZZ)
  set(depayloaded_frame_code ${network_src}/depayloaded_frame.cpp ${network_src}/rtp_frame_loss_counter.cpp
      ${network_src}/rtp_format_check.cpp)
  set(depayloaded_frame_libs facestream_core opencv_core opencv_imgcodecs)
else()
  set(depayloaded_frame_code "")
  set(depayloaded_frame_libs facestream_network)
endif()
facestream_fuzz_target(fuzz_depayloaded_frame SOURCES fuzz_depayloaded_frame.cpp ${depayloaded_frame_code}
                       LIBS ${depayloaded_frame_libs} INCLUDES ${PROJECT_SOURCE_DIR}/stages/network/include)
