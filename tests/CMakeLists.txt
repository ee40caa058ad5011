# Which test tools are here. PIGSTREAM_TESTS_MODE (top-level CMakeLists.txt) is AUTO or ON:
# under AUTO a missing tool leaves its tests out with one line saying so; under ON (and
# CI=true) it is an error. scripts/deps.sh test installs every tool.
function(pigstream_test_tool found what tests)
  if(${found})
    return()
  endif()
  if(PIGSTREAM_TESTS_MODE STREQUAL "ON")
    message(FATAL_ERROR "pigstream: ${what} not found, needed by ${tests} (PIGSTREAM_BUILD_TESTS=ON or CI=true); scripts/deps.sh test installs it")
  endif()
  message(NOTICE "pigstream: ${what} not found: ${tests} not configured (scripts/deps.sh test installs it)")
endfunction()

find_package(GTest)
if(GTest_FOUND AND NOT TARGET GTest::gmock)
  set(GTest_FOUND FALSE)  # Debian's libgmock-dev is a separate package
endif()
pigstream_test_tool(GTest_FOUND "GoogleTest/GoogleMock (libgtest-dev, libgmock-dev)" "the unit and integration tests")
find_package(benchmark QUIET)
pigstream_test_tool(benchmark_FOUND "Google Benchmark (libbenchmark-dev)" "pigstream-bench and protocol_bench")
# The tests run Python (stdlib) and the reference checkers (numpy) with Debian's
# /usr/bin/python3, as a user of the README would.
set(PIGSTREAM_PYTHON3 FALSE)
set(PIGSTREAM_PYTHON3_NUMPY FALSE)
if(EXISTS /usr/bin/python3)
  set(PIGSTREAM_PYTHON3 /usr/bin/python3)
  execute_process(COMMAND /usr/bin/python3 -c "import numpy" RESULT_VARIABLE _numpy_rc OUTPUT_QUIET ERROR_QUIET)
  if(_numpy_rc EQUAL 0)
    set(PIGSTREAM_PYTHON3_NUMPY TRUE)
  endif()
endif()
pigstream_test_tool(PIGSTREAM_PYTHON3 "/usr/bin/python3 (python3)"
  "the browser, Python example and run.sh tests")
if(PIGSTREAM_PYTHON3)
  pigstream_test_tool(PIGSTREAM_PYTHON3_NUMPY "numpy for /usr/bin/python3 (python3-numpy)"
    "the Nexus acceptance and README tests")
endif()
find_program(PIGSTREAM_CHROMIUM NAMES chromium PATHS /usr/bin NO_DEFAULT_PATH)
pigstream_test_tool(PIGSTREAM_CHROMIUM "Chromium (chromium)" "the browser test")
find_program(PIGSTREAM_CLANG_FORMAT NAMES clang-format)
pigstream_test_tool(PIGSTREAM_CLANG_FORMAT "clang-format" "the format check")
find_program(PIGSTREAM_GIT NAMES git)
pigstream_test_tool(PIGSTREAM_GIT "git" "the format check")

if(NOT GTest_FOUND)
  foreach(unit bench web docs packaging soak)
    if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${unit}/CMakeLists.txt)
      add_subdirectory(${unit})
    endif()
  endforeach()
  return()
endif()

include(GoogleTest)

# Test support: reference-data lookup and helpers to run the real programs.
add_library(pigstream_testsupport STATIC support/refdata.cpp)
add_library(pigstream::testsupport ALIAS pigstream_testsupport)
target_include_directories(pigstream_testsupport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(pigstream_testsupport PUBLIC GTest::gtest)
target_compile_definitions(pigstream_testsupport PRIVATE
  PIGSTREAM_REFDATA_DEFAULT="${PIGSTREAM_REFDATA}"
  PIGSTREAM_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
  PIGSTREAM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
pigstream_warnings(pigstream_testsupport)

# pigstream_test(NAME SOURCES a.cpp... LIBS lib... [LABELS l...] [TIMEOUT s] [SERIAL])
# One GoogleTest executable; each test case becomes a ctest test. SERIAL: its cases never
# run beside another test (load-sensitive loopback tests).
function(pigstream_test name)
  cmake_parse_arguments(T "SERIAL" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} pigstream::testsupport GTest::gtest GTest::gmock GTest::gtest_main)
  pigstream_warnings(${name})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 300)
  endif()
  set(_serial FALSE)
  if(T_SERIAL)
    set(_serial TRUE)
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST
    PROPERTIES TIMEOUT ${T_TIMEOUT} LABELS "${T_LABELS}" RUN_SERIAL ${_serial})
endfunction()

foreach(unit core protocol server clients web bench docs packaging soak)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${unit}/CMakeLists.txt)
    add_subdirectory(${unit})
  endif()
endforeach()
if(PIGSTREAM_WITH_NATS)
  add_subdirectory(nats)  # needs the server built with NATS (PIGSTREAM_NATS)
elseif(NOT _nats_mode MATCHES "^(OFF|FALSE|NO|0)$")
  pigstream_test_tool(PIGSTREAM_WITH_NATS "libnats (libnats-dev)" "the NATS tests (tests/nats)")
endif()
