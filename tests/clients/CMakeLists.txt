# Clients tests (owned by the clients engineer; the core engineer appends the
# pigstream-process block below the marked line).

pigstream_test(take_test SOURCES take_test.cpp LIBS pigstream::clients)
pigstream_test(pacing_test SOURCES pacing_test.cpp LIBS pigstream::clients)
pigstream_test(synthetic_test SOURCES synthetic_test.cpp LIBS pigstream::clients)
pigstream_test(c3d_recorder_test SOURCES c3d_recorder_test.cpp LIBS pigstream::clients)
pigstream_test(c3d_file_test SOURCES c3d_file_test.cpp LIBS pigstream::clients)

# Loopback tests with the real server and programs (the server harness of tests/server,
# configured before this folder).
if(TARGET pigstream::server_harness)
add_library(pigstream_clients_programs STATIC programs.cpp)
target_include_directories(pigstream_clients_programs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pigstream_clients_programs PUBLIC pigstream::testsupport)
pigstream_warnings(pigstream_clients_programs)
foreach(t replay_test record_test)
  pigstream_test(${t} SOURCES ${t}.cpp LIBS pigstream_clients_programs pigstream::server_harness
    pigstream::protocol nlohmann_json::nlohmann_json TIMEOUT 600)
  add_dependencies(${t} pigstream-server pigstream-replay pigstream-record)
endforeach()
# Every program's command line (--version, --help, bad flags, exit codes).
pigstream_test(cli_test SOURCES cli_test.cpp LIBS pigstream_clients_programs TIMEOUT 300)
add_dependencies(cli_test pigstream-server pigstream-replay pigstream-record pigstream-process)
# (tests/bench adds pigstream-bench to these dependencies.)
endif()

# pigstream-process (core engineer's block).
pigstream_test(process_test SOURCES process_test.cpp LIBS pigstream::clients nlohmann_json::nlohmann_json)
add_dependencies(process_test pigstream-process)

# scripts/run.sh, bounded (--seconds 8) and interrupted, on this build (python3 sends the
# SIGINT as a terminal would).
if(PIGSTREAM_PYTHON3)
  add_test(NAME run_sh_streams_and_stops_cleanly
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_sh_test.sh ${CMAKE_BINARY_DIR} ${CMAKE_SOURCE_DIR})
  set_tests_properties(run_sh_streams_and_stops_cleanly PROPERTIES TIMEOUT 180 LABELS clients)
endif()

# Results as C3D against pigcheck.py and Nexus (refdata; skipped without python3+numpy).
add_executable(nexus_dump nexus_dump.cpp)
target_link_libraries(nexus_dump PRIVATE pigstream::protocol)
pigstream_warnings(nexus_dump)
set_target_properties(nexus_dump PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
if(PIGSTREAM_PYTHON3_NUMPY)
  add_test(NAME C3dResultsAcceptance.TestFilesWalking
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/c3d_results_acceptance.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
            ${CMAKE_BINARY_DIR}/tests ${PIGSTREAM_REFDATA} cadop-pyCGM/Test_Files/Static_trial.c3d
            cadop-pyCGM/Test_Files/Movement_trial.c3d cadop-pyCGM/Test_Files/Test.vsk)
  set_tests_properties(C3dResultsAcceptance.TestFilesWalking PROPERTIES SKIP_RETURN_CODE 77
    TIMEOUT 300 LABELS "refdata")
endif()
