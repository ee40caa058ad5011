// Units of server/src that need no sockets: the line splitter of the TCP ports and the
// option parsing (flags, --config JSON), the access rules (token, Origin, Host).
#include "auth.hpp"
#include "lines.hpp"

#include "pigstream/server/server.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace {

using pigstream::server::LineSplitter;

struct Fed {
  std::vector<std::string> lines;
  int oversize = 0;
};

void feed(LineSplitter& s, std::string_view bytes, Fed& f) {
  s.feed(
      bytes, [&](std::string_view l) { f.lines.emplace_back(l); }, [&] { ++f.oversize; });
}

TEST(LineSplitter, SplitsLinesAcrossChunksAndStripsCarriageReturns) {
  LineSplitter s(100);
  Fed f;
  feed(s, "ab", f);
  feed(s, "c\r\nde", f);
  feed(s, "f\n\n  \ng\n", f);
  EXPECT_EQ(f.lines, (std::vector<std::string>{"abc", "def", "g"}));
  EXPECT_EQ(f.oversize, 0);
  EXPECT_EQ(s.buffered(), 0u);
}

TEST(LineSplitter, OversizeLineIsReportedOnceAndTheNextLineStillArrives) {
  LineSplitter s(10);
  Fed f;
  feed(s, std::string(7, 'x'), f);
  feed(s, std::string(7, 'x'), f);   // 14 bytes without newline: over the limit
  feed(s, std::string(50, 'y'), f);  // still the same line: discarded silently
  feed(s, "z\nok\n", f);
  EXPECT_EQ(f.oversize, 1);
  EXPECT_EQ(f.lines, (std::vector<std::string>{"ok"}));
}

TEST(LineSplitter, LineOfExactlyTheLimitIsAcceptedOneMoreIsNot) {
  LineSplitter s(4);
  Fed f;
  feed(s, "abcd\r\nabcde\nab", f);
  feed(s, "cd\n", f);
  EXPECT_EQ(f.lines, (std::vector<std::string>{"abcd", "abcd"}));
  EXPECT_EQ(f.oversize, 1);
}

pigstream::core::Result<pigstream::server::Options> parse(std::vector<std::string> args,
                                                          std::string* help = nullptr) {
  args.insert(args.begin(), "pigstream-server");
  std::vector<const char*> argv;
  for (auto& a : args) argv.push_back(a.c_str());
  return pigstream::server::parse_options(static_cast<int>(argv.size()), argv.data(), help);
}

TEST(Options, DefaultsAreThoseOfInterfaces) {
  auto o = parse({});
  ASSERT_TRUE(o.ok()) << o.status().message();
  EXPECT_EQ(o->bind, "127.0.0.1");
  EXPECT_EQ(o->ingest_udp, 9870);
  EXPECT_EQ(o->ingest_tcp, 9871);
  EXPECT_EQ(o->subscribe_tcp, 9872);
  EXPECT_EQ(o->http, 9873);
  EXPECT_EQ(o->max_subjects, 64u);
  EXPECT_EQ(o->input.up, pigstream::core::UpAxis::Z);
  EXPECT_EQ(o->input.units, pigstream::core::Units::Millimetres);
  EXPECT_EQ(o->frame_nice, -5);
}

TEST(Options, ConfigFileUsesUnderscoreKeysAndCommandLineWins) {
  const auto path = std::filesystem::temp_directory_path() / "pigstream-options-test.json";
  {
    std::ofstream out(path);
    out << R"({"ingest_udp":0,"http":"9999","max_subjects":3,"up_axis":"Y","units":"m",)"
        << R"("queue_length":8,"state_dir":"/tmp/x"})";
  }
  auto o = parse({"--config", path.string(), "--http", "1234"});
  std::filesystem::remove(path);
  ASSERT_TRUE(o.ok()) << o.status().message();
  EXPECT_EQ(o->ingest_udp, 0);
  EXPECT_EQ(o->http, 1234);
  EXPECT_EQ(o->max_subjects, 3u);
  EXPECT_EQ(o->input.up, pigstream::core::UpAxis::Y);
  EXPECT_EQ(o->input.units, pigstream::core::Units::Metres);
  EXPECT_EQ(o->queue_length, 8u);
  EXPECT_EQ(o->state_dir, "/tmp/x");
}

TEST(Options, ConfigTextIsParsedWithoutAFileAndErrorsNameThePath) {
  pigstream::server::Options o;
  ASSERT_TRUE(
      pigstream::server::parse_config_text(o, R"({"http":0,"log_level":"warn"})", "a.json").ok());
  EXPECT_EQ(o.http, 0);
  EXPECT_EQ(o.log_level, "warn");
  EXPECT_EQ(o.ingest_udp, 9870);  // keys absent from the text keep their value
  for (const char* bad : {"", "[1]", R"({"http":")", R"({"http":[1]})", R"({"threads":0})"}) {
    const auto st = pigstream::server::parse_config_text(o, bad, "/etc/pigstream.json");
    EXPECT_FALSE(st.ok()) << bad;
    EXPECT_NE(st.message().find("/etc/pigstream.json"), std::string::npos) << st.message();
  }
}

