# Server tests. The harness (spawn the real pigstream-server, ports file, HTTP, TCP lines,
# UDP, /metrics) is a library other tests may link: pigstream::server_harness.
add_library(pigstream_server_harness STATIC harness.cpp)
add_library(pigstream::server_harness ALIAS pigstream_server_harness)
target_include_directories(pigstream_server_harness PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pigstream_server_harness PUBLIC pigstream::testsupport)
pigstream_warnings(pigstream_server_harness)

# Units inside server/src (line splitting, options) linked from the server library.
pigstream_test(server_unit_test SOURCES server_unit_test.cpp LIBS pigstream::server)
target_include_directories(server_unit_test PRIVATE ${CMAKE_SOURCE_DIR}/server/src)
# SubscriberSession's queue, direct writes and WriteBatch with a transport double.
pigstream_test(session_test SOURCES session_test.cpp LIBS pigstream::server)
target_include_directories(session_test PRIVATE ${CMAKE_SOURCE_DIR}/server/src)

# Loopback integration tests against the real binary.
pigstream_test(server_test SOURCES server_test.cpp
  LIBS pigstream::server_harness pigstream::clients pigstream::protocol nlohmann_json::nlohmann_json
  TIMEOUT 600 SERIAL)
add_dependencies(server_test pigstream-server)
if(TARGET pigstream-process)
  add_dependencies(server_test pigstream-process)  # compared against in one test
endif()

# Issue 15: targets, feedback, smoothing, gaps against the real binary.
pigstream_test(biofeedback_test SOURCES biofeedback_test.cpp
  LIBS pigstream::server_harness pigstream::clients pigstream::protocol nlohmann_json::nlohmann_json
  TIMEOUT 300)
add_dependencies(biofeedback_test pigstream-server)

# Issue 11 hardening (limits, access, state dir, persistence) against the real binary.
pigstream_test(hardening_test SOURCES hardening_test.cpp
  LIBS pigstream::server_harness pigstream::protocol nlohmann_json::nlohmann_json
  TIMEOUT 300 SERIAL)
add_dependencies(hardening_test pigstream-server)
