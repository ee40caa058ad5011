# The soak test (tests/soak/soak.sh, docs/soak.md): 30 s against the real server, alone.
# Release suite only: under ASan the allocator's quarantine grows RSS by design (the RSS rule
# would measure ASan) and the 1000 Hz streams do not keep up, so build-asan leaves it out.
if(PIGSTREAM_SANITIZE)
  message(STATUS "pigstream: soak_30s is left out of sanitizer builds (Release suite only)")
  return()
endif()
find_program(PIGSTREAM_CURL NAMES curl)
pigstream_test_tool(PIGSTREAM_CURL "curl" "soak_30s")
if(NOT PIGSTREAM_CURL)
  return()
endif()
add_test(NAME soak_30s
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/soak.sh --seconds 30 --bin ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
set_tests_properties(soak_30s PROPERTIES RUN_SERIAL TRUE TIMEOUT 180 LABELS soak)
