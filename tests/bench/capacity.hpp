// pigstream-bench's capacity, cost and offline figures (docs/benchmarks.md, "Capacity",
// "How cost grows", "Offline").
//   capacity: the highest paced ingest (frames/s, UDP) at which every frame reaches every
//             TCP subscriber (or, without subscribers, is processed) and the target keeps
//             up, by doubling then bisection on the rate, for the real pigstream-server and
//             the do-nothing relay in the same run; and the target's CPU at 1000 Hz.
//   cost:     the server's CPU per ingested frame and resident memory against subscribers
//             and subjects.
//   offline:  pigstream-process's frames/s and peak memory on the walking reference trial
//             and on synthetic trials of 10,000 and 100,000 frames.
// Each returns the process exit code or its figures (units in the keys); `errors` collects
// what could not be measured. Not thread-safe (one run at a time).
#pragma once

#include "e2e.hpp"

#include <string>
#include <vector>

namespace pigstream::bench {

int capacity_main(int argc, char** argv, const std::string& self_path);

// For `pigstream-bench --json`. `server` empty: beside this program.
std::vector<Figure> capacity_figures(const std::string& self_path, const std::string& server,
                                     std::vector<std::string>& errors);
std::vector<Figure> cost_figures(const std::string& self_path, const std::string& server,
                                 std::vector<std::string>& errors);
std::vector<Figure> offline_figures(const std::string& self_path, std::vector<std::string>& errors);

}  // namespace pigstream::bench
