#include "pigstream/clients/c3d_file.hpp"

#include <fcntl.h>
#include <unistd.h>
#include <cerrno>
#include <cstring>

namespace pigstream::clients {

using core::Status;

core::Result<std::unique_ptr<C3dFileSink>> C3dFileSink::create(const std::string& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Status::Error("cannot write '" + path + "': " + std::strerror(errno));
  return std::unique_ptr<C3dFileSink>(new C3dFileSink(fd, path));
}

C3dFileSink::~C3dFileSink() {
  if (fd_ >= 0) ::close(fd_);
}

Status C3dFileSink::append(std::span<const std::uint8_t> bytes) {
  if (Status st = write_at(size_, bytes); !st.ok()) return st;
  size_ += bytes.size();
  return Status::Ok();
}

Status C3dFileSink::write_at(std::uint64_t offset, std::span<const std::uint8_t> bytes) {
  if (fd_ < 0) return Status::Error("'" + path_ + "' is closed");
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n =
        ::pwrite(fd_, bytes.data() + done, bytes.size() - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return Status::Error("writing '" + path_ + "': " + std::strerror(errno));
    done += static_cast<std::size_t>(n);
  }
  return Status::Ok();
}

Status C3dFileSink::close() {
  if (fd_ < 0) return Status::Ok();
  const bool synced = ::fsync(fd_) == 0;
  const int err = errno;
  const bool closed = ::close(fd_) == 0;
  fd_ = -1;
  if (!synced || !closed) {
    return Status::Error("closing '" + path_ + "': " + std::strerror(synced ? errno : err));
  }
  return Status::Ok();
}

}  // namespace pigstream::clients
