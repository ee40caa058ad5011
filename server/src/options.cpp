#include "pigstream/server/server.hpp"

#include "auth.hpp"

#include "pigstream/core/version.hpp"
#include "pigstream/protocol/messages.hpp"

#include <boost/program_options.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <vector>

namespace pigstream::server {

namespace {

namespace po = boost::program_options;

struct FlagInfo {
  const char* name;
  const char* help;
};

// Every flag but --config and --help; the JSON config uses the same names with '_'.
constexpr FlagInfo kFlags[] = {
    {"bind", "address to listen on (default 127.0.0.1)"},
    {"ingest-udp", "UDP port for marker frames, one per datagram (default 9870; 0 = free port)"},
    {"ingest-tcp", "TCP port for newline-delimited marker frames (default 9871)"},
    {"subscribe-tcp", "TCP port for subscribers, newline-delimited JSON (default 9872)"},
    {"http",
     "HTTP port: web display at /, WebSocket /ws, control /api, /health, /metrics (default 9873)"},
    {"state-dir", "directory where locked calibrations are kept across restarts"},
    {"max-subjects", "subjects that may exist at once (default 64)"},
    {"ports-file", "write the ports in use here as JSON once every listener is open"},
    {"up-axis", "up axis of incoming marker streams: Z (default) or Y"},
    {"units", "units of incoming marker streams: mm (default) or m"},
    {"queue-length", "messages queued per subscriber before the oldest are dropped (default 1024)"},
    {"stall-timeout-ms",
     "disconnect a subscriber whose writes make no progress this long (default 5000)"},
    {"subscriber-sndbuf", "SO_SNDBUF of subscriber sockets in bytes (default 0: the OS default)"},
    {"threads", "threads for ingest, subject pipelines and HTTP (default 1)"},
    {"subscriber-threads", "threads writing to subscribers (default 1)"},
    {"frame-nice",
     "nice value the frame threads ask for, -20 to 0 (default -5; 0: as started; "
     "without CAP_SYS_NICE or RLIMIT_NICE logged and left as started)"},
    {"log-level", "trace, debug, info (default), warn, error, critical, off"},
    {"lock-min-frames", "default lock limit: refuse statics with fewer frames (default off)"},
    {"lock-max-head-motion", "default lock limit: head markers' RMS motion, mm (default off)"},
    {"lock-max-thorax-motion", "default lock limit: thorax markers' RMS motion, mm (default off)"},
    {"lock-max-arm-motion", "default lock limit: arm markers' RMS motion, mm (default off)"},
    {"nats", "NATS URL (nats://HOST:PORT): publish, ingest, leases (docs/scaling.md; default off)"},
    {"nats-id", "this server's name in the site's leases (default HOST:HTTP-PORT)"},
    {"nats-queue-length", "messages waiting to be published before new ones drop (default 8192)"},
    {"nats-lease-ttl-ms",
     "subject lease time-to-live; a dead server's subjects move after it "
     "(default 3000)"},
    {"nats-record",
     "keep markers and kinematics in the JetStream stream PIGSTREAM: on or off "
     "(default off)"},
    {"nats-record-max-age-s", "recording retention: seconds kept (default 0: no limit)"},
    {"nats-record-max-bytes", "recording retention: bytes kept (default 0: no limit)"},
    // Security and limits (docs/security.md).
    {"token", "bearer token required by /api, /metrics, /ws and TCP subscribers (default none)"},
    {"token-file", "read the token from this file (first line; keeps it out of ps)"},
    {"allow-no-token", "true: run without a token although bound to a non-loopback address"},
    {"allowed-origins", "comma-separated Origins allowed besides the same origin (default none)"},
    {"allowed-hosts",
     "comma-separated Host names accepted (default: loopback names when bound "
     "to loopback, any otherwise)"},
    {"max-connections", "open connections per TCP listener (default 0: from RLIMIT_NOFILE)"},
    {"max-subscribers", "TCP and WebSocket subscribers at once (default 256)"},
    {"max-message-bytes", "largest datagram, line or WebSocket message (default 65536)"},
    {"max-header-bytes", "largest HTTP request header (default 8192)"},
    {"max-body-bytes", "largest HTTP request body (default 1048576)"},
    {"subjects", "comma-separated subject names allowed (default: any valid name)"},
    {"subject-expiry-s",
     "remove a subject never configured nor calibrated after this many idle seconds "
     "(default 300; 0: never)"},
    {"max-frame-jump",
     "a frame number this far above or below the last one starts a new sequence (default 250)"},
    {"metrics-max-subjects",
     "subjects with their own /metrics series; the others are only summed (default 1000)"},
};

core::Status parse_mm(const std::string& flag, const std::string& text,
                      std::optional<double>& out) {
  double v = 0;
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || text.empty() || !std::isfinite(v) || v < 0) {
    return core::Status::Error("--" + flag + ": expected a number of mm >= 0, got '" + text + "'");
  }
  out = v;
  return core::Status::Ok();
}

template <class T>
core::Status parse_uint(const std::string& flag, const std::string& text, T lo, T hi, T& out) {
  std::uint64_t v = 0;
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || text.empty() || v < static_cast<std::uint64_t>(lo) ||
      v > static_cast<std::uint64_t>(hi)) {
    return core::Status::Error("--" + flag + ": expected an integer from " + std::to_string(lo) +
                               " to " + std::to_string(hi) + ", got '" + text + "'");
  }
  out = static_cast<T>(v);
  return core::Status::Ok();
}

