// Runs the built client programs in tests: spawn with arguments, stdout and stderr to
// files in a work directory, wait with a timeout, send signals. One owner per object.
#pragma once

#include <chrono>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace pigstream::testing {

class Program {
 public:
  // Starts `exe` (a path) with `args`; stdout goes to `stdout_file` when given (else a
  // file next to the stderr log), stderr to a log file in `dir`.
  Program(const std::filesystem::path& exe, const std::vector<std::string>& args,
          const std::filesystem::path& dir, const std::string& tag,
          std::optional<std::filesystem::path> stdout_file = std::nullopt);
  ~Program();  // SIGKILL if still running
  Program(const Program&) = delete;
  Program& operator=(const Program&) = delete;

  bool started() const { return pid_ > 0; }
  // Exit code (128+N when killed by signal N), nullopt on timeout.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  void signal(int sig);
  std::string err() const;  // stderr so far
  std::string out() const;  // stdout so far

 private:
  int pid_ = -1;
  std::optional<int> code_;
  std::filesystem::path out_, err_;
};

// Runs to completion (or kills after timeout: exit code -1); returns the exit code.
int run_program(const std::filesystem::path& exe, const std::vector<std::string>& args,
                const std::filesystem::path& dir, const std::string& tag,
                std::chrono::milliseconds timeout = std::chrono::seconds(120),
                std::string* err = nullptr);

// "a b c" for messages.
std::string join_args(const std::vector<std::string>& args);

// A fresh temporary directory for one test.
std::filesystem::path fresh_dir(const std::string& name);
std::string read_text(const std::filesystem::path& p);
std::vector<std::string> read_lines(const std::filesystem::path& p);
// Lines whose "type" is `type` (by a plain substring match of "type":"<type>").
std::vector<std::string> lines_of_type(const std::vector<std::string>& lines,
                                       const std::string& type);

// pigcheck.py in the tools folder beside the refdata folder, if present; and a
// command line running it on a Nexus C3D and a JSON Lines output at the acceptance
// tolerances (0.001 mm, 0.001 deg, joints/segments/angles required, none missing).
std::optional<std::filesystem::path> shared_tool(const std::string& name);
std::string pigcheck_command(const std::filesystem::path& tool, const std::filesystem::path& ref,
                             const std::filesystem::path& out, const std::filesystem::path& log);

}  // namespace pigstream::testing
