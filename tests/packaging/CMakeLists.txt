# packaging/pigstream.service: its ExecStart line run against this build.
add_test(NAME systemd_unit_execstart
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/service_test.sh ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})
set_tests_properties(systemd_unit_execstart PROPERTIES TIMEOUT 120 LABELS packaging)
