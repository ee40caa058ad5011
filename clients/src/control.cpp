// The control calls of the server's HTTP API used by the clients.
#include "pigstream/clients/http_client.hpp"
#include "pigstream/protocol/messages.hpp"

#include <nlohmann/json.hpp>

namespace pigstream::clients {
namespace {

std::string subject_path(std::string_view subject, std::string_view rest) {
  return "/api/subjects/" + std::string(subject) + std::string(rest);
}

core::Result<std::string> call(const HttpClient& c, std::string_view method,
                               const std::string& target, std::string_view body) {
  auto res = c.request(method, target, body);
  if (!res) return res.status();
  if (res->status < 200 || res->status >= 300) {
    std::string reason = res->body;
    const auto j = nlohmann::json::parse(res->body, nullptr, false);
    if (j.is_object() && j.contains("error") && j["error"].is_string())
      reason = j["error"].get<std::string>();
    return core::Status::Error(std::string(method) + " " + target + ": HTTP " +
                               std::to_string(res->status) +
                               (reason.empty() ? std::string() : ": " + reason));
  }
  return std::move(res->body);
}

}  // namespace

std::string measurements_body(const core::Measurements& m, std::string_view head_offset_policy,
                              std::string_view progression_policy,
                              const std::optional<core::CalibrationLimits>& limits) {
  // The protocol's one codec for the PUT body (the callers have checked both policies).
  protocol::SubjectUpdate u;
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    if (const auto v = m.get(static_cast<core::Measure>(i))) u.measurements[i] = v;  // 0 is a value
  }
  u.head_offset = core::head_offset_policy_from_text(head_offset_policy);
  u.progression = core::progression_policy_from_name(progression_policy);
  u.limits = limits;
  std::string body;
  protocol::encode_subject_update(u, body);
  return body;
}

core::Result<std::string> put_measurements(const HttpClient& c, std::string_view subject,
                                           std::string_view body) {
  return call(c, "PUT", subject_path(subject, "/measurements"), body);
}
core::Result<std::string> start_calibration(const HttpClient& c, std::string_view subject) {
  return call(c, "POST", subject_path(subject, "/calibration/start"), "{}");
}
core::Result<std::string> lock_calibration(const HttpClient& c, std::string_view subject,
                                           bool force) {
  return call(c, "POST", subject_path(subject, "/calibration/lock"),
              force ? R"({"force":true})" : "{}");
}
core::Result<std::string> get_subject(const HttpClient& c, std::string_view subject) {
  return call(c, "GET", subject_path(subject, ""), {});
}

}  // namespace pigstream::clients
