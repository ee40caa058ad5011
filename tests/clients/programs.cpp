#include "programs.hpp"

#include "refdata.hpp"

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fcntl.h>

#include <fstream>
#include <iterator>
#include <sstream>
#include <thread>

extern char** environ;

namespace pigstream::testing {

Program::Program(const std::filesystem::path& exe, const std::vector<std::string>& args,
                 const std::filesystem::path& dir, const std::string& tag,
                 std::optional<std::filesystem::path> stdout_file)
    : out_(stdout_file.value_or(dir / (tag + ".stdout"))), err_(dir / (tag + ".stderr")) {
  std::vector<std::string> storage{exe.string()};
  storage.insert(storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& s : storage) argv.push_back(s.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, out_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_addopen(&fa, 2, err_.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = -1;
  if (posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), environ) == 0) pid_ = pid;
  posix_spawn_file_actions_destroy(&fa);
}

Program::~Program() {
  if (pid_ > 0 && !code_) {
    ::kill(pid_, SIGKILL);
    int st = 0;
    ::waitpid(pid_, &st, 0);
  }
}

std::optional<int> Program::wait(std::chrono::milliseconds timeout) {
  if (code_ || pid_ <= 0) return code_;
  const auto end = std::chrono::steady_clock::now() + timeout;
  while (true) {
    int st = 0;
    const pid_t r = ::waitpid(pid_, &st, WNOHANG);
    if (r == pid_) {
      code_ = WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
      return code_;
    }
    if (std::chrono::steady_clock::now() > end) return std::nullopt;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

void Program::signal(int sig) {
  if (pid_ > 0 && !code_) ::kill(pid_, sig);
}

std::string Program::err() const { return read_text(err_); }
std::string Program::out() const { return read_text(out_); }

int run_program(const std::filesystem::path& exe, const std::vector<std::string>& args,
                const std::filesystem::path& dir, const std::string& tag,
                std::chrono::milliseconds timeout, std::string* err) {
  Program p(exe, args, dir, tag);
  const auto code = p.wait(timeout);
  if (err) *err = p.err();
  return code.value_or(-1);
}

std::string join_args(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) s += (s.empty() ? "" : " ") + a;
  return s;
}

std::filesystem::path fresh_dir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() /
                 ("pigstream_clients_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

std::vector<std::string> read_lines(const std::filesystem::path& p) {
  std::vector<std::string> lines;
  std::istringstream in(read_text(p));
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty()) lines.push_back(line);
  }
  return lines;
}

std::vector<std::string> lines_of_type(const std::vector<std::string>& lines,
                                       const std::string& type) {
  std::vector<std::string> out;
  const std::string key = "\"type\":\"" + type + "\"";
  for (const auto& l : lines) {
    if (l.find(key) != std::string::npos) out.push_back(l);
  }
  return out;
}

std::optional<std::filesystem::path> shared_tool(const std::string& name) {
  const auto dir = refdata_dir();
  if (!dir) return std::nullopt;
  const auto p = dir->parent_path() / "tools" / name;
  if (!std::filesystem::is_regular_file(p)) return std::nullopt;
  return p;
}

std::string pigcheck_command(const std::filesystem::path& tool, const std::filesystem::path& ref,
                             const std::filesystem::path& out, const std::filesystem::path& log) {
  return "/usr/bin/python3 '" + tool.string() + "' --ref '" + ref.string() + "' --out '" +
         out.string() +
         "' --tol-mm 0.001 --tol-deg 0.001 --require joints,segments,angles --max-missing 0 "
         "--exact-angles > '" +
         log.string() + "' 2>&1";
}

}  // namespace pigstream::testing
