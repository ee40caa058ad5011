if(NOT benchmark_FOUND)
  return()  # said by tests/CMakeLists.txt
endif()

# pigstream-bench: Google Benchmark figures (docs/benchmarks.md). `--json` prints every
# figure as one JSON object. Lands in build/bin with the other programs.
file(GLOB PIGSTREAM_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(pigstream-bench ${PIGSTREAM_BENCH_SOURCES})
target_link_libraries(pigstream-bench PRIVATE pigstream::core pigstream::protocol benchmark::benchmark)
target_include_directories(pigstream-bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../core)
pigstream_warnings(pigstream-bench)
set_target_properties(pigstream-bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
# A smoke run so that the program keeps working (not a timing gate).
add_test(NAME pigstream-bench.smoke
  COMMAND pigstream-bench --json --benchmark_min_time=0.001 --benchmark_filter=LockedPipeline)
set_tests_properties(pigstream-bench.smoke PROPERTIES PASS_REGULAR_EXPRESSION "\"LockedPipelineFrame\"")
if(TARGET cli_test)
  add_dependencies(cli_test pigstream-bench)  # tests/clients/cli_test.cpp runs it too
endif()
