// A small blocking HTTP/1.1 client for the server's control API (one connection per
// request, JSON bodies), and the control calls replay needs. Thread-compatible: one
// HttpClient per thread.
#pragma once

#include "pigstream/core/status.hpp"
#include "pigstream/core/types.hpp"

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace pigstream::clients {

struct HttpResponse {
  int status = 0;
  std::string body;
};

class HttpClient {
 public:
  HttpClient(std::string host, std::uint16_t port, double timeout_s = 5.0)
      : host_(std::move(host)), port_(port), timeout_s_(timeout_s) {}
  // Any HTTP status is a value; only transport failures (connect, timeout) are errors.
  core::Result<HttpResponse> request(std::string_view method, std::string_view target,
                                     std::string_view body = {}) const;
  const std::string& host() const { return host_; }
  std::uint16_t port() const { return port_; }

 private:
  std::string host_;
  std::uint16_t port_;
  double timeout_s_;
};

// The body of PUT /api/subjects/{name}/measurements: the present measurements and the
// policies as text ("off"|"auto"|radians, "auto"|"facing"|"travel"|"+X"...), and the
// lock limits when given (they replace the subject's; absent: the subject's stay).
std::string measurements_body(const core::Measurements& m, std::string_view head_offset_policy,
                              std::string_view progression_policy,
                              const std::optional<core::CalibrationLimits>& limits = {});

// Control calls; a non-2xx answer is an error carrying the server's {"error":...} text.
// On success they return the answer's body.
core::Result<std::string> put_measurements(const HttpClient& c, std::string_view subject,
                                           std::string_view body);
core::Result<std::string> start_calibration(const HttpClient& c, std::string_view subject);
core::Result<std::string> lock_calibration(const HttpClient& c, std::string_view subject,
                                           bool force);
core::Result<std::string> get_subject(const HttpClient& c, std::string_view subject);

}  // namespace pigstream::clients
