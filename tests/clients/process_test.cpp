// pigstream-process, the real program: arguments, errors, measurement precedence and
// the shape of its output (the Nexus comparison itself is tests/core's NexusAcceptance).
#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/c3d.hpp"
#include "pigstream/protocol/jsonl.hpp"
#include "pigstream/protocol/messages.hpp"
#include "refdata.hpp"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

struct Ran {
  int status = -1;
  std::string out, err;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Single-quoted for the shell.
std::string q(const fs::path& p) {
  std::string s(1, '\'');
  s += p.string();
  s += '\'';
  return s;
}

// Runs pigstream-process with `args` (already shell-quoted), capturing stdout and stderr.
Ran run_process(const std::string& args) {
  const fs::path dir =
      fs::temp_directory_path() / ("pigstream-process-test-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path out = dir / "out", err = dir / "err";
  std::string cmd = q(pigstream::testing::bin_dir() / "pigstream-process");
  cmd += ' ';
  cmd += args;
  cmd += " >";
  cmd += q(out);
  cmd += " 2>";
  cmd += q(err);
  Ran r;
  const int rc = std::system(cmd.c_str());
  r.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  r.out = slurp(out);
  r.err = slurp(err);
  fs::remove_all(dir);
  return r;
}

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> v;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);) v.push_back(l);
  return v;
}

TEST(Process, HelpListsTheOptionsAndExitsZero) {
  const Ran r = run_process("--help");
  EXPECT_EQ(r.status, 0);
  for (const char* opt :
       {"--static", "--trial", "--vsk", "--marker-diameter", "--measure", "--head-offset",
        "--progression", "--out", "--out-c3d", "--c3d-format", "--nexus-bones"}) {
    EXPECT_NE(r.out.find(opt), std::string::npos) << opt;
  }
}

TEST(Process, MissingArgumentsGiveOneErrorLineAndNonZeroExit) {
  const Ran r = run_process("--trial x.c3d");
  EXPECT_NE(r.status, 0);
  EXPECT_EQ(lines(r.err).size(), 1u) << r.err;
  EXPECT_NE(r.err.find("--static"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
}

TEST(Process, UnknownOptionAndBadPolicyAreRejected) {
  EXPECT_NE(run_process("--static a --trial b --frobnicate").status, 0);
  const Ran r = run_process("--static a --trial b --head-offset sideways");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("--head-offset"), std::string::npos) << r.err;
  EXPECT_NE(run_process("--static a --trial b --progression +Z").status, 0);
  EXPECT_NE(run_process("--static a --trial b --measure Wingspan=3").status, 0);
}

TEST(Process, UnreadableFileIsNamed) {
  const Ran r = run_process("--static /nonexistent/static.c3d --trial /nonexistent/trial.c3d");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(lines(r.err).size(), 1u) << r.err;
  EXPECT_NE(r.err.find("/nonexistent/static.c3d"), std::string::npos) << r.err;
}

TEST(Process, CorruptC3dIsRejected) {
  const fs::path bad = fs::temp_directory_path() / "pigstream-process-test-bad.c3d";
  std::ofstream(bad) << "this is not a C3D file, not even close";
  const Ran r = run_process("--static " + q(bad) + " --trial " + q(bad));
  fs::remove(bad);
  EXPECT_EQ(r.status, 2);  // bad input
  EXPECT_NE(r.err.find("pigstream-process-test-bad.c3d"), std::string::npos) << r.err;
}

TEST(Process, RequiredMeasurementFoundNowhereIsAnErrorNamingIt) {
  // ROM's C3D has no PROCESSING group: without --vsk nothing gives the measurements.
  PIGSTREAM_REQUIRE_REFDATA(c3d, "cadop-pyCGM/ROM/Sample_Static.c3d");
  const Ran r = run_process("--static " + q(c3d) + " --trial " + q(c3d));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("LShoulderOffset"), std::string::npos) << r.err;
  // Given on the command line, the run succeeds.
  const Ran ok =
      run_process("--static " + q(c3d) + " --trial " + q(c3d) +
                  " --measure ShoulderOffset=40 --measure ElbowWidth=74 --measure WristWidth=55"
                  " --measure HandThickness=34");
  EXPECT_EQ(ok.status, 0) << ok.err;
}

