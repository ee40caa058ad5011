// The HTTP routes of the server (docs/protocol.md): control API under /api, /health,
// /metrics and the embedded web display. Transport-free: http.cpp adapts Beast to it.
// Thread-safe; `respond` may be called on another thread (the subject's strand) and is
// called exactly once.
#pragma once

#include <functional>
#include <string>

namespace pigstream::server {

class Hub;

struct HttpRequest {
  std::string method;  // "GET", "PUT", ...
  std::string target;  // path and optional query
  std::string body;
};

struct HttpResponse {
  unsigned status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::string allow;  // for 405
};

using Respond = std::function<void(HttpResponse)>;

void handle_http(Hub& hub, const HttpRequest& req, Respond respond);

}  // namespace pigstream::server
