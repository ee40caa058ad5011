# Protocol unit tests: C3D and VSK readers, JSON message codecs.
pigstream_test(protocol_c3d_test SOURCES c3d_test.cpp c3d_writer.cpp LIBS pigstream::protocol)
pigstream_test(protocol_vsk_test SOURCES vsk_test.cpp LIBS pigstream::protocol)
pigstream_test(protocol_messages_test SOURCES messages_test.cpp LIBS pigstream::protocol nlohmann_json::nlohmann_json)
