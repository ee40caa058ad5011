// pigstream-bench's end-to-end modes (docs/benchmarks.md, "End to end").
//   relay: a do-nothing relay (one epoll thread; per marker datagram or TCP line it copies
//          subject and frame into a fixed 2.5 KB kinematics line and send()s it to every
//          TCP subscriber), the floor the server is compared with.
//   e2e:   starts the relay and the real pigstream-server in turn, drives each with the
//          same paced marker frames and the same subscribers, prints latency percentiles,
//          loss and the target's CPU, and the server/relay ratios.
// Both return the process exit code. Not thread-safe to call twice at once (signals).
#pragma once

#include <string>
#include <vector>

namespace pigstream::bench {

int relay_main(int argc, char** argv);
int e2e_main(int argc, char** argv, const std::string& self_path);

// The e2e figures of one run, for `pigstream-bench --json` (key -> value, units in keys).
struct Figure {
  std::string key;
  double value;
};
// Runs the --json matrix (a few seconds per configuration) and returns its figures;
// `server` is the pigstream-server binary. Empty when it cannot start the programs.
std::vector<Figure> e2e_figures(const std::string& self_path, const std::string& server);

}  // namespace pigstream::bench
