// The --state-dir StateStore: POSIX open/write/fsync/rename, so that a kill at any moment
// leaves either the old or the new file.
#include "state_store.hpp"

#include <spdlog/spdlog.h>

#include <fcntl.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

namespace pigstream::server {
namespace {

class NullStateStore final : public StateStore {
 public:
  core::Status save(std::string_view, std::string_view) override { return core::Status::Ok(); }
  core::Status remove(std::string_view) override { return core::Status::Ok(); }
  std::vector<Record> load_all() override { return {}; }
};

class DirectoryStateStore final : public StateStore {
 public:
  DirectoryStateStore(std::filesystem::path dir, std::string suffix, std::string what)
      : dir_(std::move(dir)), suffix_(std::move(suffix)), what_(std::move(what)) {}

  core::Status save(std::string_view subject, std::string_view bytes) override {
    const std::filesystem::path final_path = file(subject);
    const std::filesystem::path tmp_path = final_path.string() + ".tmp";
    const int fd = ::open(tmp_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
      return core::Status::IOError("cannot write " + tmp_path.string() + ": " +
                                   std::strerror(errno));
    }
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (n < 0) {
        if (errno == EINTR) continue;
        const std::string why = std::strerror(errno);
        ::close(fd);
        ::unlink(tmp_path.c_str());
        return core::Status::IOError("cannot write " + tmp_path.string() + ": " + why);
      }
      done += static_cast<std::size_t>(n);
    }
    const bool synced = ::fsync(fd) == 0;
    ::close(fd);
    if (!synced || ::rename(tmp_path.c_str(), final_path.c_str()) != 0) {
      const std::string why = std::strerror(errno);
      ::unlink(tmp_path.c_str());
      return core::Status::IOError("cannot replace " + final_path.string() + ": " + why);
    }
    // Make the rename itself durable.
    if (const int dfd = ::open(dir_.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC); dfd >= 0) {
      ::fsync(dfd);
      ::close(dfd);
    }
    spdlog::info("subject {}: {} saved to {}", subject, what_, final_path.string());
    return core::Status::Ok();
  }

  core::Status remove(std::string_view subject) override {
    std::error_code ec;
    if (std::filesystem::remove(file(subject), ec)) {
      spdlog::info("subject {}: saved {} removed", subject, what_);
    }
    if (ec)
      return core::Status::IOError("cannot remove " + file(subject).string() + ": " + ec.message());
    return core::Status::Ok();
  }

  std::vector<Record> load_all() override {
    std::vector<Record> out;
    std::error_code ec;
    std::filesystem::create_directories(dir_, ec);
    if (ec) {
      spdlog::error("state dir {}: {}", dir_.string(), ec.message());
      return out;
    }
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
      const std::string fname = entry.path().filename().string();
      if (fname.size() > suffix_.size() && fname.ends_with(suffix_)) {
        files.push_back(entry.path());
      } else if (fname.ends_with(suffix_ + ".tmp") && entry.is_regular_file()) {
        // Left by a kill between write and rename: the file it was to replace is intact.
        std::error_code rm;
        std::filesystem::remove(entry.path(), rm);
        spdlog::warn("state dir: stale {} {}", entry.path().string(),
                     rm ? "could not be removed: " + rm.message() : std::string("removed"));
      }
    }
    std::sort(files.begin(), files.end());
    for (const auto& path : files) {
      const std::string fname = path.filename().string();
      Record r;
      r.name = fname.substr(0, fname.size() - suffix_.size());
      r.where = path.string();
      std::ifstream in(path, std::ios::binary);
      if (!in) {
        r.bytes = core::Status::IOError("cannot open: " + std::string(std::strerror(errno)));
      } else {
        std::stringstream ss;
        ss << in.rdbuf();
        r.bytes = ss.str();
      }
      out.push_back(std::move(r));
    }
    return out;
  }

 private:
  std::filesystem::path file(std::string_view subject) const {
    return dir_ / (std::string(subject) + std::string(suffix_));
  }
  const std::filesystem::path dir_;
  const std::string suffix_;  // ".calibration.json"
  const std::string what_;    // "calibration", for the log lines
};

}  // namespace

std::unique_ptr<StateStore> make_null_state_store() { return std::make_unique<NullStateStore>(); }

std::unique_ptr<StateStore> make_directory_state_store(std::filesystem::path dir,
                                                       std::string suffix, std::string what) {
  return std::make_unique<DirectoryStateStore>(std::move(dir), std::move(suffix), std::move(what));
}

}  // namespace pigstream::server
