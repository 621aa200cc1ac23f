facestream_test(core_test SOURCES config_test.cpp data_root_test.cpp jpeg_header_test.cpp plot_test.cpp LIBS facestream_core)