core::Status parse_int(const std::string& flag, const std::string& text, int lo, int hi, int& out) {
  int v = 0;
  const char* end = text.data() + text.size();
  auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec != std::errc() || ptr != end || text.empty() || v < lo || v > hi) {
    return core::Status::Error("--" + flag + ": expected an integer from " + std::to_string(lo) +
                               " to " + std::to_string(hi) + ", got '" + text + "'");
  }
  out = v;
  return core::Status::Ok();
}

core::Status set_option(Options& o, const std::string& flag, const std::string& v) {
  if (flag == "bind") {
    if (v.empty()) return core::Status::Error("--bind: empty address");
    o.bind = v;
  } else if (flag == "ingest-udp") {
    return parse_uint<std::uint16_t>(flag, v, 0, 65535, o.ingest_udp);
  } else if (flag == "ingest-tcp") {
    return parse_uint<std::uint16_t>(flag, v, 0, 65535, o.ingest_tcp);
  } else if (flag == "subscribe-tcp") {
    return parse_uint<std::uint16_t>(flag, v, 0, 65535, o.subscribe_tcp);
  } else if (flag == "http") {
    return parse_uint<std::uint16_t>(flag, v, 0, 65535, o.http);
  } else if (flag == "state-dir") {
    o.state_dir = v;
  } else if (flag == "max-subjects") {
    return parse_uint<std::size_t>(flag, v, 1, 100000, o.max_subjects);
  } else if (flag == "ports-file") {
    o.ports_file = v;
  } else if (flag == "up-axis") {
    if (v == "Z" || v == "z") {
      o.input.up = core::UpAxis::Z;
    } else if (v == "Y" || v == "y") {
      o.input.up = core::UpAxis::Y;
    } else {
      return core::Status::Error("--up-axis: expected Z or Y, got '" + v + "'");
    }
  } else if (flag == "units") {
    if (v == "mm") {
      o.input.units = core::Units::Millimetres;
    } else if (v == "m") {
      o.input.units = core::Units::Metres;
    } else {
      return core::Status::Error("--units: expected mm or m, got '" + v + "'");
    }
  } else if (flag == "queue-length") {
    return parse_uint<std::size_t>(flag, v, 1, 1000000, o.queue_length);
  } else if (flag == "stall-timeout-ms") {
    return parse_uint<std::uint32_t>(flag, v, 10, 86400000, o.stall_timeout_ms);
  } else if (flag == "subscriber-sndbuf") {
    return parse_uint<int>(flag, v, 0, 1 << 30, o.subscriber_sndbuf);
  } else if (flag == "threads") {
    return parse_uint<int>(flag, v, 1, 64, o.threads);
  } else if (flag == "subscriber-threads") {
    return parse_uint<int>(flag, v, 1, 64, o.subscriber_threads);
  } else if (flag == "frame-nice") {
    return parse_int(flag, v, -20, 0, o.frame_nice);
  } else if (flag == "log-level") {
    static const char* const kLevels[] = {"trace", "debug",    "info", "warn",
                                          "error", "critical", "off"};
    bool known = false;
    for (const char* l : kLevels) known = known || v == l;
    if (!known) return core::Status::Error("--log-level: unknown level '" + v + "'");
    o.log_level = v;
  } else if (flag == "lock-min-frames") {
    std::int64_t n = 0;
    auto st = parse_uint<std::int64_t>(flag, v, 1, std::int64_t{1} << 40, n);
    if (st.ok()) o.calibration_limits.min_frames = n;
    return st;
  } else if (flag == "lock-max-head-motion") {
    return parse_mm(flag, v, o.calibration_limits.max_head_motion_mm);
  } else if (flag == "lock-max-thorax-motion") {
    return parse_mm(flag, v, o.calibration_limits.max_thorax_motion_mm);
  } else if (flag == "lock-max-arm-motion") {
    return parse_mm(flag, v, o.calibration_limits.max_arm_motion_mm);
  } else if (flag == "nats") {
#ifndef PIGSTREAM_HAVE_NATS
    return core::Status::Error(
        "--nats: this build has no NATS support (PIGSTREAM_NATS, "
        "libnats-dev)");
#endif
    if (v.rfind("nats://", 0) != 0 && v.rfind("tls://", 0) != 0) {
      return core::Status::Error("--nats: expected nats://HOST:PORT, got '" + v + "'");
    }
    o.nats.url = v;
  } else if (flag == "nats-id") {
    if (v.empty() || v.size() > 128) return core::Status::Error("--nats-id: 1 to 128 characters");
    o.nats.id = v;
  } else if (flag == "nats-queue-length") {
    return parse_uint<std::size_t>(flag, v, 1, 10000000, o.nats.queue_length);
  } else if (flag == "nats-lease-ttl-ms") {
    return parse_uint<std::uint32_t>(flag, v, 300, 3600000, o.nats.lease_ttl_ms);
  } else if (flag == "nats-record") {
    if (v != "on" && v != "off") return core::Status::Error("--nats-record: expected on or off");
    o.nats.record = v == "on";
  } else if (flag == "nats-record-max-age-s") {
    return parse_uint<std::uint64_t>(flag, v, 0, std::uint64_t{1} << 40, o.nats.record_max_age_s);
  } else if (flag == "nats-record-max-bytes") {
    return parse_uint<std::uint64_t>(flag, v, 0, std::uint64_t{1} << 50, o.nats.record_max_bytes);
  } else if (flag == "token" || flag == "token-file") {
    std::string token = v;
    if (flag == "token-file") {
      std::ifstream in(v);
      if (!in || !std::getline(in, token)) {
        return core::Status::Error("--token-file: cannot read a token from '" + v + "'");
      }
      while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
    }
    // URL-safe, so that it passes unchanged in a page's ?token= (never echoed: a secret).
    const bool url_safe = std::all_of(token.begin(), token.end(), [](unsigned char c) {
      return std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~';
    });
    if (token.size() < 8 || !url_safe) {
      return core::Status::Error("--" + flag + ": a token needs 8 or more of A-Z a-z 0-9 - . _ ~");
    }
    o.token = std::move(token);
  } else if (flag == "allow-no-token") {
    if (v != "true" && v != "false")
      return core::Status::Error("--allow-no-token: expected true or false, got '" + v + "'");
    o.allow_no_token = v == "true";
  } else if (flag == "allowed-origins") {
    o.allowed_origins = split_list(v);
  } else if (flag == "allowed-hosts") {
    o.allowed_hosts = split_list(v);
  } else if (flag == "max-connections") {
    return parse_uint<std::size_t>(flag, v, 0, 1000000, o.max_connections);
  } else if (flag == "max-subscribers") {
    return parse_uint<std::size_t>(flag, v, 1, 1000000, o.max_subscribers);
  } else if (flag == "max-message-bytes") {
    return parse_uint<std::size_t>(flag, v, 256, protocol::kMaxMessageBytes, o.max_message_bytes);
  } else if (flag == "max-header-bytes") {
    return parse_uint<std::size_t>(flag, v, 512, 1 << 20, o.max_header_bytes);
  } else if (flag == "max-body-bytes") {
    return parse_uint<std::size_t>(flag, v, 1024, 64 << 20, o.max_body_bytes);
  } else if (flag == "subjects") {
    o.subjects = split_list(v);
  } else if (flag == "subject-expiry-s") {
    return parse_uint<std::uint32_t>(flag, v, 0, 86400 * 365, o.subject_expiry_s);
  } else if (flag == "max-frame-jump") {
    return parse_uint<std::int64_t>(flag, v, 1, std::int64_t{1} << 40, o.max_frame_jump);
  } else if (flag == "metrics-max-subjects") {
    return parse_uint<std::size_t>(flag, v, 0, 1000000, o.metrics_max_subjects);
  } else {
    return core::Status::Error("unknown option '" + flag + "'");
  }
  return core::Status::Ok();
}

