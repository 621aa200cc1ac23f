facestream_test(avatar_test SOURCES expression_fitter_test.cpp box_qp_test.cpp LIBS facestream_avatar opencv_calib3d)
# box_qp_test checks the stage's private bounded-QP solver directly: it is
# the part whose exactness every weight depends on.
target_include_directories(avatar_test PRIVATE ${PROJECT_SOURCE_DIR}/stages/avatar/src)
