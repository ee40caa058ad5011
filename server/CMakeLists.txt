# The server library (listeners, sessions, per-subject pipelines, fan-out, HTTP control)
# and the pigstream-server program.
file(GLOB PIGSTREAM_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
if(PIGSTREAM_SERVER_SOURCES)
  add_library(pigstream_server STATIC ${PIGSTREAM_SERVER_SOURCES})
  add_library(pigstream::server ALIAS pigstream_server)
  target_include_directories(pigstream_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(pigstream_server PUBLIC pigstream::protocol pigstream::web spdlog::spdlog
    Boost::headers Boost::program_options Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
  pigstream_warnings(pigstream_server)
  add_executable(pigstream-server ${CMAKE_CURRENT_SOURCE_DIR}/apps/pigstream-server.cpp)
  target_link_libraries(pigstream-server PRIVATE pigstream::server)
  pigstream_warnings(pigstream-server)
endif()
