// Routing only: each request becomes a Hub or Subject command, each Status code one HTTP
// status (kHttpStatus), each body a protocol encoder's (control_api.hpp).
#include "control.hpp"

#include "hub.hpp"
#include "metrics.hpp"

#include "pigstream/protocol/control_api.hpp"
#include "pigstream/protocol/targets.hpp"
#include "pigstream/web/assets.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <utility>
#include <vector>

namespace pigstream::server {

namespace {

using core::Status;
using core::StatusCode;

// The one mapping from a command's Status to the HTTP answer.
constexpr std::pair<StatusCode, unsigned> kHttpStatus[] = {
    {StatusCode::Ok, 200},
    {StatusCode::InvalidArgument, 400},
    {StatusCode::NotFound, 404},
    {StatusCode::FailedPrecondition, 409},
    {StatusCode::ResourceExhausted, 409},
    {StatusCode::IOError, 500},
    {StatusCode::Corruption, 500},
    {StatusCode::Internal, 500},
    {StatusCode::Unknown, 500},
};

unsigned http_status(StatusCode code) {
  for (const auto& [c, http] : kHttpStatus) {
    if (c == code) return http;
  }
  return 500;
}

HttpResponse body_response(std::string body) {
  HttpResponse r;
  r.body = std::move(body);
  return r;
}

template <class Encode>
HttpResponse encoded(Encode encode) {
  HttpResponse r;
  encode(r.body);
  return r;
}

HttpResponse error_response(unsigned status, std::string_view message) {
  HttpResponse r;
  r.status = status;
  protocol::encode_api_error(message, r.body);
  return r;
}

HttpResponse error_response(const Status& st) {
  return error_response(http_status(st.code()), st.message());
}

HttpResponse method_not_allowed(std::string allow) {
  HttpResponse r = error_response(405, "method not allowed (allowed: " + allow + ")");
  r.allow = std::move(allow);
  return r;
}

std::vector<std::string_view> split_path(std::string_view path) {
  std::vector<std::string_view> parts;
  while (!path.empty()) {
    if (path.front() == '/') {
      path.remove_prefix(1);
      continue;
    }
    const std::size_t slash = path.find('/');
    parts.push_back(path.substr(0, slash));
    if (slash == std::string_view::npos) break;
    path.remove_prefix(slash);
  }
  return parts;
}

// A path segment with %XX decoded (a malformed escape is kept as is).
std::string percent_decoded(std::string_view s) {
  auto hex = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && hex(s[i + 1]) >= 0 && hex(s[i + 2]) >= 0) {
      out.push_back(static_cast<char>(hex(s[i + 1]) * 16 + hex(s[i + 2])));
      i += 2;
    } else {
      out.push_back(s[i]);
    }
  }
  return out;
}

// Runs `command(Subject&) -> HttpResponse` on the subject's strand.
template <class Command>
void on_strand(const std::shared_ptr<Subject>& s, Respond respond, Command command) {
  asio::post(s->strand(),
             [s, respond = std::move(respond), command = std::move(command)]() mutable {
               if (s->removed())
                 return respond(error_response(404, "subject '" + s->name() + "' was deleted"));
               respond(command(*s));
             });
}

HttpResponse report(const Subject& s) {
  std::string calibration;
  const protocol::SubjectReport r = s.report(calibration);
  return encoded([&](std::string& out) { protocol::encode_subject(r, out); });
}

HttpResponse targets_response(const Subject& s) { return body_response(*s.targets_message()); }