core::Status apply_config(Options& o, const std::string& path) {
  errno = 0;
  std::ifstream in(path);
  if (!in) {
    return core::Status::Error("--config: cannot open '" + path +
                               "': " + std::strerror(errno ? errno : EIO));
  }
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_config_text(o, ss.str(), path);
}

}  // namespace

core::Status parse_config_text(Options& o, std::string_view json_text, const std::string& path) {
  const auto j = nlohmann::json::parse(json_text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) {
    return core::Status::Error("--config: " + path + " is not a JSON object");
  }
  for (const auto& [key, value] : j.items()) {
    std::string flag = key;
    for (char& c : flag) {
      if (c == '_') c = '-';
    }
    bool known = false;
    for (const auto& f : kFlags) known = known || flag == f.name;
    if (!known) return core::Status::Error("--config: unknown key '" + key + "' in " + path);
    std::string text;
    if (value.is_string()) {
      text = value.get<std::string>();
    } else if (value.is_number()) {
      text = value.dump();
    } else {
      return core::Status::Error("--config: key '" + key + "' in " + path +
                                 " must be a string or a number");
    }
    if (auto st = set_option(o, flag, text); !st.ok()) {
      return core::Status::Error("--config " + path + ": " + st.message());
    }
  }
  return core::Status::Ok();
}

