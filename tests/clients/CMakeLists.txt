# Clients tests (owned by the clients engineer; the core engineer appends the
# pigstream-process block below the marked line).

pigstream_test(take_test SOURCES take_test.cpp LIBS pigstream::clients)
pigstream_test(pacing_test SOURCES pacing_test.cpp LIBS pigstream::clients)
pigstream_test(synthetic_test SOURCES synthetic_test.cpp LIBS pigstream::clients)
