# The browser display (web/static/), embedded as a generated source into the library the
# server links (pigstream::web, web/include/pigstream/web/assets.hpp). names.js, the
# marker and output name lists, is generated from core's tables at build time.
add_executable(pigstream-web-names ${CMAKE_CURRENT_SOURCE_DIR}/tools/names_js.cpp)
target_link_libraries(pigstream-web-names PRIVATE pigstream::core)
set_target_properties(pigstream-web-names PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
pigstream_warnings(pigstream-web-names)

set(_generated ${CMAKE_CURRENT_BINARY_DIR}/generated)
set(_names_js ${_generated}/names.js)
add_custom_command(OUTPUT ${_names_js}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_generated}
  COMMAND pigstream-web-names ${_names_js}
  DEPENDS pigstream-web-names
  COMMENT "Generating the display's name lists"
  VERBATIM)

file(GLOB_RECURSE PIGSTREAM_WEB_FILES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/static/*.html ${CMAKE_CURRENT_SOURCE_DIR}/static/*.js
  ${CMAKE_CURRENT_SOURCE_DIR}/static/*.css ${CMAKE_CURRENT_SOURCE_DIR}/static/*.svg)
set(_web_cpp ${CMAKE_CURRENT_BINARY_DIR}/assets.cpp)
add_custom_command(OUTPUT ${_web_cpp}
  COMMAND ${CMAKE_COMMAND} -DOUT=${_web_cpp}
          "-DBASES=${CMAKE_CURRENT_SOURCE_DIR}/static;${_generated}"
          "-DFILES=${PIGSTREAM_WEB_FILES};${_names_js}" -P ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${PIGSTREAM_WEB_FILES} ${_names_js} ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the web display"
  VERBATIM)
add_library(pigstream_web STATIC ${_web_cpp})
add_library(pigstream::web ALIAS pigstream_web)
target_include_directories(pigstream_web PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
pigstream_warnings(pigstream_web)
