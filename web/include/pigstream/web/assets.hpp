// The browser display's files (web/static and the generated names.js), compiled into
// the server binary.
// Immutable static data; thread-safe.
#pragma once

#include <span>
#include <string_view>

namespace pigstream::web {

struct Asset {
  std::string_view path;          // "/index.html", "/app.js", ...
  std::string_view content_type;  // "text/html; charset=utf-8"
  std::string_view body;
};

std::span<const Asset> assets();

}  // namespace pigstream::web
