// The command line of every program (the contract's "Clients" section): --version, --help,
// range-checked numeric flags, exit codes (2 for bad arguments and bad input, 1 where a
// file cannot be read or written) and one "PROGRAM: error: ..." line naming the OS's reason.
#include "programs.hpp"
#include "refdata.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

namespace fs = std::filesystem;
using namespace pigstream::testing;
using namespace std::chrono_literals;

namespace {

const char* const kPrograms[] = {"pigstream-server", "pigstream-replay", "pigstream-record",
                                 "pigstream-process", "pigstream-bench"};

struct Ran {
  int code = -1;
  std::string out, err;
};

Ran run(const std::string& program, const std::vector<std::string>& args, const std::string& tag) {
  const fs::path dir = fresh_dir("cli_" + tag);
  Program p(bin_dir() / program, args, dir, "run");
  Ran r;
  r.code = p.wait(30s).value_or(-1);
  r.out = p.out();
  r.err = p.err();
  return r;
}

std::string tag_of(const std::string& s) {
  std::string t;
  for (char c : s) t.push_back(std::isalnum(static_cast<unsigned char>(c)) ? c : '_');
  return t;
}

// pigstream-bench is built only with Google Benchmark (tests/CMakeLists.txt says so).
#define SKIP_IF_NOT_BUILT(program)        \
  if (!fs::exists(bin_dir() / (program))) \
  GTEST_SKIP() << (program) << " is not built here (pigstream-bench needs Google Benchmark)"

class EveryProgram : public ::testing::TestWithParam<const char*> {};

TEST_P(EveryProgram, VersionPrintsNameAndVersionAndExitsZero) {
  SKIP_IF_NOT_BUILT(GetParam());
  const Ran r = run(GetParam(), {"--version"}, tag_of(GetParam()) + "_version");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out, std::string(GetParam()) + " 0.1.0\n");
}

TEST_P(EveryProgram, HelpExitsZeroOnStdout) {
  SKIP_IF_NOT_BUILT(GetParam());
  const Ran r = run(GetParam(), {"--help"}, tag_of(GetParam()) + "_help");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_NE(r.out.find("--version"), std::string::npos) << r.out;
}

TEST_P(EveryProgram, UnknownFlagExitsTwoWithOneErrorLine) {
  SKIP_IF_NOT_BUILT(GetParam());
  const Ran r = run(GetParam(), {"--frobnicate"}, tag_of(GetParam()) + "_unknown");
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(r.err.rfind(std::string(GetParam()) + ": error: ", 0), 0u) << r.err;
}

TEST_P(EveryProgram, PrefixOfAFlagNameIsAnUnknownFlag) {
  SKIP_IF_NOT_BUILT(GetParam());
  const Ran r = run(GetParam(), {"--versio"}, tag_of(GetParam()) + "_prefix");
  EXPECT_EQ(r.code, 2) << r.out << r.err;
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(r.err.rfind(std::string(GetParam()) + ": error: ", 0), 0u) << r.err;
}

INSTANTIATE_TEST_SUITE_P(Programs, EveryProgram, ::testing::ValuesIn(kPrograms),
                         [](const auto& p) { return tag_of(p.param); });

TEST(BenchHelp, ListsItsOwnFlagsBeforeGoogleBenchmarks) {
  SKIP_IF_NOT_BUILT("pigstream-bench");
  const Ran r = run("pigstream-bench", {"--help"}, "bench_help");
  ASSERT_EQ(r.code, 0) << r.err;
  const auto json = r.out.find("--json"), filter = r.out.find("--benchmark_filter");
  ASSERT_NE(json, std::string::npos) << r.out;
  ASSERT_NE(filter, std::string::npos) << r.out;
  EXPECT_LT(json, filter);
}

// A bad command line: the exit code and a word the one error line must contain.
struct BadCase {
  std::string program;
  std::vector<std::string> args;
  int code;
  std::string says;
};

std::string case_name(const BadCase& c) {
  std::string n = c.program.substr(c.program.find('-') + 1);
  for (const auto& a : c.args) n += "_" + a;
  return tag_of(n);
}

