// Splits a byte stream into newline-delimited messages with a per-line size limit.
// A line longer than the limit is discarded up to its newline and reported once.
// Not thread-safe: one per connection, used on that connection's strand.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace pigstream::server {

class LineSplitter {
 public:
  explicit LineSplitter(std::size_t max_line_bytes) : max_(max_line_bytes) {}

  // Calls on_line(std::string_view) for each complete non-empty line (without "\n" or a
  // trailing "\r") and on_oversize() once for each line over the limit.
  template <class OnLine, class OnOversize>
  void feed(std::string_view data, OnLine&& on_line, OnOversize&& on_oversize) {
    while (!data.empty()) {
      const std::size_t nl = data.find('\n');
      const std::string_view piece = data.substr(0, nl);
      if (nl == std::string_view::npos) {
        if (discarding_) return;
        // One byte of slack: the line may still end in "\r\n".
        if (partial_.size() + piece.size() > max_ + 1) {
          partial_.clear();
          discarding_ = true;
          on_oversize();
          return;
        }
        partial_.append(piece);
        return;
      }
      data.remove_prefix(nl + 1);
      if (discarding_) {
        discarding_ = false;
        continue;
      }
      std::string_view line = piece;
      if (!partial_.empty()) {
        partial_.append(piece);
        line = partial_;
      }
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      if (line.size() > max_) {
        on_oversize();
      } else if (!blank(line)) {
        on_line(line);
      }
      partial_.clear();
    }
  }

  std::size_t buffered() const { return partial_.size(); }

 private:
  static bool blank(std::string_view line) {
    for (char c : line) {
      if (c != ' ' && c != '\t') return false;
    }
    return true;
  }

  std::size_t max_;
  std::string partial_;
  bool discarding_ = false;
};

}  // namespace pigstream::server