TEST(Process, MeasureBeatsVskWhichBeatsProcessingAndShorthandSetsBothSides) {
  PIGSTREAM_REQUIRE_REFDATA(stat, "cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d");
  PIGSTREAM_REQUIRE_REFDATA(vsk, "cadop-pyCGM/Test_Files/Test.vsk");  // another subject's VSK
  const Ran r =
      run_process("--static " + q(stat) + " --trial " + q(stat) + " --vsk " + q(vsk) +
                  " --measure ShoulderOffset=45 --measure RWristWidth=41 --marker-diameter 16");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto out = lines(r.out);
  ASSERT_FALSE(out.empty());
  const std::string& cal = out.front();
  EXPECT_NE(cal.find("\"type\":\"calibration\""), std::string::npos) << cal;
  EXPECT_NE(cal.find("\"LShoulderOffset\":45,\"RShoulderOffset\":45"), std::string::npos) << cal;
  EXPECT_NE(cal.find("\"RWristWidth\":41"), std::string::npos) << cal;
  // From Test.vsk (96/92), not from 59993's PROCESSING (80/80).
  EXPECT_NE(cal.find("\"LElbowWidth\":96,\"RElbowWidth\":92"), std::string::npos) << cal;
  EXPECT_NE(cal.find("\"marker_diameter_mm\":16"), std::string::npos) << cal;
}

