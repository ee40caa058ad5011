# The clients library (synthetic subject, replay/record logic, HTTP/WebSocket client)
# and one program per clients/apps/pigstream-*.cpp.
file(GLOB PIGSTREAM_CLIENTS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(pigstream_clients STATIC ${PIGSTREAM_CLIENTS_SOURCES})
add_library(pigstream::clients ALIAS pigstream_clients)
target_include_directories(pigstream_clients PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(pigstream_clients PUBLIC pigstream::protocol nlohmann_json::nlohmann_json spdlog::spdlog Boost::headers
  Boost::program_options Threads::Threads)
pigstream_warnings(pigstream_clients)

file(GLOB PIGSTREAM_CLIENT_APPS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/apps/pigstream-*.cpp)
foreach(app_src IN LISTS PIGSTREAM_CLIENT_APPS)
  get_filename_component(app ${app_src} NAME_WE)
  add_executable(${app} ${app_src})
  target_link_libraries(${app} PRIVATE pigstream::clients)
  pigstream_warnings(${app})
endforeach()

# The browser display, embedded as a generated source into a small library the server
# links (build-time resource; no code dependency on the clients library).
file(GLOB_RECURSE PIGSTREAM_WEB_FILES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/web/*.html ${CMAKE_CURRENT_SOURCE_DIR}/web/*.js
  ${CMAKE_CURRENT_SOURCE_DIR}/web/*.css ${CMAKE_CURRENT_SOURCE_DIR}/web/*.svg)
set(_web_cpp ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp)
add_custom_command(OUTPUT ${_web_cpp}
  COMMAND ${CMAKE_COMMAND} -DOUT=${_web_cpp} -DBASE=${CMAKE_CURRENT_SOURCE_DIR}/web
          "-DFILES=${PIGSTREAM_WEB_FILES}" -P ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${PIGSTREAM_WEB_FILES} ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the web display"
  VERBATIM)
add_library(pigstream_web STATIC ${_web_cpp})
add_library(pigstream::web ALIAS pigstream_web)
target_include_directories(pigstream_web PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/web)
