cmake_minimum_required(VERSION 3.22)
project(pigstream VERSION 0.1.0 DESCRIPTION "Real-time Plug-in Gait upper-body kinematics" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Programs land in build/bin (docs/clients.md).
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

set(PIGSTREAM_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")
if(PIGSTREAM_SANITIZE)
  add_compile_options(-fsanitize=${PIGSTREAM_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all -O1)
  add_link_options(-fsanitize=${PIGSTREAM_SANITIZE})
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)

# NATS (docs/scaling.md): AUTO (default) builds the --nats support when libnats-dev is found;
# ON requires it; OFF leaves it out. Without it every other feature works as before.
set(PIGSTREAM_NATS AUTO CACHE STRING "NATS/JetStream support (--nats): AUTO, ON or OFF")
set_property(CACHE PIGSTREAM_NATS PROPERTY STRINGS AUTO ON OFF)
string(TOUPPER "${PIGSTREAM_NATS}" _nats_mode)
set(PIGSTREAM_WITH_NATS FALSE)
if(NOT _nats_mode MATCHES "^(OFF|FALSE|NO|0)$")
  # Not find_package(cnats): Debian 12's cnats-config.cmake names a libnats_static.a the
  # package does not ship, and fails the configure.
  find_library(PIGSTREAM_NATS_LIBRARY nats)
  find_path(PIGSTREAM_NATS_INCLUDE nats/nats.h)
  if(PIGSTREAM_NATS_LIBRARY AND PIGSTREAM_NATS_INCLUDE)
    add_library(pigstream_nats_lib UNKNOWN IMPORTED)
    set_target_properties(pigstream_nats_lib PROPERTIES IMPORTED_LOCATION "${PIGSTREAM_NATS_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${PIGSTREAM_NATS_INCLUDE}")
    add_library(cnats::nats ALIAS pigstream_nats_lib)
    set(PIGSTREAM_WITH_NATS TRUE)
    message(STATUS "pigstream: NATS support on (${PIGSTREAM_NATS_LIBRARY})")
  elseif(_nats_mode MATCHES "^(ON|TRUE|YES|1)$")
    message(FATAL_ERROR "pigstream: PIGSTREAM_NATS=ON but libnats (libnats-dev) was not found")
  else()
    message(NOTICE "pigstream: libnats (libnats-dev) not found: built without --nats")
  endif()
endif()

# Tests and benchmarks (tests/CMakeLists.txt, docs/testing.md):
#   AUTO (default) configures the tests whose tools are present and says, one line each,
#        which are left out (so the programs build on a machine with no test tools);
#   ON   configures all of them, and a missing tool is an error (so does CI=true);
#   OFF  configures none (the container's build stage).
set(PIGSTREAM_BUILD_TESTS AUTO CACHE STRING "Tests and benchmarks: AUTO, ON or OFF")
set_property(CACHE PIGSTREAM_BUILD_TESTS PROPERTY STRINGS AUTO ON OFF)
string(TOUPPER "${PIGSTREAM_BUILD_TESTS}" _tests_mode)
if(_tests_mode STREQUAL "TRUE" OR _tests_mode STREQUAL "YES" OR _tests_mode STREQUAL "1")
  set(_tests_mode ON)
elseif(_tests_mode STREQUAL "FALSE" OR _tests_mode STREQUAL "NO" OR _tests_mode STREQUAL "0")
  set(_tests_mode OFF)
endif()
if(NOT _tests_mode MATCHES "^(AUTO|ON|OFF)$")
  message(FATAL_ERROR "PIGSTREAM_BUILD_TESTS must be AUTO, ON or OFF, not '${PIGSTREAM_BUILD_TESTS}'")
endif()
if(_tests_mode STREQUAL "AUTO" AND "$ENV{CI}" STREQUAL "true")
  set(_tests_mode ON)  # CI must never skip a test for a missing tool
endif()
set(PIGSTREAM_TESTS_MODE ${_tests_mode})

# Reference data (Nexus-processed C3D/VSK files): never copied into the project.
if(DEFINED ENV{PIGSTREAM_REFDATA} AND NOT PIGSTREAM_REFDATA)
  set(PIGSTREAM_REFDATA "$ENV{PIGSTREAM_REFDATA}" CACHE PATH "Nexus reference data")
endif()
get_filename_component(_default_refdata "${CMAKE_SOURCE_DIR}/../shared/refdata" ABSOLUTE)
set(PIGSTREAM_REFDATA "${_default_refdata}" CACHE PATH "Nexus reference data (shared/refdata beside the source root)")

# Warnings are errors in our own code.
function(pigstream_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Werror -Wshadow -Wnon-virtual-dtor)
endfunction()

# libFuzzer targets (tests/fuzz, docs/fuzzing.md): a separate clang build of core, protocol
# and the fuzz targets only, with -fsanitize=fuzzer,address,undefined (tests/fuzz/run.sh).
option(PIGSTREAM_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only) and nothing else" OFF)
if(PIGSTREAM_FUZZ)
  include(tests/fuzz/fuzz.cmake)
  add_subdirectory(core)
  add_subdirectory(protocol)
  add_subdirectory(tests/fuzz)
  return()
endif()

if(NOT PIGSTREAM_TESTS_MODE STREQUAL "OFF")
  enable_testing()
endif()

add_subdirectory(core)
add_subdirectory(protocol)
add_subdirectory(clients)
add_subdirectory(web)
add_subdirectory(server)
if(PIGSTREAM_TESTS_MODE STREQUAL "OFF")
  message(NOTICE "pigstream: PIGSTREAM_BUILD_TESTS=OFF: no tests or benchmarks configured")
else()
  add_subdirectory(tests)
endif()
