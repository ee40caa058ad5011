# PIGSTREAM_FUZZ=ON (top-level CMakeLists.txt): checks the compiler and the libFuzzer runtime,
# then instruments everything built in this tree (core, protocol, tests/fuzz) for coverage
# and ASan+UBSan. tests/fuzz/run.sh configures it with clang++-14 in its own build directory.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "pigstream: PIGSTREAM_FUZZ=ON needs clang (libFuzzer), not "
    "${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER}: configure a separate build directory "
    "with -DCMAKE_CXX_COMPILER=clang++-14 (tests/fuzz/run.sh does; scripts/deps.sh test "
    "installs clang-14 and libclang-rt-14-dev)")
endif()
if(PIGSTREAM_SANITIZE)
  message(FATAL_ERROR "pigstream: PIGSTREAM_FUZZ=ON sets its own sanitizers; leave PIGSTREAM_SANITIZE empty")
endif()

# The libFuzzer runtime (libclang_rt.fuzzer, Debian's libclang-rt-14-dev) must link.
include(CheckCXXSourceCompiles)
set(CMAKE_REQUIRED_FLAGS "-fsanitize=fuzzer,address,undefined")
set(CMAKE_REQUIRED_LINK_OPTIONS "-fsanitize=fuzzer,address,undefined")
check_cxx_source_compiles([[
#include <cstddef>
#include <cstdint>
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t*, std::size_t) { return 0; }
]] PIGSTREAM_HAVE_LIBFUZZER)
unset(CMAKE_REQUIRED_FLAGS)
unset(CMAKE_REQUIRED_LINK_OPTIONS)
if(NOT PIGSTREAM_HAVE_LIBFUZZER)
  message(FATAL_ERROR "pigstream: ${CMAKE_CXX_COMPILER} cannot link -fsanitize=fuzzer,address,undefined: "
    "the libFuzzer/sanitizer runtime is missing (Debian: libclang-rt-14-dev; scripts/deps.sh test installs it)")
endif()

# Coverage instrumentation everywhere; the libFuzzer main only in the fuzz targets
# (pigstream_fuzz_target in tests/fuzz/CMakeLists.txt).
add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all
  -fno-omit-frame-pointer -g -O1)
add_link_options(-fsanitize=address,undefined)
