// docker/compose.yaml kept honest without Docker (CI has no engine): the commands its
// services run are read from the file (the pigstream image's ENTRYPOINT from
// docker/Dockerfile, each service's `command:`) and run natively, the site's against a real
// nats-server started with the NATS service's own command, so a renamed or removed flag,
// or a site that does not form, fails here. Only what makes sense outside a container is
// changed: the addresses (loopback, free ports), the state and store directories, and the
// NATS host name `nats` (the test's server).
#include "harness.hpp"
#include "nats_fixture.hpp"
#include "programs.hpp"
#include "refdata.hpp"

#include "pigstream/clients/synthetic.hpp"
#include "pigstream/protocol/messages.hpp"

#include <gtest/gtest.h>
#include <nats/nats.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace {

using pigstream::testing::eventually;
using pigstream::testing::http_get;
using pigstream::testing::NatsServer;
using pigstream::testing::ServerProcess;
using json = nlohmann::json;
namespace fs = std::filesystem;

std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A flow sequence of double-quoted strings (["a", "b"], possibly over several lines), as
// compose.yaml and the Dockerfile write commands, starting at `from` in `text`.
std::vector<std::string> flow_sequence(const std::string& text, std::size_t from,
                                       const std::string& what) {
  const auto open = text.find('[', from), close = text.find(']', from);
  EXPECT_TRUE(open != std::string::npos && close != std::string::npos && open < close)
      << what << ": expected a [\"...\", ...] sequence";
  if (open == std::string::npos || close == std::string::npos || open > close) return {};
  const auto j = json::parse(text.substr(open, close - open + 1), nullptr, false);
  EXPECT_TRUE(j.is_array()) << what << ": not a sequence of quoted strings (keep that style)";
  std::vector<std::string> out;
  if (j.is_array())
    for (const auto& v : j) out.push_back(v.get<std::string>());
  return out;
}

// compose.yaml's services: name -> its `command:` (empty when it has none). Services are
// the keys indented by two spaces under `services:`; their fields by four.
std::map<std::string, std::vector<std::string>> compose_commands(const std::string& yaml) {
  std::map<std::string, std::vector<std::string>> out;
  std::istringstream lines(yaml);
  std::string line, service;
  bool in_services = false;
  std::size_t offset = 0;
  while (std::getline(lines, line)) {
    const std::size_t at = offset;
    offset += line.size() + 1;
    if (line.empty() || line[0] == '#') continue;
    if (line[0] != ' ') {
      in_services = line.rfind("services:", 0) == 0;
      continue;
    }
    if (!in_services) continue;
    if (line.size() > 2 && line[2] != ' ' && line.back() == ':') {
      service = line.substr(2, line.size() - 3);
      out[service];
    } else if (!service.empty() && line.rfind("    command:", 0) == 0) {
      out[service] = flow_sequence(yaml, at, "compose.yaml service " + service + " command");
    }
  }
  return out;
}

// Replaces the value after `flag` in `args`; false when `flag` is absent.
bool replace_value(std::vector<std::string>& args, const std::string& flag,
                   const std::string& value) {
  for (std::size_t i = 0; i + 1 < args.size(); ++i) {
    if (args[i] == flag) {
      args[i + 1] = value;
      return true;
    }
  }
  return false;
}

struct Compose {
  std::map<std::string, std::vector<std::string>> commands;
  std::vector<std::string> entrypoint;  // the pigstream image's, without the program
};

Compose read_compose() {
  const fs::path src = pigstream::testing::source_dir();
  Compose c;
  c.commands = compose_commands(read_file(src / "docker" / "compose.yaml"));
  const std::string dockerfile = read_file(src / "docker" / "Dockerfile");
  const auto at = dockerfile.rfind("\nENTRYPOINT");
  EXPECT_NE(at, std::string::npos) << "docker/Dockerfile has no ENTRYPOINT";
  if (at != std::string::npos) c.entrypoint = flow_sequence(dockerfile, at, "ENTRYPOINT");
  EXPECT_FALSE(c.entrypoint.empty());
  if (!c.entrypoint.empty()) {
    EXPECT_EQ(c.entrypoint.front(), "pigstream-server");
    c.entrypoint.erase(c.entrypoint.begin());
  }
  return c;
}