TEST(Process, WritesTheCalibrationLineThenOneKinematicsLinePerTrialFrame) {
  PIGSTREAM_REQUIRE_REFDATA(stat, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  PIGSTREAM_REQUIRE_REFDATA(trial, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
  const fs::path out = fs::temp_directory_path() / "pigstream-process-test-out.jsonl";
  const Ran r = run_process("--static " + q(stat) + " --trial " + q(trial) + " --out " + q(out));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(r.out.empty());  // data goes to --out, logs to stderr
  const auto l = lines(slurp(out));
  fs::remove(out);
  ASSERT_EQ(l.size(), 1u + 323u);
  EXPECT_NE(l[0].find("\"type\":\"calibration\""), std::string::npos);
  EXPECT_NE(l[0].find("\"progression\":\"-X\""), std::string::npos) << l[0];  // whole trial
  EXPECT_NE(l[0].find("\"head_offset_applied\":false"), std::string::npos) << l[0];
  EXPECT_NE(l[1].find("\"frame\":695"), std::string::npos) << l[1].substr(0, 120);
  // time = frame / rate (interfaces: frame 695 at 120 Hz is 5.7917 s), not the index.
  EXPECT_NE(l[1].find("\"time\":5.791666666666667,"), std::string::npos) << l[1].substr(0, 120);
  EXPECT_NE(l[0].find("\"units\":{\"length\":\"mm\",\"angle\":\"deg\",\"up_axis\":\"Z\"}"),
            std::string::npos)
      << l[0];
  EXPECT_NE(l.back().find("\"frame\":1017"), std::string::npos);
  EXPECT_EQ(l[1].find("latency_us"), std::string::npos);
  EXPECT_NE(l[1].find("\"progression\":\"-X\""), std::string::npos);
}

TEST(Process, MovingStaticLocksWithWarningsOnStderrAndLimitsRefuseUnlessForced) {
  // The walking trial as a "static": Nexus would process it, so the lock takes it and
  // says why it is a poor static; with an operator's limit it is refused, --force-lock
  // takes it anyway.
  PIGSTREAM_REQUIRE_REFDATA(trial, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
  const Ran r = run_process("--static " + q(trial) + " --trial " + q(trial));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("head_motion: head marker"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("arm_motion: arm marker"), std::string::npos) << r.err;
  EXPECT_NE(lines(r.out).front().find("\"code\":\"head_motion\""), std::string::npos);
  const Ran strict =
      run_process("--static " + q(trial) + " --trial " + q(trial) + " --max-arm-motion 25");
  EXPECT_NE(strict.status, 0);
  EXPECT_NE(strict.err.find("moved"), std::string::npos) << strict.err;
  EXPECT_NE(strict.err.find("limit 25.0 mm"), std::string::npos) << strict.err;
  EXPECT_EQ(run_process("--static " + q(trial) + " --trial " + q(trial) +
                        " --max-arm-motion 25 --force-lock")
                .status,
            0);
  const Ran few =
      run_process("--static " + q(trial) + " --trial " + q(trial) + " --min-static-frames 100000");
  EXPECT_NE(few.status, 0);
  EXPECT_NE(few.err.find("only 323 static frames"), std::string::npos) << few.err;
  EXPECT_NE(
      run_process("--static " + q(trial) + " --trial " + q(trial) + " --max-head-motion -1").status,
      0);
}

pigstream::protocol::C3dFile parse_c3d_file(const fs::path& p) {
  const std::string bytes = slurp(p);
  auto f = pigstream::protocol::parse_c3d(
      std::span(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size()));
  EXPECT_TRUE(f.ok()) << p << ": " << f.status().message();
  return f.ok() ? std::move(f).value() : pigstream::protocol::C3dFile{};
}

// The C3D point `label` of frame `fr` as stored (float32 widened), nullopt when invalid.
std::optional<std::array<double, 3>> c3d_point(const pigstream::protocol::C3dFile& f,
                                               std::size_t fr, const std::string& label) {
  const auto i = f.point_index(label);
  if (!i) return std::nullopt;
  const std::size_t idx = fr * f.point_count() + *i;
  if (!f.valid[idx]) return std::nullopt;
  return std::array<double, 3>{f.xyz[idx * 3], f.xyz[idx * 3 + 1], f.xyz[idx * 3 + 2]};
}

// `v` ([x,y,z] or null) as the C3D stores it: each coordinate rounded to float32.
void expect_stored_as_float(const nlohmann::json& v,
                            const std::optional<std::array<double, 3>>& stored,
                            const std::string& what) {
  if (v.is_null()) {
    EXPECT_FALSE(stored) << what;
    return;
  }
  ASSERT_TRUE(stored) << what;
  // The C3D holds the double rounded to float32, the line the double with fixed decimals.
  for (std::size_t c = 0; c < 3; ++c) {
    const double line = v[c].get<double>();
    const double half_float_ulp = std::ldexp(std::fabs(line), -24);
    EXPECT_NEAR((*stored)[c], line, half_float_ulp + pigstream::protocol::kKinematicsTolerance)
        << what;
  }
}

TEST(Process, OutC3dHoldsTheTrialsMarkersAndTheResultsReadBackToTheJsonlValues) {
  PIGSTREAM_REQUIRE_REFDATA(stat, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  PIGSTREAM_REQUIRE_REFDATA(trial, "cadop-pyCGM/Test_Files/Movement_trial.c3d");
  const fs::path dir = fs::temp_directory_path() / ("pigstream-c3d-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path jsonl = dir / "out.jsonl", c3d = dir / "out.c3d";
  const Ran r = run_process("--static " + q(stat) + " --trial " + q(trial) + " --out " + q(jsonl) +
                            " --out-c3d " + q(c3d) + " --nexus-bones");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto ours = parse_c3d_file(c3d);
  const auto source = parse_c3d_file(trial);
  const auto l = lines(slurp(jsonl));
  fs::remove_all(dir);
  ASSERT_EQ(l.size(), 324u);
  EXPECT_EQ(ours.rate_hz, 120.0);
  EXPECT_EQ(ours.first_frame, 695);
  ASSERT_EQ(ours.frame_count, 323u);
  EXPECT_EQ(ours.subjects, std::vector<std::string>{"Test"});
  // Nexus's own outputs are not copied as markers; ours are there, once.
  for (const char* absent : {"LHipAngles", "CentreOfMass", "PELO", "LFEO", "LShoulderPower"}) {
    EXPECT_FALSE(ours.point_index(absent)) << absent;
  }
  for (const char* present : {"LFHD", "*115", "LSJC", "HEDO", "TRXP", "RHNL", "LShoulderAngles"}) {
    EXPECT_TRUE(ours.point_index(present)) << present;
  }
  EXPECT_EQ(std::set<std::string>(ours.labels.begin(), ours.labels.end()).size(),
            ours.labels.size());
  const auto* angles = ours.parameter("POINT", "ANGLES");
  ASSERT_NE(angles, nullptr);
  EXPECT_EQ(angles->strings.size(), 14u);
  const auto* joints = ours.parameter("POINT", "MODELED_MARKERS");
  ASSERT_NE(joints, nullptr);
  EXPECT_EQ(joints->strings,
            (std::vector<std::string>{"LSJC", "RSJC", "LEJC", "REJC", "LWJC", "RWJC"}));
  std::optional<double> head;
  const auto m = pigstream::protocol::measurements_from_processing(ours, &head);
  EXPECT_EQ(m.get(pigstream::core::Measure::LShoulderOffset), 50.0);
  EXPECT_EQ(m.get(pigstream::core::Measure::RElbowWidth), 92.0);
  const auto calibration = nlohmann::json::parse(l[0]);
  ASSERT_TRUE(head);
  EXPECT_EQ(*head,
            static_cast<double>(static_cast<float>(calibration["head_offset_rad"].get<double>())));

  std::size_t nulls = 0;
  for (std::size_t fr = 0; fr < 323; ++fr) {
    const auto j = nlohmann::json::parse(l[fr + 1]);
    ASSERT_EQ(j["frame"], 695 + static_cast<int>(fr));
    for (const auto& part : {"joints", "angles", "nexus_bones"}) {
      for (const auto& [name, v] : j[part].items()) {
        expect_stored_as_float(v, c3d_point(ours, fr, name), name);
        nulls += v.is_null();
      }
    }
    for (const char* marker : {"LFHD", "C7", "RFIN", "LTOE"}) {
      EXPECT_EQ(c3d_point(ours, fr, marker), c3d_point(source, fr, marker)) << marker;
    }
  }
  EXPECT_EQ(nulls, 0u);  // this trial has every output on every frame
}

TEST(Process, OutC3dUnwritableOrBadFormatIsAnError) {
  PIGSTREAM_REQUIRE_REFDATA(stat, "cadop-pyCGM/Test_Files/Static_trial.c3d");
  Ran r = run_process("--static " + q(stat) + " --trial " + q(stat) +
                      " --out /dev/null --out-c3d /nonexistent/dir/x.c3d");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("/nonexistent/dir/x.c3d"), std::string::npos) << r.err;
  r = run_process("--static " + q(stat) + " --trial " + q(stat) + " --c3d-format vax");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--c3d-format"), std::string::npos) << r.err;
}

TEST(Process, AZeroMeasurementIsUsedAsZero) {
  // WristWidth 0 is a real measurement: the run succeeds and writes it as 0.
  PIGSTREAM_REQUIRE_REFDATA(stat, "cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d");
  const Ran r = run_process("--static " + q(stat) + " --trial " + q(stat) +
                            " --measure WristWidth=0 --measure LShoulderOffset=0");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto out = lines(r.out);
  ASSERT_GT(out.size(), 1u);
  EXPECT_NE(out.front().find("\"LShoulderOffset\":0,"), std::string::npos) << out.front();
  EXPECT_NE(out.front().find("\"LWristWidth\":0,\"RWristWidth\":0"), std::string::npos);
  EXPECT_EQ(out[1].find("\"LWJC\":null"), std::string::npos) << out[1].substr(0, 300);
  EXPECT_EQ(out[1].find("\"LSJC\":null"), std::string::npos);
}

// Runs pigstream-process with `args` (stdout and stderr to /dev/null); its exit code and
// peak resident memory (KiB, the child's ru_maxrss, which also counts this test's own
// memory at the fork: a few MiB, below the program's), or -1 when it did not run.
std::pair<int, long> run_process_rss(const std::vector<std::string>& args) {
  const std::string exe = (pigstream::testing::bin_dir() / "pigstream-process").string();
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::vector<char*> argv{const_cast<char*>(exe.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    std::freopen("/dev/null", "w", stdout);
    std::freopen("/dev/null", "w", stderr);
#if defined(__SANITIZE_ADDRESS__)
    // Under ASan freed memory waits in a quarantine (up to 256 MB) before reuse, so RSS
    // would grow with the number of frees, not with what the program holds.
    const char* asan = std::getenv("ASAN_OPTIONS");
    const std::string options = std::string(asan ? asan : "") + ":quarantine_size_mb=0";
    ::setenv("ASAN_OPTIONS", options.c_str(), 1);
#endif
    ::execv(exe.c_str(), argv.data());
    ::_exit(127);
  }
  if (pid < 0) return {-1, -1};
  int status = 0;
  rusage ru{};
  if (::wait4(pid, &status, 0, &ru) != pid) return {-1, -1};
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, ru.ru_maxrss};
}

TEST(Process, PeakMemoryDoesNotGrowWithTheTrialsLength) {
  // The trial is read a chunk at a time: 100,000 frames (~38 MB of C3D; 124 MB when the
  // whole trial was held as points and marker frames) take about the memory of 10,000,
  // walking or standing (a standing trial's progression is its middle frames' facing).
  const fs::path dir = fs::temp_directory_path() / ("pigstream-rss-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const pigstream::clients::SyntheticSubject subject;
  const fs::path stat = dir / "static.c3d", short_trial = dir / "t10k.c3d",
                 long_trial = dir / "t100k.c3d", long_standing = dir / "s100k.c3d";
  using pigstream::clients::SyntheticTake;
  ASSERT_TRUE(pigstream::clients::write_synthetic_c3d(stat.string(), subject, SyntheticTake::Static,
                                                      subject.static_frame_count())
                  .ok());
  ASSERT_TRUE(pigstream::clients::write_synthetic_c3d(short_trial.string(), subject,
                                                      SyntheticTake::Trial, 10000)
                  .ok());
  ASSERT_TRUE(pigstream::clients::write_synthetic_c3d(long_trial.string(), subject,
                                                      SyntheticTake::Trial, 100000)
                  .ok());
  ASSERT_TRUE(pigstream::clients::write_synthetic_c3d(long_standing.string(), subject,
                                                      SyntheticTake::Static, 100000)
                  .ok());
  const auto args = [&](const fs::path& trial) {
    return std::vector<std::string>{"--static",     stat.string(), "--trial",
                                    trial.string(), "--out",       (dir / "out.jsonl").string()};
  };
  const auto [code10, rss10] = run_process_rss(args(short_trial));
  // Every frame was written (the calibration line first).
  const auto lines_out = [&] {
    std::size_t n = 0;
    std::ifstream in(dir / "out.jsonl");
    for (std::string l; std::getline(in, l);) ++n;
    return n;
  };
  const auto [code100, rss100] = run_process_rss(args(long_trial));
  const std::size_t walking_lines = lines_out();
  const auto [code_standing, rss_standing] = run_process_rss(args(long_standing));
  const std::size_t standing_lines = lines_out();
  fs::remove_all(dir);
  ASSERT_EQ(code10, 0);
  ASSERT_EQ(code100, 0);
  ASSERT_EQ(code_standing, 0);
  EXPECT_EQ(walking_lines, 1u + 100000u);
  EXPECT_EQ(standing_lines, 1u + 100000u);
  ASSERT_GT(rss10, 0);
  EXPECT_LT(rss100, 2 * rss10) << "peak RSS " << rss10 << " KiB at 10,000 frames, " << rss100
                               << " KiB at 100,000";
  EXPECT_LT(rss_standing, 2 * rss10) << "peak RSS " << rss10 << " KiB at 10,000 frames, "
                                     << rss_standing << " KiB at 100,000 standing";
}

}  // namespace
