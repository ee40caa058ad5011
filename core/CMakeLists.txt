file(GLOB PIGSTREAM_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(pigstream_core STATIC ${PIGSTREAM_CORE_SOURCES})
add_library(pigstream::core ALIAS pigstream_core)
target_include_directories(pigstream_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(pigstream_core PUBLIC Eigen3::Eigen)
pigstream_warnings(pigstream_core)
# The model never reads errno: lets sqrt compile to one instruction on the hot path.
target_compile_options(pigstream_core PRIVATE -fno-math-errno)
# core/include/pigstream/core/version.hpp must name the project's version.
file(STRINGS ${CMAKE_CURRENT_SOURCE_DIR}/include/pigstream/core/version.hpp _pigstream_version_line
  REGEX "kVersion = \"")
if(NOT _pigstream_version_line MATCHES "\"${PROJECT_VERSION}\"")
  message(FATAL_ERROR "core/include/pigstream/core/version.hpp does not say ${PROJECT_VERSION}")
endif()
