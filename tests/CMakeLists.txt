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

foreach(unit core protocol server clients bench browser docs)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${unit}/CMakeLists.txt)
    add_subdirectory(${unit})
  endif()
endforeach()
