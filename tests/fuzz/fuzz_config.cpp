// The server's --config JSON file (server::parse_config_text, server/src/options.cpp).
// Property: accepted options stay in the ranges the flags allow.
#include "fuzz.hpp"

#include "pigstream/server/server.hpp"

using namespace pigstream;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  server::Options o;
  if (server::parse_config_text(o, fuzz::text(data, size), "fuzz.json").ok()) {
    fuzz::check(!o.bind.empty(), "bind is never empty");
    fuzz::check(
        o.max_subjects >= 1 && o.threads >= 1 && o.subscriber_threads >= 1 && o.queue_length >= 1,
        "counts are at least 1");
  }
  return 0;
}
