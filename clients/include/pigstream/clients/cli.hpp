// Shared plumbing of the client programs: stderr logging, the one-line error exit, the
// SIGINT/SIGTERM stop flag, the server's --ports-file, and a progress line on stderr.
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"
#include "pigstream/protocol/ports.hpp"

#include <boost/program_options.hpp>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace pigstream::clients {

// spdlog's default logger to stderr, "[time] [program] [level] message"; level from
// PIGSTREAM_LOG_LEVEL (default info).
void setup_logging(std::string_view program);

// Prints "PROGRAM: error: MESSAGE" as one line on stderr; returns `code` for main.
int fail(std::string_view program, std::string_view message, int code = 2);

// The whole file, or an error "cannot open 'PATH': REASON" with the OS's reason.
core::Result<std::string> read_file(const std::filesystem::path& path);
// "cannot write 'PATH': REASON" (errno's reason) for an output that could not be opened.
std::string cannot_write(const std::filesystem::path& path);

// The shortest text that reads back as `v` ("120", "0.5"), for logs and --help defaults.
std::string shortest(double v);

// A numeric option read strictly (the whole text, std::from_chars) into *target and
// checked against [lo, hi] (and finite): any other text makes parse_command_line fail
// with "--NAME: expected ... from LO to HI, got 'TEXT'". A default shown by --help is
// the target's value when `show_default`. T: int, std::int64_t, std::uint64_t, double.
template <class T>
boost::program_options::typed_value<std::string>* number_option(const char* name, T* target, T lo,
                                                                T hi, bool show_default = false);

// Installs SIGINT/SIGTERM handlers that set the returned flag (and ignores SIGPIPE).
// Process-wide; call once.
const std::atomic<bool>& install_stop_handler();

// The ports a server wrote with --ports-file (protocol/ports.hpp).
using ServerPorts = protocol::Ports;
core::Result<ServerPorts> read_ports_file(const std::filesystem::path& path);

bool stderr_is_tty();

// Parses the command line into `vm` with `visible` (shown by --help, must define "help"
// and "version") plus `hidden` options and `positional` arguments. Returns the exit
// code when the program should stop now: 0 after --help/--version (printed on stdout),
// 2 after a one-line error; nullopt to go on.
std::optional<int> parse_command_line(
    std::string_view program, int argc, const char* const argv[],
    const boost::program_options::options_description& visible,
    const boost::program_options::options_description& hidden,
    const boost::program_options::positional_options_description& positional,
    boost::program_options::variables_map& vm);

// The lock limits as options (off unless given): --min-static-frames N,
// --max-head-motion MM, --max-thorax-motion MM, --max-arm-motion MM.
void add_limit_options(boost::program_options::options_description& desc);
// The limits given in `vm`; an error names a value out of range.
core::Result<core::CalibrationLimits> limits_from_options(
    const boost::program_options::variables_map& vm);

// Logs each quality warning of a calibration as one warning line on stderr
// ("calibration: CODE: sentence"); `what` names the static.
void log_calibration_warnings(std::string_view what, const core::CalibrationQuality& q);

// A progress line on stderr: redrawn in place (at most 10 times a second) on a terminal,
// silent otherwise (callers log a one-line summary at the end). Not thread-safe.
class ProgressLine {
 public:
  explicit ProgressLine(bool enabled) : enabled_(enabled) {}
  // done/total frames (total 0: unknown), the rate, elapsed and remaining seconds.
  void update(std::uint64_t done, std::uint64_t total, double rate_hz, double elapsed_s,
              std::optional<double> remaining_s, std::string_view extra = {});
  void update_text(std::string_view text);  // a free-form status in place
  // Ends the line (a newline after the last redraw).
  void finish();

 private:
  bool enabled_;
  bool drawn_ = false;
  std::chrono::steady_clock::time_point last_{};
};

std::string format_duration(double seconds);  // "mm:ss" or "h:mm:ss"

}  // namespace pigstream::clients
