// Google Benchmark of the protocol's per-frame paths: decode_markers (one ingest datagram of
// the 24 PiG markers), encode_kinematics (one full frame) and encode_markers. Run
// build/tests/protocol_bench; figures are recorded in docs/messages.md.
#include "pigstream/protocol/messages.hpp"

#include <benchmark/benchmark.h>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <random>

namespace pigstream::protocol {
namespace {

core::MarkerFrame sample_frame() {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-2000.0, 2000.0);
  core::MarkerFrame f;
  f.frame = 695;
  f.time = 5.791666666666667;
  for (std::size_t k = 0; k < core::kMarkerCount; ++k) {
    // float32 values widened to double, as a C3D replay sends them.
    f.set(static_cast<core::Marker>(k),
          core::Vec3(static_cast<float>(u(rng)), static_cast<float>(u(rng)),
                     static_cast<float>(u(rng))));
  }
  return f;
}

std::string sample_datagram() {
  std::string s;
  encode_markers("S01", sample_frame(), s);
  return s;
}

void BM_DecodeMarkers(benchmark::State& state) {
  const std::string datagram = sample_datagram();
  MarkerMessage msg;
  for (auto _ : state) {
    auto err = decode_markers(datagram, msg);
    benchmark::DoNotOptimize(err);
    benchmark::DoNotOptimize(msg);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * datagram.size()));
  state.counters["bytes"] = static_cast<double>(datagram.size());
}
BENCHMARK(BM_DecodeMarkers);

// The same datagram through nlohmann_json's DOM, for comparison.
void BM_DecodeMarkersNlohmannDom(benchmark::State& state) {
  const std::string datagram = sample_datagram();
  for (auto _ : state) {
    auto j = nlohmann::json::parse(datagram, nullptr, false);
    benchmark::DoNotOptimize(j);
  }
}
BENCHMARK(BM_DecodeMarkersNlohmannDom);

core::Kinematics sample_kinematics() {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-2000.0, 2000.0);
  core::Kinematics k;
  k.frame = 695;
  k.time = 5.791666666666667;
  k.state = core::State::Tracking;
  k.progression = core::Axis::NegX;
  for (auto& j : k.joints) j = core::Vec3(u(rng), u(rng), u(rng));
  for (auto& s : k.segments) {
    s.origin = core::Vec3(u(rng), u(rng), u(rng));
    s.R_lab_segment =
        Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
  }
  for (auto& a : k.angles_deg) a = core::Vec3(u(rng) / 20, u(rng) / 20, u(rng) / 20);
  k.joint_valid.set();
  k.segment_valid.set();
  k.angle_valid.set();
  return k;
}

void BM_EncodeKinematics(benchmark::State& state) {
  const core::Kinematics k = sample_kinematics();
  std::string out;
  out.reserve(8192);
  for (auto _ : state) {
    out.clear();
    encode_kinematics("S01", k, 42, PartsFilter{}, out);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["bytes"] = static_cast<double>(out.size());
}
BENCHMARK(BM_EncodeKinematics);

void BM_EncodeMarkers(benchmark::State& state) {
  const core::MarkerFrame f = sample_frame();
  std::string out;
  out.reserve(4096);
  for (auto _ : state) {
    out.clear();
    encode_markers("S01", f, out);
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_EncodeMarkers);

}  // namespace
}  // namespace pigstream::protocol

BENCHMARK_MAIN();
