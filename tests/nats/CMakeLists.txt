# NATS tests (docs/scaling.md): a real `nats-server -js` on a free loopback port, the real
# pigstream-server(s) with --nats, libnats in the test as the bridge and the tap.
find_program(PIGSTREAM_NATS_SERVER NAMES nats-server PATHS /usr/sbin /usr/bin)
pigstream_test_tool(PIGSTREAM_NATS_SERVER "nats-server (nats-server)" "the NATS tests")
if(NOT PIGSTREAM_NATS_SERVER)
  return()
endif()
pigstream_test(nats_test SOURCES nats_test.cpp
  LIBS pigstream_clients_programs pigstream::server_harness pigstream::clients pigstream::protocol cnats::nats
    nlohmann_json::nlohmann_json
  TIMEOUT 300 SERIAL)
target_compile_definitions(nats_test PRIVATE PIGSTREAM_NATS_SERVER="${PIGSTREAM_NATS_SERVER}")
add_dependencies(nats_test pigstream-server pigstream-replay pigstream-record)

# docker/compose.yaml's commands run natively (CI has no Docker engine).
pigstream_test(compose_test SOURCES compose_test.cpp
  LIBS pigstream_clients_programs pigstream::server_harness pigstream::clients pigstream::protocol cnats::nats
    nlohmann_json::nlohmann_json
  TIMEOUT 120 SERIAL)
target_compile_definitions(compose_test PRIVATE PIGSTREAM_NATS_SERVER="${PIGSTREAM_NATS_SERVER}")
add_dependencies(compose_test pigstream-server)
