# Tests mirror the source tree: tests/<folder>/<unit>_test.cpp.
# Data-dependent tests GTEST_SKIP() naming the missing path; benchmarks
# (tests/bench) print figures and are never asserted.
include(GoogleTest)

add_library(facestream_test_support STATIC support/test_main.cpp support/test_support.cpp)
target_include_directories(facestream_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(facestream_test_support PUBLIC facestream_core GTest::gtest PRIVATE facestream_warnings)
target_compile_definitions(facestream_test_support PUBLIC
  FACESTREAM_TEST_FIXTURES="${CMAKE_CURRENT_SOURCE_DIR}/fixtures")

# The short rig recording and quick AAM of the streaming tests (local and
# over the network): apart, so the other tests do not link the rig.
add_library(facestream_test_rig STATIC support/test_rig_recording.cpp)
target_include_directories(facestream_test_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(facestream_test_rig PUBLIC facestream_core PRIVATE facestream_replay facestream_aam facestream_detect
  facestream_warnings)

# facestream_test(<name> SOURCES <files...> LIBS <targets...> [LABELS <labels...>])
# One executable per unit; every TEST becomes its own ctest entry.
function(facestream_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE facestream_test_support ${T_LIBS} facestream_warnings)
  # Mesa's dlopen'ed GL drivers (llvmpipe) leak a few bytes at unload, in
  # frames LeakSanitizer cannot symbolise (so no suppression can name them):
  # with ASan, tests labelled "gl" keep every check but leak detection.
  # So do those labelled "net": GStreamer keeps its plugin registry and type
  # system for the life of the process (gst_deinit is not safe to call), which
  # LeakSanitizer reports at exit.
  set(env "")
  if(FACESTREAM_SANITIZE AND ("gl" IN_LIST T_LABELS OR "net" IN_LIST T_LABELS))
    set(env ENVIRONMENT "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1")
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${T_LABELS}" ${env})
endfunction()

# facestream_benchmark(<name> SOURCES <files...> LIBS <targets...>)
# Google Benchmark executables in build/bench/, declared next to the tests of
# the same unit; built with the tests, run by hand, never by ctest.
function(facestream_benchmark name)
  cmake_parse_arguments(B "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${B_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  target_link_libraries(${name} PRIVATE facestream_core ${B_LIBS} benchmark::benchmark facestream_warnings)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endfunction()

foreach(dir core geometry bench detect aam resample gpu replay runtime features track capture network avatar tools cli install)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# Fuzz targets: replayed over their corpus by ctest; fuzzed by tools/fuzz.
add_subdirectory(fuzz)

# test_main's --ctest-skip-exit-code (one-entry binaries: StreamingPipeline,
# FeatureAdaptiveChain): a run whose tests skipped exits 77, which ctest
# reports as skipped; with the flag and no skip it exits 0. Checked on
# aam_test against a data root that does not exist.
if(TARGET aam_test)
  add_test(NAME TestMain.SkippedTestsExit77WithCtestSkipExitCode
           COMMAND sh -c "\"$1\" --gtest_filter=ListImm.* --ctest-skip-exit-code; test $? -eq 77" sh $<TARGET_FILE:aam_test>)
  add_test(NAME TestMain.PassingTestsExit0WithCtestSkipExitCode
           COMMAND $<TARGET_FILE:aam_test> --gtest_filter=ShapeModel.* --ctest-skip-exit-code)
  set_tests_properties(TestMain.SkippedTestsExit77WithCtestSkipExitCode TestMain.PassingTestsExit0WithCtestSkipExitCode
    PROPERTIES ENVIRONMENT "FACESTREAM_DATA=${CMAKE_BINARY_DIR}/tests/no-data-here")
endif()
