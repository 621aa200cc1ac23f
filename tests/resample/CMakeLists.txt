facestream_test(resample_test
  SOURCES spectral_sampler_test.cpp color_regression_test.cpp baselines_test.cpp simplification_metrics_test.cpp
          resample_config_test.cpp spectral_relaxation_test.cpp spectral_greedy_test.cpp
          spectral_elimination_test.cpp spectral_surface_test.cpp
  LIBS facestream_resample facestream_geometry TBB::tbb)

# The issue-4 benchmark (Lee Perry-Smith at 1,004k points). CGAL's point-set
# simplifiers run beside ours only when CGAL (Debian libcgal-dev) is found.
facestream_benchmark(resample_simplify_bench
  SOURCES simplify_bench.cpp
  LIBS facestream_resample facestream_geometry TBB::tbb)
find_package(CGAL QUIET)
if(CGAL_FOUND)
  target_link_libraries(resample_simplify_bench PRIVATE CGAL::CGAL)
  target_compile_definitions(resample_simplify_bench PRIVATE FACESTREAM_HAVE_CGAL CGAL_LINKED_WITH_TBB)
  message(STATUS "resample benchmark: CGAL ${CGAL_VERSION} found, CGAL simplifiers included")
else()
  message(STATUS "resample benchmark: CGAL not found, CGAL simplifiers left out")
endif()
