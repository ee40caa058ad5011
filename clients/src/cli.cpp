#include "pigstream/clients/cli.hpp"

#include "pigstream/clients/version.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <iterator>
#include <limits>
#include <type_traits>

namespace pigstream::clients {
namespace {
std::atomic<bool> g_stop{false};
extern "C" void on_stop_signal(int) { g_stop.store(true); }
}  // namespace

void add_limit_options(boost::program_options::options_description& desc) {
  namespace po = boost::program_options;
  desc.add_options()("min-static-frames", po::value<std::int64_t>()->value_name("N"),
                     "refuse to lock a static with fewer frames (default: off)")(
      "max-head-motion", po::value<double>()->value_name("MM"),
      "refuse to lock when a head marker moved more (RMS about its mean; default: off)")(
      "max-thorax-motion", po::value<double>()->value_name("MM"),
      "refuse to lock when a thorax marker moved more (default: off)")(
      "max-arm-motion", po::value<double>()->value_name("MM"),
      "refuse to lock when an arm marker moved more (default: off)");
}

core::Result<core::CalibrationLimits> limits_from_options(
    const boost::program_options::variables_map& vm) {
  core::CalibrationLimits l;
  if (vm.count("min-static-frames")) {
    const auto n = vm["min-static-frames"].as<std::int64_t>();
    if (n < 1) return core::Status::Error("--min-static-frames must be 1 or more");
    l.min_frames = n;
  }
  const std::pair<const char*, std::optional<double>*> mm[] = {
      {"max-head-motion", &l.max_head_motion_mm},
      {"max-thorax-motion", &l.max_thorax_motion_mm},
      {"max-arm-motion", &l.max_arm_motion_mm}};
  for (const auto& [flag, slot] : mm) {
    if (!vm.count(flag)) continue;
    const double v = vm[flag].as<double>();
    if (!std::isfinite(v) || v < 0)
      return core::Status::Error(std::string("--") + flag + " must be a number of mm >= 0");
    *slot = v;
  }
  return l;
}

void log_calibration_warnings(std::string_view what, const core::CalibrationQuality& q) {
  for (const auto& w : q.warnings) {
    spdlog::warn("calibration on {}: {}: {}", what, core::name(w.code), w.message);
  }
}

void setup_logging(std::string_view program) {
  auto logger = spdlog::stderr_color_mt(std::string(program));
  logger->set_pattern("[%H:%M:%S.%e] [%n] [%l] %v");
  spdlog::set_default_logger(logger);
  spdlog::set_level(spdlog::level::info);
  if (const char* lvl = std::getenv("PIGSTREAM_LOG_LEVEL"); lvl && *lvl) {
    spdlog::set_level(spdlog::level::from_str(lvl));
  }
}

int fail(std::string_view program, std::string_view message, int code) {
  std::fprintf(stderr, "%.*s: error: %.*s\n", static_cast<int>(program.size()), program.data(),
               static_cast<int>(message.size()), message.data());
  return code;
}

core::Result<std::string> read_file(const std::filesystem::path& path) {
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  const auto reason = [&] { return std::string(std::strerror(errno ? errno : EIO)); };
  if (!in) return core::Status::Error("cannot open '" + path.string() + "': " + reason());
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return core::Status::Error("cannot read '" + path.string() + "': " + reason());
  // A directory opens on Linux but reads nothing and fails.
  if (bytes.empty() && std::filesystem::is_directory(path))
    return core::Status::Error("cannot open '" + path.string() + "': " + std::strerror(EISDIR));
  return bytes;
}

std::string cannot_write(const std::filesystem::path& path) {
  return "cannot write '" + path.string() + "': " + std::strerror(errno ? errno : EIO);
}

std::string shortest(double v) {
  if (v == 0) v = 0.0;
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, res.ptr);
}

template <class T>
boost::program_options::typed_value<std::string>* number_option(const char* name, T* target, T lo,
                                                                T hi, bool show_default) {
  const auto text_of = [](T v) {
    if constexpr (std::is_floating_point_v<T>) {
      return shortest(v);
    } else {
      return std::to_string(v);
    }
  };
  auto* value =
      boost::program_options::value<std::string>()->notifier([=](const std::string& text) {
        T v{};
        const char* end = text.data() + text.size();
        const auto [ptr, ec] = std::from_chars(text.data(), end, v);
        bool ok = !text.empty() && ec == std::errc() && ptr == end && v >= lo && v <= hi;
        if constexpr (std::is_floating_point_v<T>) ok = ok && std::isfinite(v);
        if (!ok) {
          throw boost::program_options::error(
              std::string("--") + name + ": expected " +
              (std::is_floating_point_v<T> ? "a number" : "an integer") + " from " + text_of(lo) +
              " to " + text_of(hi) + ", got '" + text + "'");
        }
        *target = v;
      });
  if (show_default) value->default_value(text_of(*target));
  return value;
}