TEST(Options, BadValuesAndUnknownKeysAreOneLineErrors) {
  EXPECT_NE(parse({"--http", "70000"}).status().message().find("--http"), std::string::npos);
  EXPECT_NE(parse({"--up-axis", "X"}).status().message().find("--up-axis"), std::string::npos);
  EXPECT_NE(parse({"--units", "cm"}).status().message().find("--units"), std::string::npos);
  EXPECT_NE(parse({"--max-subjects", "0"}).status().message().find("--max-subjects"),
            std::string::npos);
  EXPECT_FALSE(parse({"--no-such-flag"}).ok());
  // A prefix of a flag's name is not that flag (--max-subject is not --max-subjects).
  EXPECT_NE(parse({"--max-subject", "3"}).status().message().find("max-subject"),
            std::string::npos);
  EXPECT_FALSE(parse({"--ingest-ud", "0"}).ok());
  EXPECT_TRUE(parse({"--max-subjects", "3"}).ok());
  EXPECT_NE(parse({"--config", "/nonexistent/pigstream.json"})
                .status()
                .message()
                .find("cannot open '/nonexistent/pigstream.json': No such file or directory"),
            std::string::npos);
  EXPECT_FALSE(parse({"9870"}).ok());  // a stray positional argument is refused
  EXPECT_FALSE(parse({"--threads", "-3"}).ok());
  for (const auto& [text, value] : {std::pair{"-20", -20}, std::pair{"0", 0}}) {
    const auto o = parse({"--frame-nice", text});  // a negative number is a value, not a flag
    ASSERT_TRUE(o.ok()) << o.status().message();
    EXPECT_EQ(o->frame_nice, value);
  }
  for (const char* bad : {"1", "-21", "-5.5", "low"}) {
    EXPECT_NE(parse({"--frame-nice", bad}).status().message().find("--frame-nice"),
              std::string::npos)
        << bad;
  }
  const auto path = std::filesystem::temp_directory_path() / "pigstream-options-bad.json";
  {
    std::ofstream out(path);
    out << R"({"ingest-udp-typo":1})";
  }
  auto o = parse({"--config", path.string()});
  std::filesystem::remove(path);
  EXPECT_NE(o.status().message().find("unknown key"), std::string::npos) << o.status().message();
}

TEST(Options, HelpReturnsTheTextAndNoError) {
  std::string help;
  auto o = parse({"--help"}, &help);
  EXPECT_FALSE(o.ok());
  EXPECT_TRUE(o.status().message().empty());
  EXPECT_NE(help.find("--ingest-udp"), std::string::npos);
  EXPECT_NE(help.find("--stall-timeout-ms"), std::string::npos);
}

}  // namespace

namespace {

TEST(Options, SecurityAndLimitFlagsParseAndBadTokensAreRefusedWithoutEchoingThem) {
  auto o = parse({"--token", "lab-token_1.x", "--allowed-origins", "http://a:1, http://b:2",
                  "--subjects", "S01,S02", "--max-frame-jump", "100", "--subject-expiry-s", "0",
                  "--max-connections", "10", "--allow-no-token", "true"});
  ASSERT_TRUE(o.ok()) << o.status().message();
  EXPECT_EQ(o->token, "lab-token_1.x");
  EXPECT_EQ(o->allowed_origins, (std::vector<std::string>{"http://a:1", "http://b:2"}));
  EXPECT_EQ(o->subjects, (std::vector<std::string>{"S01", "S02"}));
  EXPECT_EQ(o->max_frame_jump, 100);
  EXPECT_EQ(o->subject_expiry_s, 0u);
  EXPECT_EQ(o->max_connections, 10u);
  EXPECT_TRUE(o->allow_no_token);
  const auto bad = parse({"--token", "short&x"});
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().message().find("short&x"), std::string::npos);
  EXPECT_FALSE(parse({"--max-message-bytes", "100000"}).ok());  // above the protocol's limit
}

using pigstream::server::AccessPolicy;
using pigstream::server::AccessRequest;
using pigstream::server::check_http;

TEST(Access, TokenOriginAndHostRules) {
  AccessPolicy p;
  p.token = "abcdefgh";
  p.allowed_origins = {"http://lab:1"};
  EXPECT_TRUE(pigstream::server::token_equals("abcdefgh", "abcdefgh"));
  EXPECT_FALSE(pigstream::server::token_equals("abcdefg", "abcdefgh"));
  EXPECT_FALSE(pigstream::server::token_equals("abcdefghi", "abcdefgh"));
  EXPECT_EQ(check_http(p, {"/health", "127.0.0.1:9873", "", ""}).status, 0u);
  EXPECT_EQ(check_http(p, {"/index.html", "localhost:9873", "", ""}).status, 0u);
  EXPECT_EQ(check_http(p, {"/api/subjects", "127.0.0.1", "", ""}).status, 401u);
  EXPECT_EQ(check_http(p, {"/ws?x=1&token=abcdefgh", "[::1]:80", "", ""}).status, 0u);
  EXPECT_EQ(check_http(p, {"/metrics", "", "", "Bearer abcdefgh"}).status, 0u);
  EXPECT_EQ(check_http(p, {"/health", "evil.example", "", ""}).status, 403u);
  EXPECT_EQ(check_http(p, {"/health", "127.0.0.1:1", "http://127.0.0.1:2", ""}).status, 403u);
  EXPECT_EQ(check_http(p, {"/health", "127.0.0.1:1", "http://127.0.0.1:1", ""}).status, 0u);
  EXPECT_EQ(check_http(p, {"/health", "127.0.0.1:1", "http://lab:1", ""}).status, 0u);
  p.loopback_bind = false;
  EXPECT_EQ(check_http(p, {"/health", "lab.example", "", ""}).status, 0u);
  EXPECT_EQ(pigstream::server::decode_auth_line(R"({"type":"auth","token":"t"})"), "t");
  EXPECT_FALSE(pigstream::server::decode_auth_line(R"({"type":"subscribe"})"));
}

}  // namespace
