#include "auth.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>

namespace pigstream::server {

namespace {

// "name:port" / "[v6]:port" -> name (lower case, brackets kept for v6).
std::string host_name(std::string_view host) {
  std::string h(host);
  if (!h.empty() && h.front() == '[') {
    const auto close = h.find(']');
    h = h.substr(0, close == std::string::npos ? h.size() : close + 1);
  } else if (const auto colon = h.rfind(':'); colon != std::string::npos) {
    h = h.substr(0, colon);
  }
  std::transform(h.begin(), h.end(), h.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return h;
}

bool loopback_name(std::string_view h) {
  return h == "localhost" || h.ends_with(".localhost") || h.starts_with("127.") || h == "[::1]";
}

bool needs_token(std::string_view path) {
  return path == "/api" || path.starts_with("/api/") || path == "/metrics" || path == "/ws";
}

// The value of query parameter `key` (not percent-decoded: tokens are plain text).
std::optional<std::string_view> query_param(std::string_view target, std::string_view key) {
  const auto q = target.find('?');
  if (q == std::string_view::npos) return std::nullopt;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view item = rest.substr(0, amp);
    if (item.size() > key.size() && item.starts_with(key) && item[key.size()] == '=') {
      return item.substr(key.size() + 1);
    }
    if (amp == std::string_view::npos) break;
    rest.remove_prefix(amp + 1);
  }
  return std::nullopt;
}

}  // namespace

bool token_equals(std::string_view given, std::string_view expected) {
  unsigned char diff = given.size() == expected.size() ? 0 : 1;
  for (std::size_t i = 0; i < expected.size(); ++i) {
    const char g = i < given.size() ? given[i] : '\0';
    diff |= static_cast<unsigned char>(g ^ expected[i]);
  }
  return diff == 0;
}

std::string_view without_query(std::string_view target) {
  return target.substr(0, target.find('?'));
}

AccessDecision check_http(const AccessPolicy& policy, const AccessRequest& req) {
  AccessDecision d;
  if (!req.host.empty()) {
    const std::string h = host_name(req.host);
    const bool ok = policy.allowed_hosts.empty()
                        ? (!policy.loopback_bind || loopback_name(h))
                        : std::find(policy.allowed_hosts.begin(), policy.allowed_hosts.end(), h) !=
                              policy.allowed_hosts.end();
    if (!ok) {
      d.status = 403;
      d.reason = "host";
      d.message = "Host '" + std::string(req.host.substr(0, 100)) +
                  "' refused (a loopback name is required; see --allowed-hosts)";
      return d;
    }
  }
  if (!req.origin.empty()) {
    const bool same = !req.host.empty() && (req.origin == "http://" + std::string(req.host) ||
                                            req.origin == "https://" + std::string(req.host));
    const bool listed = std::find(policy.allowed_origins.begin(), policy.allowed_origins.end(),
                                  req.origin) != policy.allowed_origins.end();
    if (!same && !listed) {
      d.status = 403;
      d.reason = "origin";
      d.message = "Origin '" + std::string(req.origin.substr(0, 100)) +
                  "' refused (same origin only; see --allowed-origins)";
      return d;
    }
  }
  if (!policy.token.empty() && needs_token(without_query(req.target))) {
    std::string_view given;
    if (req.authorization.starts_with("Bearer ")) {
      given = req.authorization.substr(7);
    } else if (auto q = query_param(req.target, "token")) {
      given = *q;
    }
    if (!token_equals(given, policy.token)) {
      d.status = 401;
      d.reason = "token";
      d.message =
          given.empty() ? "a token is required (Authorization: Bearer, or ?token=)" : "wrong token";
    }
  }
  return d;
}

std::optional<std::string> decode_auth_line(std::string_view line) {
  const auto j = nlohmann::json::parse(line, nullptr, false);
  if (j.is_discarded() || !j.is_object()) return std::nullopt;
  const auto type = j.find("type");
  const auto token = j.find("token");
  if (type == j.end() || !type->is_string() || *type != "auth") return std::nullopt;
  if (token == j.end() || !token->is_string()) return std::nullopt;
  return token->get<std::string>();
}

std::vector<std::string> split_list(std::string_view text) {
  std::vector<std::string> out;
  while (!text.empty()) {
    const auto comma = text.find(',');
    std::string_view item = text.substr(0, comma);
    while (!item.empty() && std::isspace(static_cast<unsigned char>(item.front())))
      item.remove_prefix(1);
    while (!item.empty() && std::isspace(static_cast<unsigned char>(item.back())))
      item.remove_suffix(1);
    if (!item.empty()) out.emplace_back(item);
    if (comma == std::string_view::npos) break;
    text.remove_prefix(comma + 1);
  }
  return out;
}

}  // namespace pigstream::server
