# libFuzzer targets, one per decoder of outside bytes (docs/fuzzing.md). Built only with
# PIGSTREAM_FUZZ=ON (fuzz.cmake: clang, ASan+UBSan, coverage); tests/fuzz/run.sh builds
# them with the seed generator and runs each for a bounded time.
set(PIGSTREAM_FUZZ_TARGETS markers subscribe subject_update lock_request config c3d vsk jsonl
  state ports)

foreach(name ${PIGSTREAM_FUZZ_TARGETS})
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE pigstream::protocol)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  pigstream_warnings(fuzz_${name})
  list(APPEND _fuzz_bins fuzz_${name})
endforeach()

# The config file parser lives with the server's flags; only options.cpp (and auth.cpp, for
# its list splitting) is built here.
target_sources(fuzz_config PRIVATE ${CMAKE_SOURCE_DIR}/server/src/options.cpp
  ${CMAKE_SOURCE_DIR}/server/src/auth.cpp)
target_include_directories(fuzz_config PRIVATE ${CMAKE_SOURCE_DIR}/server/include)
target_link_libraries(fuzz_config PRIVATE Boost::headers Boost::program_options
  nlohmann_json::nlohmann_json)

# Seed corpora from the reference data (never copied into the repository) at run time.
add_executable(pigstream-fuzz-seeds seeds.cpp)
target_link_libraries(pigstream-fuzz-seeds PRIVATE pigstream::protocol)
pigstream_warnings(pigstream-fuzz-seeds)

add_custom_target(fuzz DEPENDS ${_fuzz_bins} pigstream-fuzz-seeds)