class BadCommandLine : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadCommandLine, ExitsWithItsCodeAndOneErrorLineSayingWhy) {
  const BadCase& c = GetParam();
  const Ran r = run(c.program, c.args, case_name(c));
  EXPECT_EQ(r.code, c.code) << join_args(c.args) << "\n" << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_EQ(r.err.rfind(c.program + ": error: ", 0), 0u) << r.err;
  EXPECT_NE(r.err.find(c.says), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
}

const std::string kNoFile = "No such file or directory";

const BadCase kBadCases[] = {
    // Numbers out of range, negative counts, not numbers, not finite.
    {"pigstream-record", {"--frames", "-3"}, 2, "--frames"},
    {"pigstream-record", {"--frames", "0"}, 2, "--frames"},
    {"pigstream-record", {"--frames", "2.5"}, 2, "--frames"},
    {"pigstream-record", {"--seconds", "nan"}, 2, "--seconds"},
    {"pigstream-record", {"--seconds", "-1"}, 2, "--seconds"},
    {"pigstream-record", {"--max-rate", "0"}, 2, "--max-rate"},
    {"pigstream-record", {"--port", "70000"}, 2, "--port"},
    {"pigstream-record", {"--connect-timeout", "-1"}, 2, "--connect-timeout"},
    {"pigstream-record", {"--summary-every", "1e999"}, 2, "--summary-every"},
    {"pigstream-replay", {"--synthetic", "--speed", "-1"}, 2, "--speed"},
    {"pigstream-replay", {"--synthetic", "--speed", "inf"}, 2, "--speed"},
    {"pigstream-replay", {"--synthetic", "--loop", "--loops", "-3"}, 2, "--loops"},
    {"pigstream-replay", {"--synthetic", "--port", "0"}, 2, "--port"},
    {"pigstream-replay", {"--synthetic", "--http-port", "-80"}, 2, "--http-port"},
    {"pigstream-replay", {"--synthetic", "--rate", "nan"}, 2, "--rate"},
    {"pigstream-replay", {"--synthetic", "--from", "1.5"}, 2, "--from"},
    {"pigstream-replay", {"--synthetic", "--marker-diameter", "0"}, 2, "--marker-diameter"},
    {"pigstream-replay", {"--synthetic", "--connect-timeout", "x"}, 2, "--connect-timeout"},
    {"pigstream-replay", {"--synthetic", "--head-offset", "7"}, 2, "--head-offset"},
    {"pigstream-process",
     {"--static", "a", "--trial", "b", "--marker-diameter", "-2"},
     2,
     "--marker-diameter"},
    {"pigstream-process",
     {"--static", "a", "--trial", "b", "--head-offset", "1e300"},
     2,
     "--head-offset"},
    {"pigstream-record", {"--out-c3d", "x.c3d", "--c3d-rate", "0"}, 2, "--c3d-rate"},
    {"pigstream-process",
     {"--static", "a", "--trial", "b", "--c3d-format", "vax"},
     2,
     "--c3d-format"},
    {"pigstream-server", {"--threads", "-3"}, 2, "--threads"},
    {"pigstream-server", {"--http", "70000"}, 2, "--http"},
    {"pigstream-server", {"--max-subjects", "0"}, 2, "--max-subjects"},
    // A stray positional argument.
    {"pigstream-server", {"9870"}, 2, "positional"},
    // Files that cannot be opened, with the OS's reason.
    {"pigstream-replay", {"/nonexistent/trial.c3d"}, 2, "'/nonexistent/trial.c3d': " + kNoFile},
    {"pigstream-replay", {"--synthetic", "--vsk", "/nonexistent/s.vsk"}, 2, kNoFile},
    {"pigstream-replay", {"--synthetic", "--ports-file", "/nonexistent/p.json"}, 2, kNoFile},
    {"pigstream-record", {"--out", "/nonexistent/dir/rec.jsonl"}, 2, kNoFile},
    {"pigstream-process",
     {"--static", "/nonexistent/s.c3d", "--trial", "/nonexistent/t.c3d"},
     1,
     "'/nonexistent/s.c3d': " + kNoFile},
    {"pigstream-server", {"--config", "/nonexistent/config.json"}, 2, kNoFile},
};

INSTANTIATE_TEST_SUITE_P(Programs, BadCommandLine, ::testing::ValuesIn(kBadCases),
                         [](const auto& p) { return case_name(p.param); });

}  // namespace
