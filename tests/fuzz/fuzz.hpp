// Support for the libFuzzer targets of tests/fuzz (docs/fuzzing.md): the input as text, and
// a check that stops the run with a message (libFuzzer then saves the input as a crash).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

namespace pigstream::fuzz {

inline std::string_view text(const std::uint8_t* data, std::size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// A property the decoder must keep for every input; false aborts with `what`.
inline void check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "pigstream fuzz: property broken: %s\n", what);
    std::abort();
  }
}

}  // namespace pigstream::fuzz
