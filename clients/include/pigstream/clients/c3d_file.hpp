// A file as the sink of protocol::C3dStreamWriter (POSIX file descriptor; appends at the
// end, rewrites the header in place). Owns the descriptor; one thread at a time.
#pragma once

#include "pigstream/protocol/c3d_write.hpp"

#include <memory>
#include <string>

namespace pigstream::clients {

class C3dFileSink final : public protocol::C3dSink {
 public:
  // Creates or truncates `path`.
  static core::Result<std::unique_ptr<C3dFileSink>> create(const std::string& path);
  ~C3dFileSink() override;
  C3dFileSink(const C3dFileSink&) = delete;
  C3dFileSink& operator=(const C3dFileSink&) = delete;

  core::Status append(std::span<const std::uint8_t> bytes) override;
  core::Status write_at(std::uint64_t offset, std::span<const std::uint8_t> bytes) override;
  core::Status close();  // flushes to disk (fsync) and closes; errors are reported once

 private:
  C3dFileSink(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_;
  std::string path_;
  std::uint64_t size_ = 0;
};

}  // namespace pigstream::clients
