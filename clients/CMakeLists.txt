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
