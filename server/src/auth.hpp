// Access control of the HTTP API, /ws and TCP subscribers (docs/security.md): the
// optional bearer token, and the Origin and Host checks that keep other web pages (and
// DNS rebinding) out. Pure functions over header values: no sockets, nothing logged (the
// token never appears in a log line or an answer).
// Thread safety: AccessPolicy is immutable after start-up; the functions are reentrant.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pigstream::server {

struct AccessPolicy {
  std::string token;                         // empty: no token required
  std::vector<std::string> allowed_origins;  // besides the same origin ("http://host:port")
  std::vector<std::string> allowed_hosts;    // Host names accepted (empty: see host_allowed)
  bool loopback_bind = true;                 // bound to a loopback address
};

// Compares in time independent of where the strings differ.
bool token_equals(std::string_view given, std::string_view expected);

// What one HTTP request (or WebSocket upgrade) carries for the checks.
struct AccessRequest {
  std::string_view target;         // with its query (?token=...)
  std::string_view host;           // Host header ("" when absent)
  std::string_view origin;         // Origin header ("" when absent)
  std::string_view authorization;  // Authorization header ("Bearer ...")
};

struct AccessDecision {
  unsigned status = 0;      // 0: allowed; else 401 or 403
  std::string message;      // for the client and the log (never the token)
  std::string_view reason;  // "token", "origin", "host" (the /metrics label)
};

// Host: with allowed_hosts, its name must be one of them; else, when bound to loopback,
// a loopback name (localhost, 127.x.x.x, [::1]); a missing Host passes (not a browser).
// Origin: absent, the same origin as Host, or listed. Token (when set): for /api, /metrics
// and /ws, from "Authorization: Bearer T" or the query parameter token=T. /health and the
// display's files need none.
AccessDecision check_http(const AccessPolicy& policy, const AccessRequest& req);

// The target without its query (what routing and error messages see).
std::string_view without_query(std::string_view target);

// A TCP subscriber's first line when a token is required: {"type":"auth","token":"T"};
// the token, or nullopt if the line is not that.
std::optional<std::string> decode_auth_line(std::string_view line);

// "a,b, c" -> {"a","b","c"} (empty items dropped).
std::vector<std::string> split_list(std::string_view text);

}  // namespace pigstream::server
