cmake_minimum_required(VERSION 3.22)
project(pigstream VERSION 0.1.0 DESCRIPTION "Real-time Plug-in Gait upper-body kinematics" LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Programs land in build/bin (interfaces.md).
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
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)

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

enable_testing()

add_subdirectory(core)
add_subdirectory(protocol)
add_subdirectory(clients)
add_subdirectory(server)
add_subdirectory(tests)
