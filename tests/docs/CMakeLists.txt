# The README's commands, run as written against this build (they use pigstream-bench and
# the reference checkers).
if(PIGSTREAM_PYTHON3_NUMPY AND benchmark_FOUND)
  add_test(NAME readme_commands
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/readme_test.sh ${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR} ${PIGSTREAM_REFDATA})
  set_tests_properties(readme_commands PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()

if(PIGSTREAM_CLANG_FORMAT AND PIGSTREAM_GIT)
  add_test(NAME clang_format_check COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/format_test.sh ${CMAKE_SOURCE_DIR})
endif()
