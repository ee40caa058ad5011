# Protocol unit tests: C3D and VSK readers, JSON message codecs.
pigstream_test(protocol_c3d_test SOURCES c3d_test.cpp c3d_writer.cpp LIBS pigstream::protocol)
pigstream_test(protocol_c3d_write_test SOURCES c3d_write_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_c3d_results_test SOURCES c3d_results_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_vsk_test SOURCES vsk_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_messages_test SOURCES messages_test.cpp LIBS pigstream::protocol nlohmann_json::nlohmann_json)
pigstream_test(protocol_jsonl_test SOURCES jsonl_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_labels_test SOURCES labels_test.cpp c3d_writer.cpp LIBS pigstream::protocol)
pigstream_test(protocol_hot_path_test SOURCES hot_path_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_nats_subjects_test SOURCES nats_subjects_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_targets_test SOURCES targets_test.cpp LIBS pigstream::protocol nlohmann_json::nlohmann_json)

# Benchmark of the per-frame codecs (a program, not a ctest test).
if(benchmark_FOUND)
  add_executable(protocol_bench protocol_bench.cpp)
  target_link_libraries(protocol_bench PRIVATE pigstream::protocol nlohmann_json::nlohmann_json benchmark::benchmark)
  pigstream_warnings(protocol_bench)
  set_target_properties(protocol_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
endif()