core::Result<Options> parse_options(int argc, const char* const* argv, std::string* help) {
  po::options_description desc(
      "pigstream-server: live Plug-in Gait upper-body kinematics\n"
      "Usage: pigstream-server [options]\nOptions");
  desc.add_options()("help,h", "show this help")("version", "print the version and exit")(
      "config", po::value<std::string>(), "JSON file with the same options (keys with '_')");
  for (const auto& f : kFlags) desc.add_options()(f.name, po::value<std::string>(), f.help);
  po::variables_map vm;
  try {
    // No positional arguments: a stray word is an error, not ignored. A flag is its whole
    // name: Boost's default style would take an unambiguous prefix as the flag it starts.
    po::store(
        po::command_line_parser(argc, argv)
            .options(desc)
            .positional(po::positional_options_description{})
            .style(po::command_line_style::default_style & ~po::command_line_style::allow_guessing)
            .run(),
        vm);
    po::notify(vm);
  } catch (const po::error& e) {
    return core::Status::Error(std::string(e.what()) + " (see --help)");
  }
  if (vm.count("help")) {
    if (help) {
      std::ostringstream os;
      os << desc;
      *help = os.str();
    }
    return core::Status::Error("");
  }
  if (vm.count("version")) {
    if (help) *help = "pigstream-server " + std::string(core::kVersion) + "\n";
    return core::Status::Error("");
  }
  Options o;
  if (vm.count("config")) {
    if (auto st = apply_config(o, vm["config"].as<std::string>()); !st.ok()) return st;
  }
  for (const auto& f : kFlags) {
    if (vm.count(f.name)) {
      if (auto st = set_option(o, f.name, vm[f.name].as<std::string>()); !st.ok()) return st;
    }
  }
  return o;
}

}  // namespace pigstream::server
