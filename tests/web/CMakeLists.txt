# The web component's end-to-end test (the display in headless Chromium) and the Python
# subscriber example's, run against the real
# pigstream-server and pigstream-replay in build/bin (ctest does not build them: the whole
# build comes first, as in scripts/test.sh). Configured when /usr/bin/python3 (and, for
# the display, Chromium) is present (pigstream_test_tool in tests/CMakeLists.txt); at run
# time both still exit 77 (skipped) when a program or Chromium is missing, except under
# CI=true where they fail.
if(NOT PIGSTREAM_PYTHON3)
  return()
endif()

if(PIGSTREAM_CHROMIUM)
add_test(NAME browser.display
  COMMAND ${PIGSTREAM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/display_test.py
          --bin-dir ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} --out ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(browser.display PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 180
  LABELS "browser;e2e" RESOURCE_LOCK chromium)
# Issue 15: targets through the page, cues, cues-only mode; figures at 100 and 1000 Hz.
add_test(NAME browser.biofeedback
  COMMAND ${PIGSTREAM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/biofeedback_test.py
          --bin-dir ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} --out ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(browser.biofeedback PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 180
  LABELS "browser;e2e" RESOURCE_LOCK chromium)
endif()

add_test(NAME python.elbows_example
  COMMAND ${PIGSTREAM_PYTHON3} ${CMAKE_SOURCE_DIR}/clients/python/pigstream_elbows_test.py
          --bin-dir ${CMAKE_RUNTIME_OUTPUT_DIRECTORY})
set_tests_properties(python.elbows_example PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120
  LABELS "python;e2e" ENVIRONMENT "PIGSTREAM_TEST_LOGS=${CMAKE_CURRENT_BINARY_DIR}/python")
