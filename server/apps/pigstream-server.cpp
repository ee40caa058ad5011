// pigstream-server: see docs/server.md and docs/protocol.md.
#include "pigstream/server/server.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdio>

int main(int argc, char** argv) {
  // Logs go to stderr; stdout carries no data for the server.
  spdlog::set_default_logger(spdlog::stderr_color_mt("pigstream-server"));
  std::string help;
  auto options = pigstream::server::parse_options(argc, argv, &help);
  if (!options.ok()) {
    if (!help.empty()) {
      std::fputs(help.c_str(), stdout);
      return 0;
    }
    // One line, as every program: "pigstream-server: error: ...".
    std::fprintf(stderr, "pigstream-server: error: %s\n", options.status().message().c_str());
    return 2;
  }
  spdlog::set_level(spdlog::level::from_str(options->log_level));
  pigstream::server::Server server(*options);
  if (auto st = server.start(); !st.ok()) {
    spdlog::error("{}", st.message());
    return 1;
  }
  server.run();
  return 0;
}
