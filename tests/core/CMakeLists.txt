pigstream_test(rotation_test SOURCES rotation_test.cpp LIBS pigstream::core)
pigstream_test(model_test SOURCES model_test.cpp LIBS pigstream::core)
pigstream_test(pipeline_test SOURCES pipeline_test.cpp LIBS pigstream::core)
