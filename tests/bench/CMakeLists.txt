if(NOT benchmark_FOUND)
  return()  # said by tests/CMakeLists.txt
endif()

# pigstream-bench: Google Benchmark figures (docs/benchmarks.md). `--json` prints every
# figure as one JSON object. Lands in build/bin with the other programs.
file(GLOB PIGSTREAM_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(pigstream-bench ${PIGSTREAM_BENCH_SOURCES})
target_link_libraries(pigstream-bench PRIVATE pigstream::core pigstream::protocol pigstream::clients
  benchmark::benchmark)
# The walking reference trial of the offline figures (PIGSTREAM_REFDATA overrides it).
target_compile_definitions(pigstream-bench PRIVATE PIGSTREAM_REFDATA_DEFAULT="${PIGSTREAM_REFDATA}")
target_include_directories(pigstream-bench PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../core)
pigstream_warnings(pigstream-bench)
set_target_properties(pigstream-bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
# A smoke run so that the program keeps working (not a timing gate).
add_test(NAME pigstream-bench.smoke
  COMMAND pigstream-bench --json --no-e2e --benchmark_min_time=0.001 --benchmark_filter=LockedPipeline)
set_tests_properties(pigstream-bench.smoke PROPERTIES PASS_REGULAR_EXPRESSION "\"LockedPipelineFrame\"")
# A functional run of the e2e tool: 50 frames to 2 TCP subscribers of the relay and of the
# real server; passes when every subscriber got every frame (no timing is checked).
add_dependencies(pigstream-bench pigstream-process)  # the offline figures run it
if(TARGET pigstream-server)
  add_dependencies(pigstream-bench pigstream-server)
  add_test(NAME pigstream-bench.e2e_smoke
    COMMAND pigstream-bench e2e --server $<TARGET_FILE:pigstream-server> --rates 200 --subs 2
            --ingest udp,tcp --transport tcp,ws --frames 50 --warmup 0 --require-all)
  # --repeat: two alternating runs of each program combined by their medians.
  add_test(NAME pigstream-bench.e2e_repeat_smoke
    COMMAND pigstream-bench e2e --server $<TARGET_FILE:pigstream-server> --rates 200 --subs 1
            --frames 30 --warmup 0 --repeat 2 --require-all)
  set_tests_properties(pigstream-bench.e2e_repeat_smoke PROPERTIES FAIL_REGULAR_EXPRESSION "error"
    PASS_REGULAR_EXPRESSION
    "median of 2 runs:[^\n]*\n[^\n]*relay [^\n]*sent 60  lost 0 [^\n]*\n[^\n]*server [^\n]*sent 60  lost 0 [^\n]*\n[^\n]*ratio")
  # A functional run of the capacity search (short steps, a low cap): passes when both
  # programs start, take frames and the search finishes (exit 0); the rates are not checked.
  add_test(NAME pigstream-bench.capacity_smoke
    COMMAND pigstream-bench capacity --server $<TARGET_FILE:pigstream-server> --subjects 1,2
            --subs 0,2 --seconds 0.05 --cap 2000)
endif()
if(TARGET cli_test)
  add_dependencies(cli_test pigstream-bench)  # tests/clients/cli_test.cpp runs it too
endif()
