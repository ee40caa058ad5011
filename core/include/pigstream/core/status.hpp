// Expected failures as values (LevelDB's Status style). Status is ok or carries a code
// (what kind of failure, for callers that must react differently: the HTTP status of a
// control call, a parse-error counter) and a one-line message; Result<T> is a T or a
// non-ok Status. Both are plain values: copyable, not thread-safe to mutate concurrently.
// Misuse (the value of an error, an ok Status as an error) aborts with a message, in
// every build type.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

namespace pigstream::core {

enum class StatusCode : std::uint8_t {
  Ok,
  Unknown,             // Status::Error(): a failure its producer did not classify
  InvalidArgument,     // the input is malformed or out of range (bad request, bad file)
  NotFound,            // the named thing does not exist
  FailedPrecondition,  // valid, but not in the current state (lock while not calibrating)
  ResourceExhausted,   // a limit is reached (--max-subjects, a size limit)
  IOError,             // the operating system refused (open, write, rename)
  Corruption,          // stored data does not read back (a state file)
  Internal,            // a bug
};
std::string_view name(StatusCode c);  // "ok", "invalid_argument", ...

// Aborts with `what`: Result/Status misuse is a bug, not an expected failure.
[[noreturn]] void status_misuse(const char* what);

class Status {
 public:
  Status() = default;  // ok
  static Status Ok() { return {}; }
  // A failure without a code (StatusCode::Unknown); prefer the coded constructors.
  static Status Error(std::string message) {
    return Status(StatusCode::Unknown, std::move(message));
  }
  static Status InvalidArgument(std::string m) {
    return Status(StatusCode::InvalidArgument, std::move(m));
  }
  static Status NotFound(std::string m) { return Status(StatusCode::NotFound, std::move(m)); }
  static Status FailedPrecondition(std::string m) {
    return Status(StatusCode::FailedPrecondition, std::move(m));
  }
  static Status ResourceExhausted(std::string m) {
    return Status(StatusCode::ResourceExhausted, std::move(m));
  }
  static Status IOError(std::string m) { return Status(StatusCode::IOError, std::move(m)); }
  static Status Corruption(std::string m) { return Status(StatusCode::Corruption, std::move(m)); }
  static Status Internal(std::string m) { return Status(StatusCode::Internal, std::move(m)); }
  // Any code but Ok, with a producer-defined detail (protocol::ErrorKind for decoders).
  static Status Coded(StatusCode code, std::string m, std::uint8_t detail = 0) {
    if (code == StatusCode::Ok) status_misuse("Status::Coded(Ok, ...)");
    Status s(code, std::move(m));
    s.detail_ = detail;
    return s;
  }

  bool ok() const { return code_ == StatusCode::Ok; }
  explicit operator bool() const { return ok(); }
  StatusCode code() const { return code_; }
  std::uint8_t detail() const { return detail_; }
  // Empty when ok.
  const std::string& message() const { return message_; }
  // The same code and detail, the message prefixed ("calibration state: " + message).
  Status with_prefix(std::string_view prefix) const {
    Status s = *this;
    if (!ok()) s.message_.insert(0, prefix);
    return s;
  }

 private:
  Status(StatusCode c, std::string m) : code_(c), message_(std::move(m)) {}
  StatusCode code_ = StatusCode::Ok;
  std::uint8_t detail_ = 0;
  std::string message_;
};

template <class T>
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}       // NOLINT: implicit by design
  Result(Status error) : status_(std::move(error)) {  // NOLINT: must be non-ok
    if (status_.ok()) status_misuse("Result constructed from an ok Status");
  }
  bool ok() const { return value_.has_value(); }
  explicit operator bool() const { return ok(); }
  const Status& status() const { return status_; }
  T& value() & { return checked(); }
  const T& value() const& { return checked(); }
  T&& value() && { return std::move(checked()); }
  T* operator->() { return &checked(); }
  const T* operator->() const { return &checked(); }
  T& operator*() & { return checked(); }
  const T& operator*() const& { return checked(); }

 private:
  T& checked() {
    if (!value_) status_misuse("Result::value() of an error");
    return *value_;
  }
  const T& checked() const {
    if (!value_) status_misuse("Result::value() of an error");
    return *value_;
  }
  std::optional<T> value_;
  Status status_;
};

}  // namespace pigstream::core
