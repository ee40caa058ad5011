// pigstream-bench: the hot paths of the model, one figure each (docs/benchmarks.md).
//   pigstream-bench [--json] [Google Benchmark flags, e.g. --benchmark_filter=Locked]
// --json prints one JSON object {"unit":"ns","benchmarks":{NAME:{"real_ns":..,"cpu_ns":..,
// "iterations":..,"per_second":..}}} on stdout instead of the console table.
#include "pigstream/core/model.hpp"
#include "pigstream/core/pipeline.hpp"
#include "pigstream/core/rotation.hpp"
#include "pigstream/core/version.hpp"
#include "pigstream/protocol/messages.hpp"
#include "pose.hpp"

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstring>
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
    }
  }
  void Finalize() override {
    std::string out = "{\"unit\":\"ns\",\"benchmarks\":{";
    for (std::size_t i = 0; i < entries_.size(); ++i) out += (i ? "," : "") + entries_[i];
    out += "},\"errors\":[";
    for (std::size_t i = 0; i < errors_.size(); ++i) out += (i ? ",\"" : "\"") + errors_[i] + "\"";
    out += "]}\n";
    std::fputs(out.c_str(), stdout);
  }

 private:
  std::vector<std::string> entries_;
  std::vector<std::string> errors_;
};

}  // namespace

constexpr const char* kUsage =
    "Usage: pigstream-bench [--json] [Google Benchmark flags]\n"
    "The model's hot paths, one figure each (docs/benchmarks.md).\n\n"
    "Options:\n"
    "  --json       print every figure as one JSON object on stdout instead of the table\n"
    "  --version    print the version and exit\n"
    "  -h, --help   this help, then Google Benchmark's own flags\n\n"
    "Google Benchmark's flags (e.g. --benchmark_filter=Locked --benchmark_min_time=0.1):\n";

int main(int argc, char** argv) {
  bool json = false;
  static char program[] = "pigstream-bench", help_flag[] = "--help";
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0) {
      json = true;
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
  } else {
    benchmark::RunSpecifiedBenchmarks();
  }
  benchmark::Shutdown();
  return 0;
}
