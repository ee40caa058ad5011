// pigstream-bench: the hot paths of the model, one figure each (docs/benchmarks.md).
//   pigstream-bench [--json [--no-e2e]] [Google Benchmark flags, e.g. --benchmark_filter=Locked]
//   pigstream-bench e2e [options]     end to end against the do-nothing relay (e2e.hpp)
//   pigstream-bench relay --ports-file F   the relay itself
//   pigstream-bench capacity [options] highest sustained ingest, cost, offline (capacity.hpp)
// --json prints one JSON object on stdout instead of the console table: the named figures
// (core_ns_per_frame, encode_ns_per_frame, decode_ns_per_frame, decode_varying_ns_per_frame,
// core_instructions_per_frame, e2e_..._us ...) and
// {"benchmarks":{NAME:{"real_ns":..,"cpu_ns":..,"iterations":.., "per_second":..}}}.
#include "capacity.hpp"
#include "e2e.hpp"
#include "pigstream/core/model.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/core/rotation.hpp"
#include "pigstream/core/version.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pose.hpp"

#include <benchmark/benchmark.h>

#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

namespace {

using namespace pigstream;
using core::Marker;
using core::Vec3;

// 1024 jittered frames of the synthetic subject walking along -X (so the branch
// predictor does not learn one frame), numbered consecutively.
std::vector<core::MarkerFrame> walking_frames() {
  std::vector<core::MarkerFrame> frames;
  std::mt19937_64 rng(1);
  std::normal_distribution<double> jitter(0, 3);
  for (int i = 0; i < 1024; ++i) {
    core::MarkerFrame f = testpose::moved(
        testpose::frame(i + 1), core::rotation_z(0.01 * std::sin(i * 0.1)), Vec3(-12.0 * i, 0, 0));
    for (auto& p : f.p_lab) p += Vec3(jitter(rng), jitter(rng), jitter(rng));
    frames.push_back(f);
  }
  return frames;
}

core::SubjectConfig bench_config() {
  core::SubjectConfig c;
  c.measurements = testpose::measurements();
  c.head_offset.mode = core::HeadOffsetPolicy::Mode::Auto;
  return c;
}

// One frame through a locked pipeline: sequencing, joint centres, segments, angles.
void LockedPipelineFrame(benchmark::State& state) {
  const auto frames = walking_frames();
  core::Pipeline p(bench_config());
  core::Kinematics k;
  p.start_calibration();
  for (int i = 0; i < 100; ++i) p.process(testpose::frame(i + 1), k);
  if (!p.lock().ok()) state.SkipWithError("lock failed");
  std::int64_t number = 1;
  std::size_t i = 0;
  for (auto _ : state) {
    core::MarkerFrame& f = const_cast<core::MarkerFrame&>(frames[i]);
    f.frame = number++;
    benchmark::DoNotOptimize(p.process(f, k));
    benchmark::DoNotOptimize(k.angles_deg.data());
    i = (i + 1) & 1023;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(LockedPipelineFrame);

// The model alone (compute_kinematics), every output valid.
void ComputeKinematics(benchmark::State& state) {
  const auto frames = walking_frames();
  const auto fixed = core::fixed_values(testpose::measurements());
  core::ModelParams params;
  params.progression = core::Axis::NegX;
  params.head_offset_rad = 0.2;
  params.state = core::State::Tracking;
  core::Kinematics k;
  std::size_t i = 0;
  for (auto _ : state) {
    core::compute_kinematics(frames[i], fixed, params, k);
    benchmark::DoNotOptimize(k.angles_deg.data());
    i = (i + 1) & 1023;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(ComputeKinematics);

void Chord(benchmark::State& state) {
  const core::MarkerFrame f = testpose::frame();
  Vec3 M = f.at(Marker::LSHO);
  const Vec3 P = testpose::kThoraxOrigin, R = P + Vec3(0, 0, 1);
  for (auto _ : state) {
    benchmark::DoNotOptimize(M);
    benchmark::DoNotOptimize(core::chord(M, P, R, 57.0));
  }
}
BENCHMARK(Chord);

void CardanYxz(benchmark::State& state) {
  core::Mat3 R = core::rotation_cardan_yxz(Vec3(0.3, -0.2, 1.1));
  for (auto _ : state) {
    benchmark::DoNotOptimize(R);
    benchmark::DoNotOptimize(core::cardan_yxz(R));
  }
}
BENCHMARK(CardanYxz);

// Encoding one full kinematics frame as JSON (the server's per-frame cost after the model).
void EncodeKinematics(benchmark::State& state) {
  const auto frames = walking_frames();
  core::ModelParams params;
  params.progression = core::Axis::NegX;
  core::Kinematics k;
  core::compute_kinematics(frames[5], core::fixed_values(testpose::measurements()), params, k);
  std::string out;
  out.reserve(8192);
  for (auto _ : state) {
    out.clear();
    protocol::encode_kinematics("S01", k, 42, protocol::PartsFilter{}, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * out.size()));
}
BENCHMARK(EncodeKinematics);

// Decoding one marker datagram of the 24 markers (the server's per-frame cost before the
// model), as a bridge sends it.
void DecodeMarkers(benchmark::State& state) {
  std::string datagram;
  protocol::encode_markers("S01", walking_frames()[5], datagram);
  protocol::MarkerMessage msg;
  for (auto _ : state) {
    auto err = protocol::decode_markers(datagram, msg);
    benchmark::DoNotOptimize(err);
    benchmark::DoNotOptimize(msg);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * datagram.size()));
}
BENCHMARK(DecodeMarkers);

// 1024 different marker datagrams (float32 coordinates in -2000..3000 mm widened to double,
// so mostly 15 to 17 significant digits and some fewer, about 2% of the markers null), decoded in
// turn: the server meets a new datagram each frame, so neither the branch predictor nor the caches
// learn one.
std::vector<std::string> varying_datagrams() {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> coordinate(-2000.0, 3000.0);
  std::uniform_int_distribution<int> percent(0, 99);
  std::vector<std::string> datagrams(1024);
  for (std::size_t i = 0; i < datagrams.size(); ++i) {
    core::MarkerFrame f;
    f.frame = static_cast<std::int64_t>(i) + 1;
    f.time = static_cast<double>(i) / 100.0;
    for (std::size_t m = 0; m < core::kMarkerCount; ++m) {
      if (percent(rng) < 2) continue;  // occluded: null
      f.set(static_cast<Marker>(m),
            Vec3(static_cast<float>(coordinate(rng)), static_cast<float>(coordinate(rng)),
                 static_cast<float>(coordinate(rng))));
    }
    protocol::encode_markers("Movement_trial", f, datagrams[i]);
  }
  return datagrams;
}

void DecodeMarkersVarying(benchmark::State& state) {
  const std::vector<std::string> datagrams = varying_datagrams();
  protocol::MarkerMessage msg;
  std::size_t i = 0, bytes = 0;
  for (auto _ : state) {
    auto err = protocol::decode_markers(datagrams[i], msg);
    benchmark::DoNotOptimize(err);
    benchmark::DoNotOptimize(msg);
    bytes += datagrams[i].size();
    i = (i + 1) & 1023;
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(DecodeMarkersVarying);

// Exactly `n` locked frames through LockedPipelineFrame's pipeline, for an instruction
// count under callgrind (`pigstream-bench core-frames N`).
int core_frames(long n) {
  const auto frames = walking_frames();
  core::Pipeline p(bench_config());
  core::Kinematics k;
  p.start_calibration();
  for (int i = 0; i < 100; ++i) p.process(testpose::frame(i + 1), k);
  if (!p.lock().ok()) return 1;
  double sum = 0;
  for (long i = 0; i < n; ++i) {
    core::MarkerFrame f = frames[static_cast<std::size_t>(i) & 1023];
    f.frame = i + 1;
    p.process(f, k);
    sum += k.angles_deg[0].x();
  }
  return sum == 12345.678 ? 3 : 0;  // keeps the loop
}

// Instructions of Pipeline::process per locked frame, counted by callgrind (difference
// of two runs, so the calibration and start-up cancel); negative when valgrind is absent.
double core_instructions_per_frame(const std::string& self) {
  auto collected = [&](long n) -> double {
    const std::string cmd =
        "valgrind --tool=callgrind --callgrind-out-file=/dev/null "
        "'--toggle-collect=pigstream::core::Pipeline::process*' '" +
        self + "' core-frames " + std::to_string(n) + " 2>&1";
    FILE* pipe = popen(cmd.c_str(), "r");
    if (!pipe) return -1;
    char line[512];
    double value = -1;
    while (std::fgets(line, sizeof line, pipe)) {
      const char* c = std::strstr(line, "Collected : ");
      if (c) value = std::atof(c + 12);
    }
    return pclose(pipe) == 0 ? value : -1;
  };
  const double a = collected(1000), b = collected(3000);
  return a > 0 && b > a ? (b - a) / 2000.0 : -1;
}

// Collects every run and prints them as one JSON object at the end.
class JsonReporter : public benchmark::BenchmarkReporter {
 public:
  bool ReportContext(const Context&) override { return true; }
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& r : runs) {
      if (r.error_occurred) {
        errors_.push_back(r.benchmark_name() + ": " + r.error_message);
        continue;
      }
      const double to_ns = 1e9 / benchmark::GetTimeUnitMultiplier(r.time_unit);
      char buf[512];
      std::snprintf(
          buf, sizeof buf,
          "\"%s\":{\"real_ns\":%.3f,\"cpu_ns\":%.3f,\"iterations\":%lld,\"per_second\":%.0f}",
          r.benchmark_name().c_str(), r.GetAdjustedRealTime() * to_ns,
          r.GetAdjustedCPUTime() * to_ns, static_cast<long long>(r.iterations),
          1e9 / (r.GetAdjustedCPUTime() * to_ns));
      entries_.push_back(buf);
      cpu_ns_[r.benchmark_name()] = r.GetAdjustedCPUTime() * to_ns;
    }
  }
  // Named figures printed before "benchmarks" (key -> value, units in the key).
  std::vector<bench::Figure> figures;
  std::vector<std::string> errors;  // figures that could not be measured
  const std::map<std::string, double>& cpu_ns() const { return cpu_ns_; }
  void Finalize() override {}
  void print() const {
    std::string out = "{";
    for (const auto& f : figures) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "\"%s\":%.6g,", f.key.c_str(), f.value);
      out += buf;
    }
    out += "\"unit\":\"ns\",\"benchmarks\":{";
    for (std::size_t i = 0; i < entries_.size(); ++i) out += (i ? "," : "") + entries_[i];
    out += "},\"errors\":[";
    std::vector<std::string> all = errors_;
    all.insert(all.end(), errors.begin(), errors.end());
    for (std::size_t i = 0; i < all.size(); ++i) {
      std::string e;
      for (char c : all[i]) {
        if (c == '"' || c == '\\') e += '\\';
        if (static_cast<unsigned char>(c) >= 0x20) e += c;
      }
      out += (i ? ",\"" : "\"") + e + "\"";
    }
    out += "]}\n";
    std::fputs(out.c_str(), stdout);
  }

 private:
  std::vector<std::string> entries_;
  std::vector<std::string> errors_;
  std::map<std::string, double> cpu_ns_;
};

}  // namespace

constexpr const char* kUsage =
    "Usage: pigstream-bench [--json [--no-e2e]] [Google Benchmark flags]\n"
    "       pigstream-bench e2e [options]   (pigstream-bench e2e --help)\n"
    "       pigstream-bench relay --ports-file FILE\n"
    "       pigstream-bench capacity [options]   (pigstream-bench capacity --help)\n"
    "The model's hot paths, one figure each (docs/benchmarks.md); e2e: the server end to\n"
    "end against a do-nothing relay.\n\n"
    "Options:\n"
    "  --json       print every figure as one JSON object on stdout instead of the table:\n"
    "               the benchmarks, callgrind instructions per frame (with valgrind) and\n"
    "               the e2e matrix, the capacity search, the cost table and the offline\n"
    "               figures (about 5 minutes)\n"
    "  --no-e2e     with --json: leave out the e2e matrix, the instruction count, capacity,\n"
    "               cost and offline\n"
    "  --server P   with --json: the pigstream-server for e2e (default: beside this program)\n"
    "  --version    print the version and exit\n"
    "  -h, --help   this help, then Google Benchmark's own flags\n\n"
    "Google Benchmark's flags (e.g. --benchmark_filter=Locked --benchmark_min_time=0.1):\n";

std::string self_path(const char* argv0) {
  char buf[4096];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  return n > 0 ? std::string(buf, static_cast<std::size_t>(n)) : std::string(argv0);
}

int main(int argc, char** argv) {
  const std::string self = self_path(argv[0]);
  if (argc >= 2 && std::strcmp(argv[1], "e2e") == 0)
    return bench::e2e_main(argc - 2, argv + 2, self);
  if (argc >= 2 && std::strcmp(argv[1], "relay") == 0) return bench::relay_main(argc - 2, argv + 2);
  if (argc >= 2 && std::strcmp(argv[1], "capacity") == 0)
    return bench::capacity_main(argc - 2, argv + 2, self);
  if (argc >= 3 && std::strcmp(argv[1], "core-frames") == 0) return core_frames(std::atol(argv[2]));
  bool json = false, e2e = true;
  std::string server;
  static char program[] = "pigstream-bench", help_flag[] = "--help";
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0) {
      json = true;
    } else if (std::strcmp(argv[i], "--no-e2e") == 0) {
      e2e = false;
    } else if (std::strcmp(argv[i], "--server") == 0 && i + 1 < argc) {
      server = argv[++i];
    } else if (std::strcmp(argv[i], "--version") == 0) {
      std::printf("pigstream-bench %.*s\n", static_cast<int>(core::kVersion.size()),
                  core::kVersion.data());
      return 0;
    } else if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      // Ours first; Google Benchmark then prints its flags and exits 0.
      std::fputs(kUsage, stdout);
      std::fflush(stdout);
      args.push_back(help_flag);
    } else if (i == 0) {
      args.push_back(program);  // errors read "pigstream-bench: error: ..."
    } else {
      args.push_back(argv[i]);
    }
  }
  int n = static_cast<int>(args.size());
  benchmark::Initialize(&n, args.data());
  if (benchmark::ReportUnrecognizedArguments(n, args.data())) return 2;
  if (json) {
    JsonReporter reporter;
    benchmark::RunSpecifiedBenchmarks(&reporter);
    const auto& cpu = reporter.cpu_ns();
    for (const auto& [key, bench_name] :
         {std::pair{"core_ns_per_frame", "LockedPipelineFrame"},
          std::pair{"model_ns_per_frame", "ComputeKinematics"},
          std::pair{"encode_ns_per_frame", "EncodeKinematics"},
          std::pair{"decode_ns_per_frame", "DecodeMarkers"},
          std::pair{"decode_varying_ns_per_frame", "DecodeMarkersVarying"}}) {
      if (auto it = cpu.find(bench_name); it != cpu.end())
        reporter.figures.push_back({key, it->second});
    }
    if (e2e) {
      const double instructions = core_instructions_per_frame(self);
      if (instructions > 0)
        reporter.figures.push_back({"core_instructions_per_frame", instructions});
      for (auto& f : bench::e2e_figures(self, server)) reporter.figures.push_back(f);
      for (auto& f : bench::capacity_figures(self, server, reporter.errors))
        reporter.figures.push_back(f);
      for (auto& f : bench::cost_figures(self, server, reporter.errors))
        reporter.figures.push_back(f);
      for (auto& f : bench::offline_figures(self, reporter.errors)) reporter.figures.push_back(f);
    }
    reporter.print();
  } else {
    benchmark::RunSpecifiedBenchmarks();
  }
  benchmark::Shutdown();
  return 0;
}