template boost::program_options::typed_value<std::string>* number_option<int>(const char*, int*,
                                                                              int, int, bool);
template boost::program_options::typed_value<std::string>* number_option<std::int64_t>(
    const char*, std::int64_t*, std::int64_t, std::int64_t, bool);
template boost::program_options::typed_value<std::string>* number_option<std::uint64_t>(
    const char*, std::uint64_t*, std::uint64_t, std::uint64_t, bool);
template boost::program_options::typed_value<std::string>* number_option<double>(const char*,
                                                                                 double*, double,
                                                                                 double, bool);

const std::atomic<bool>& install_stop_handler() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
  return g_stop;
}

core::Result<ServerPorts> read_ports_file(const std::filesystem::path& path) {
  auto text = read_file(path);
  if (!text) return core::Status::IOError("ports file: " + text.status().message());
  return protocol::decode_ports(*text, path.string());
}

bool stderr_is_tty() { return ::isatty(STDERR_FILENO) == 1; }

std::optional<int> parse_command_line(
    std::string_view program, int argc, const char* const argv[],
    const boost::program_options::options_description& visible,
    const boost::program_options::options_description& hidden,
    const boost::program_options::positional_options_description& positional,
    boost::program_options::variables_map& vm) {
  namespace po = boost::program_options;
  po::options_description all;
  all.add(visible).add(hidden);
  try {
    // A flag is its whole name (Boost's default style would take a prefix of one).
    po::store(
        po::command_line_parser(argc, argv)
            .options(all)
            .positional(positional)
            .style(po::command_line_style::default_style & ~po::command_line_style::allow_guessing)
            .run(),
        vm);
    if (vm.count("help")) {
      std::cout << visible << "\n";
      return 0;
    }
    if (vm.count("version")) {
      std::cout << program << " " << version() << "\n";
      return 0;
    }
    po::notify(vm);
  } catch (const std::exception& e) {
    return fail(program, e.what());
  }
  return std::nullopt;
}

std::string format_duration(double seconds) {
  if (!(seconds >= 0)) seconds = 0;
  const auto total = static_cast<long long>(seconds + 0.5);
  char buf[32];
  if (total >= 3600) {
    std::snprintf(buf, sizeof buf, "%lld:%02lld:%02lld", total / 3600, (total / 60) % 60,
                  total % 60);
  } else {
    std::snprintf(buf, sizeof buf, "%02lld:%02lld", total / 60, total % 60);
  }
  return buf;
}

void ProgressLine::update(std::uint64_t done, std::uint64_t total, double rate_hz, double elapsed_s,
                          std::optional<double> remaining_s, std::string_view extra) {
  if (!enabled_) return;
  std::string line;
  if (total > 0) {
    constexpr int kWidth = 30;
    const double f = std::min(1.0, static_cast<double>(done) / static_cast<double>(total));
    const int filled = static_cast<int>(f * kWidth);
    line.reserve(96);
    line.push_back('[');
    line.append(static_cast<std::size_t>(filled), '#');
    line.append(static_cast<std::size_t>(kWidth - filled), '.');
    line.append("] ");
    line.append(std::to_string(done));
    line.push_back('/');
    line.append(std::to_string(total));
  } else {
    line = std::to_string(done);
  }
  char buf[96];
  std::snprintf(buf, sizeof buf, " frames  %.1f/s  %s", rate_hz,
                format_duration(elapsed_s).c_str());
  line += buf;
  if (remaining_s) {
    line.append(" / -");
    line.append(format_duration(*remaining_s));
  }
  if (!extra.empty()) {
    line += "  ";
    line += extra;
  }
  update_text(line);
}

void ProgressLine::update_text(std::string_view text) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (drawn_ && now - last_ < std::chrono::milliseconds(100)) return;
  last_ = now;
  drawn_ = true;
  std::fprintf(stderr, "\r\033[K%.*s", static_cast<int>(text.size()), text.data());
  std::fflush(stderr);
}

void ProgressLine::finish() {
  if (enabled_ && drawn_) {
    std::fputc('\n', stderr);
    drawn_ = false;
  }
}

}  // namespace pigstream::clients