// The biofeedback routes (docs/protocol.md): .../targets (GET, PUT all, POST one),
// .../targets/{target} (PUT one, DELETE), .../smoothing and .../gaps (GET, PUT).
template <class Lookup, class Create>
void handle_biofeedback(const HttpRequest& req, const std::vector<std::string_view>& rest,
                        Respond& respond, Lookup lookup, Create create) {
  const std::string& m = req.method;
  const std::string_view what = rest[0];
  if (what == "targets" && rest.size() == 1) {
    if (m == "GET") {
      if (auto s = lookup()) on_strand(s, std::move(respond), targets_response);
      return;
    }
    if (m != "PUT" && m != "POST") return respond(method_not_allowed("GET, PUT, POST"));
    if (m == "PUT") {
      auto targets = protocol::decode_targets_body(req.body);
      if (!targets.ok()) return respond(error_response(targets.status()));
      auto s = create();
      if (!s) return;
      return on_strand(s, std::move(respond), [t = std::move(targets.value())](Subject& subj) {
        const Status st = subj.set_targets(t);
        return st.ok() ? targets_response(subj) : error_response(st);
      });
    }
    auto target = protocol::decode_target_body(req.body);
    if (!target.ok()) return respond(error_response(target.status()));
    auto s = create();
    if (!s) return;
    return on_strand(s, std::move(respond), [t = std::move(target.value())](Subject& subj) {
      const Status st = subj.add_target(t);
      return st.ok() ? targets_response(subj) : error_response(st);
    });
  }
  if (what == "targets" && rest.size() == 2) {
    const std::string name = percent_decoded(rest[1]);
    if (m == "DELETE") {
      auto s = lookup();
      if (!s) return;
      return on_strand(s, std::move(respond), [name](Subject& subj) {
        const Status st = subj.remove_target(name);
        return st.ok() ? targets_response(subj) : error_response(st);
      });
    }
    if (m != "PUT") return respond(method_not_allowed("PUT, DELETE"));
    auto target = protocol::decode_target_body(req.body, name);
    if (!target.ok()) return respond(error_response(target.status()));
    auto s = create();
    if (!s) return;
    return on_strand(s, std::move(respond), [t = std::move(target.value())](Subject& subj) {
      const Status st = subj.put_target(t);
      return st.ok() ? targets_response(subj) : error_response(st);
    });
  }
  if ((what == "smoothing" || what == "gaps") && rest.size() == 1) {
    const bool smoothing = what == "smoothing";
    auto answer = [smoothing](const Subject& subj) {
      return encoded([&](std::string& out) {
        if (smoothing) {
          protocol::encode_smoothing(subj.name(), subj.smoothing(), out);
        } else {
          protocol::encode_gaps(subj.name(), subj.gaps(), out);
        }
      });
    };
    if (m == "GET") {
      if (auto s = lookup()) on_strand(s, std::move(respond), answer);
      return;
    }
    if (m != "PUT") return respond(method_not_allowed("GET, PUT"));
    // Checked here, decoded again on the strand: a partial update of the current settings.
    const Status checked = smoothing ? protocol::decode_smoothing_body(req.body, {}).status()
                                     : protocol::decode_gaps_body(req.body, {}).status();
    if (!checked.ok()) return respond(error_response(checked));
    auto s = create();
    if (!s) return;
    return on_strand(s, std::move(respond), [smoothing, answer, body = req.body](Subject& subj) {
      Status st;
      if (smoothing) {
        auto c = protocol::decode_smoothing_body(body, subj.smoothing());
        st = c.ok() ? subj.set_smoothing(*c) : c.status();
      } else {
        auto c = protocol::decode_gaps_body(body, subj.gaps());
        st = c.ok() ? subj.set_gaps(*c) : c.status();
      }
      return st.ok() ? answer(subj) : error_response(st);
    });
  }
  respond(error_response(404, "no such path: " + req.target));
}

void handle_subject(Hub& hub, const HttpRequest& req, const std::string& subject,
                    const std::vector<std::string_view>& rest, Respond respond) {
  const std::string& m = req.method;
  auto unknown = [&] { return error_response(404, "unknown subject '" + subject + "'"); };
  auto lookup = [&]() -> std::shared_ptr<Subject> {
    auto s = hub.find(subject);
    if (!s) respond(unknown());
    return s;
  };
  auto create = [&]() -> std::shared_ptr<Subject> {
    auto s = hub.get_or_create(subject, "control API");
    if (!s.ok()) {
      respond(error_response(s.status()));
      return nullptr;
    }
    return std::move(s.value());
  };

  if (rest.empty()) {
    if (m == "GET") {
      if (auto s = lookup()) on_strand(s, std::move(respond), report);
    } else if (m == "DELETE") {
      auto done = [subject, respond](const Status& st) {
        respond(st.ok() ? encoded([&](std::string& out) { protocol::encode_deleted(subject, out); })
                        : error_response(st));
      };
      if (!hub.remove(subject, done)) respond(unknown());
    } else {
      respond(method_not_allowed("GET, DELETE"));
    }
    return;
  }

  const std::string_view what = rest[0];
  if ((what == "measurements" || what == "input") && rest.size() == 1) {
    // "input" (an extension) takes the same body; only up_axis and units matter there.
    if (m != "PUT") return respond(method_not_allowed("PUT"));
    auto update = protocol::decode_subject_update(req.body);
    if (!update.ok()) return respond(error_response(update.status()));
    auto s = create();
    if (!s) return;
    on_strand(s, std::move(respond), [u = std::move(update.value())](Subject& subj) {
      const Status st = subj.configure(u);
      return st.ok() ? report(subj) : error_response(st);
    });
    return;
  }
  if (what == "reset" && rest.size() == 1) {
    if (m != "POST") return respond(method_not_allowed("POST"));
    auto s = lookup();
    if (!s) return;
    on_strand(s, std::move(respond), [](Subject& subj) {
      const Status st = subj.reset();
      if (!st.ok()) return error_response(st);
      return encoded([&](std::string& out) {
        protocol::encode_subject_state(subj.name(), subj.state(), out);
      });
    });
    return;
  }
  if (what == "calibration") {
    if (rest.size() == 1) {
      if (m != "GET") return respond(method_not_allowed("GET"));
      auto s = lookup();
      if (!s) return;
      on_strand(s, std::move(respond), [](Subject& subj) {
        if (!subj.locked()) {
          return error_response(404, "subject '" + subj.name() + "' has no locked calibration");
        }
        return body_response(*subj.calibration_message());
      });
      return;
    }
    if (rest.size() == 2 && rest[1] == "start") {
      if (m != "POST") return respond(method_not_allowed("POST"));
      auto s = create();
      if (!s) return;
      on_strand(s, std::move(respond), [](Subject& subj) {
        const Status st = subj.start_calibration();
        if (!st.ok()) return error_response(st);
        return encoded([&](std::string& out) {
          protocol::encode_subject_state(subj.name(), subj.state(), out);
        });
      });
      return;
    }
    if (rest.size() == 2 && rest[1] == "lock") {
      if (m != "POST") return respond(method_not_allowed("POST"));
      auto force = protocol::decode_lock_request(req.body);
      if (!force.ok()) return respond(error_response(force.status()));
      auto s = lookup();
      if (!s) return;
      on_strand(s, std::move(respond), [force = *force](Subject& subj) {
        const Status st = subj.lock(force);
        return st.ok() ? body_response(*subj.calibration_message()) : error_response(st);
      });
      return;
    }
  }
  if (what == "targets" || what == "smoothing" || what == "gaps") {
    return handle_biofeedback(req, rest, respond, lookup, create);
  }
  respond(error_response(404, "no such path: " + req.target));
}

