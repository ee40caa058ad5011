#include "pigstream/clients/c3d_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <algorithm>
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

namespace {

// Reads exactly bytes.size() bytes at `offset` (fewer only at the end of the file).
core::Result<std::size_t> read_at(int fd, std::uint64_t offset, std::span<std::uint8_t> bytes) {
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n =
        ::pread(fd, bytes.data() + done, bytes.size() - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return Status::IOError(std::strerror(errno));
    if (n == 0) break;
    done += static_cast<std::size_t>(n);
  }
  return done;
}

}  // namespace

core::Result<std::unique_ptr<C3dFrameReader>> C3dFrameReader::open(
    const std::filesystem::path& path, std::size_t chunk_frames) {
  const std::string name = path.string();
  const int fd = ::open(name.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status::IOError("cannot open '" + name + "': " + std::strerror(errno));
  std::unique_ptr<C3dFrameReader> r(
      new C3dFrameReader(fd, name, std::max<std::size_t>(1, chunk_frames)));
  struct stat st {};
  if (::fstat(fd, &st) != 0)
    return Status::IOError("cannot read '" + name + "': " + std::strerror(errno));
  if (S_ISDIR(st.st_mode))
    return Status::IOError("cannot open '" + name + "': " + std::strerror(EISDIR));
  const auto size = static_cast<std::uint64_t>(st.st_size);
  r->bytes_.resize(
      static_cast<std::size_t>(std::min<std::uint64_t>(size, protocol::kC3dHeadBytes)));
  auto got = read_at(fd, 0, r->bytes_);
  if (!got) return Status::IOError("cannot read '" + name + "': " + got.status().message());
  r->bytes_.resize(*got);
  auto head = protocol::parse_c3d_head(r->bytes_, size);
  if (!head) return Status::Error(name + ": " + head.status().message());
  r->head_ = std::move(*head);
  // The chunk carries what marker_frames reads besides the points.
  r->chunk_.rate_hz = r->head_.rate_hz;
  r->chunk_.labels = r->head_.labels;
  r->chunk_.names = r->head_.names;
  r->chunk_.subjects = r->head_.subjects;
  r->chunk_.data_offset = r->head_.data_offset;
  r->chunk_.frame_bytes = r->head_.frame_bytes;
  r->chunk_.point_scale = r->head_.point_scale;
  r->chunk_.processor = r->head_.processor;
  return r;
}

C3dFrameReader::~C3dFrameReader() {
  if (fd_ >= 0) ::close(fd_);
}

core::Result<bool> C3dFrameReader::next() {
  const std::size_t total = head_.frame_count;
  if (next_frame_ >= total || head_.frame_bytes == 0) {
    chunk_.frame_count = 0;
    chunk_.xyz.clear();
    chunk_.valid.clear();
    frames_.clear();
    return false;
  }
  const std::size_t count = std::min(chunk_frames_, total - next_frame_);
  bytes_.resize(count * head_.frame_bytes);
  auto got = read_at(fd_, head_.data_offset + next_frame_ * head_.frame_bytes, bytes_);
  if (!got) return Status::IOError("cannot read '" + path_ + "': " + got.status().message());
  if (*got != bytes_.size())  // shorter than at open(): changed since
    return Status::IOError("cannot read '" + path_ + "': the file got shorter while read");
  protocol::decode_c3d_frames(head_, bytes_, chunk_.xyz, chunk_.valid);
  chunk_start_ = next_frame_;
  chunk_.first_frame = head_.first_frame + static_cast<std::int64_t>(next_frame_);
  chunk_.frame_count = count;
  frames_ = protocol::marker_frames(chunk_);
  next_frame_ += count;
  return true;
}

}  // namespace pigstream::clients