// A pigstream service of compose.yaml, run natively: the image's entrypoint and the
// service's command, with loopback, a state directory of its own and `nats_url` for the
// compose network's nats://nats:4222.
std::unique_ptr<ServerProcess> run_service(const Compose& c, const std::string& service,
                                           const std::string& nats_url, const fs::path& dir) {
  std::vector<std::string> args = c.entrypoint;
  const auto& command = c.commands.at(service);
  args.insert(args.end(), command.begin(), command.end());
  EXPECT_TRUE(replace_value(args, "--bind", "127.0.0.1"));
  EXPECT_TRUE(replace_value(args, "--state-dir", (dir / service / "state").string()));
  for (auto& a : args) {
    if (a.rfind("nats://nats:", 0) == 0) a = nats_url;
  }
  fs::create_directories(dir / service / "state");
  std::string error;
  auto s = ServerProcess::start(args, &error, dir / service);
  EXPECT_TRUE(s) << service << ": " << error;
  return s;
}

TEST(ComposeFile, TheDefaultServiceRunsWithTheImagesEntrypoint) {
  const Compose c = read_compose();
  ASSERT_TRUE(c.commands.count("pigstream")) << "compose.yaml has no service `pigstream`";
  EXPECT_TRUE(c.commands.at("pigstream").empty());
  const fs::path dir = pigstream::testing::fresh_dir("compose-default");
  {
    auto s = run_service(c, "pigstream", "", dir);
    ASSERT_TRUE(s);
    EXPECT_EQ(http_get(s->ports().http, "/health").status, 200);
  }
  fs::remove_all(dir);
}

TEST(ComposeFile, TheSiteProfileFormsASiteOfTwoServersOnNatsWithJetStream) {
  const Compose c = read_compose();
  for (const char* name : {"nats", "pigstream-a", "pigstream-b"})
    ASSERT_TRUE(c.commands.count(name)) << "compose.yaml has no service " << name;
  // The NATS service's flags, with this test's store and monitoring port.
  std::vector<std::string> nats_flags = c.commands.at("nats");
  NatsServer nats;
  EXPECT_TRUE(replace_value(nats_flags, "-sd", nats.store_dir()));
  EXPECT_TRUE(replace_value(nats_flags, "-m", std::to_string(pigstream::testing::free_port())));
  ASSERT_TRUE(nats.start(nats_flags)) << "nats-server with compose.yaml's flags";

  const fs::path dir = pigstream::testing::fresh_dir("compose-site");
  {
    auto a = run_service(c, "pigstream-a", nats.url(), dir);
    auto b = run_service(c, "pigstream-b", nats.url(), dir);
    ASSERT_TRUE(a && b);
    for (auto* s : {a.get(), b.get()}) {
      EXPECT_TRUE(eventually([&] { return s->log().find("JetStream ready") != std::string::npos; }))
          << s->log();
    }
    // A bridge's frame on NATS: one of the two claims the subject, both list its holder
    // under the --nats-id compose.yaml gives it.
    natsConnection* nc = nullptr;
    ASSERT_EQ(natsConnection_ConnectTo(&nc, nats.url().c_str()), NATS_OK);
    const pigstream::clients::SyntheticSubject syn{pigstream::clients::SyntheticOptions{}};
    std::string frame;
    pigstream::protocol::encode_markers("C1", syn.markers(syn.static_pose(0)), frame);
    std::string holder_a, holder_b;
    const bool agreed = eventually([&] {
      natsConnection_PublishString(nc, "pigstream.C1.markers", frame.c_str());
      natsConnection_Flush(nc);
      auto served = [](const ServerProcess& s) {
        const auto j = json::parse(http_get(s.ports().http, "/api/subjects").body, nullptr, false);
        if (j.is_object() && j["subjects"].is_array())
          for (const auto& e : j["subjects"])
            if (e["name"] == "C1" && e.contains("server")) return e["server"].get<std::string>();
        return std::string();
      };
      holder_a = served(*a);
      holder_b = served(*b);
      return !holder_a.empty() && holder_a == holder_b;
    });
    natsConnection_Destroy(nc);
    EXPECT_TRUE(agreed) << holder_a << " / " << holder_b;
    EXPECT_TRUE(holder_a == "pigstream-a" || holder_a == "pigstream-b") << holder_a;
    // --nats-record: the recording stream exists.
    EXPECT_NE(a->log().find("recording"), std::string::npos) << a->log();
  }
  fs::remove_all(dir);
}

}  // namespace
