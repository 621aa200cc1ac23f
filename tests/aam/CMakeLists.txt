facestream_test(aam_test
  SOURCES landmarks_test.cpp shape_model_test.cpp feature_image_test.cpp aam_model_test.cpp ic_aam_fitter_test.cpp
          aam_eval_test.cpp illumination_test.cpp person_appearance_test.cpp
  LIBS facestream_aam opencv_imgcodecs)
facestream_benchmark(aam_fit_bench SOURCES aam_fit_bench.cpp LIBS facestream_aam opencv_imgcodecs)