// The site's view (NATS leases) over this server's: who serves each subject, and the
// subjects only other servers have.
void merge_site(std::vector<protocol::SubjectSummary> site,
                std::vector<protocol::SubjectSummary>& list) {
  for (auto& remote : site) {
    auto it = std::find_if(list.begin(), list.end(),
                           [&](const auto& s) { return s.name == remote.name; });
    if (it != list.end()) {
      it->server = std::move(remote.server);
    } else {
      list.push_back(std::move(remote));
    }
  }
  std::sort(list.begin(), list.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
}

}  // namespace

void handle_http(Hub& hub, const HttpRequest& req, Respond respond) {
  hub.metrics().control_requests.fetch_add(1, std::memory_order_relaxed);
  Respond counted = [&hub, respond = std::move(respond)](HttpResponse r) {
    if (r.status >= 400) hub.metrics().control_errors.fetch_add(1, std::memory_order_relaxed);
    respond(std::move(r));
  };
  std::string_view path = req.target;
  if (const auto q = path.find('?'); q != std::string_view::npos) path = path.substr(0, q);
  const std::vector<std::string_view> parts = split_path(path);

  if (parts.size() >= 1 && parts[0] == "api") {
    if (parts.size() >= 2 && parts[1] == "subjects") {
      if (parts.size() == 2) {
        if (req.method != "GET") return counted(method_not_allowed("GET"));
        std::vector<protocol::SubjectSummary> list;
        for (const auto& s : hub.subjects()) list.push_back({s->name(), s->state(), {}});
        if (const auto& site = hub.site_directory()) merge_site(site(), list);
        return counted(
            encoded([&](std::string& out) { protocol::encode_subject_list(list, out); }));
      }
      const std::string subject = percent_decoded(parts[2]);
      if (!protocol::valid_subject_name(subject)) {
        return counted(error_response(400, "bad subject name '" + subject.substr(0, 80) +
                                               "' (expected [A-Za-z0-9_.-]{1,64})"));
      }
      const std::vector<std::string_view> rest(parts.begin() + 3, parts.end());
      return handle_subject(hub, req, subject, rest, std::move(counted));
    }
    return counted(error_response(404, "no such path: " + std::string(path)));
  }
  if (path == "/health") {
    if (req.method != "GET" && req.method != "HEAD") return counted(method_not_allowed("GET"));
    return counted(
        encoded([&](std::string& out) { protocol::encode_health(hub.subjects().size(), out); }));
  }
  if (path == "/metrics") {
    if (req.method != "GET" && req.method != "HEAD") return counted(method_not_allowed("GET"));
    HttpResponse r;
    r.content_type = "text/plain; version=0.0.4; charset=utf-8";
    render_metrics(hub, hub.metrics(), r.body);
    return counted(std::move(r));
  }
  const std::string_view asset_path = (path == "/" || path.empty()) ? "/index.html" : path;
  for (const auto& a : web::assets()) {
    if (a.path == asset_path) {
      if (req.method != "GET" && req.method != "HEAD") return counted(method_not_allowed("GET"));
      HttpResponse r;
      r.content_type = std::string(a.content_type);
      r.body = std::string(a.body);
      return counted(std::move(r));
    }
  }
  counted(error_response(404, "no such path: " + std::string(path)));
}

}  // namespace pigstream::server
