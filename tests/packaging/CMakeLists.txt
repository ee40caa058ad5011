# packaging/pigstream.service: its ExecStart line run against this build (needs
# /usr/bin/python3 for the config and /health; the server and replay programs).
if(PIGSTREAM_PYTHON3)
  add_test(NAME systemd_unit_execstart
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/service_test.sh ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
  set_tests_properties(systemd_unit_execstart PROPERTIES TIMEOUT 120 LABELS packaging)
endif()
