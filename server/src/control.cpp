#include "control.hpp"

#include "hub.hpp"

#include "web_assets.hpp"

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include <vector>

namespace pigstream::server {

namespace {

using nlohmann::json;

HttpResponse json_response(unsigned status, const json& body) {
  HttpResponse r;
  r.status = status;
  r.body = protocol::shortest_json(body.dump());  // 50, not 50.0
  return r;
}

HttpResponse error_response(unsigned status, std::string message) {
  return json_response(status, json{{"error", std::move(message)}});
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

json policy_json(const core::HeadOffsetPolicy& p) {
  switch (p.mode) {
    case core::HeadOffsetPolicy::Mode::Off:
      return "off";
    case core::HeadOffsetPolicy::Mode::Auto:
      return "auto";
    case core::HeadOffsetPolicy::Mode::Given:
      return p.given_rad;
  }
  return nullptr;
}

json measurements_json(const core::Measurements& m) {
  json out = json::object();
  for (std::size_t i = 0; i < core::kMeasureCount; ++i) {
    const auto which = static_cast<core::Measure>(i);
    const auto v = m.get(which);
    out[std::string(core::name(which))] = v ? json(*v) : json(nullptr);  // absent: null
  }
  out["MarkerDiameter"] = m.marker_diameter();
  return out;
}

json limits_json(const core::CalibrationLimits& l) {
  std::string text;
  protocol::encode_limits(l, text);
  return json::parse(text);
}

json input_json(const core::InputConvention& c) {
  return json{{"up_axis", c.up == core::UpAxis::Y ? "Y" : "Z"},
              {"units", c.units == core::Units::Metres ? "m" : "mm"}};
}

// Strand of `s`.
json subject_json(Hub& hub, Subject& s) {
  const core::SubjectConfig& cfg = s.pipeline.config();
  const core::PipelineCounters& c = s.pipeline.counters();
  json occlusions = json::object();
  for (std::size_t i = 0; i < core::kMarkerCount; ++i) {
    occlusions[std::string(core::name(static_cast<core::Marker>(i)))] = c.occlusions[i];
  }
  json calibration = nullptr;
  if (s.pipeline.calibration()) calibration = json::parse(*hub.calibration_message(s));
  const auto progression = s.pipeline.progression();
  return json{
      {"name", s.name},
      {"state", core::name(s.pipeline.state())},
      {"measurements", measurements_json(cfg.measurements)},
      {"HeadOffsetPolicy", policy_json(cfg.head_offset)},
      {"ProgressionPolicy", core::name(cfg.progression)},
      {"CalibrationLimits", limits_json(cfg.limits)},
      {"progression", progression ? json(core::name(*progression)) : json(nullptr)},
      {"input", input_json(s.input ? *s.input : hub.options().input)},
      {"calibration", calibration},
      {"counters",
       {{"frames_in", c.frames_in},
        {"frames_processed", c.frames_processed},
        {"late", c.late},
        {"lost", c.lost},
        {"sequences", c.sequences},
        {"invalid", s.invalid.load()},
        {"frames_out", s.frames_out.load()},
        {"occlusions", occlusions}}},
  };
}

// Parses an optional JSON object body; nullopt + error response when malformed.
std::optional<json> object_body(const std::string& body, bool allow_empty, HttpResponse& err) {
  if (body.find_first_not_of(" \t\r\n") == std::string::npos) {
    if (allow_empty) return json::object();
    err = error_response(400, "a JSON object body is required");
    return std::nullopt;
  }
  json j = json::parse(body, nullptr, false);
  if (j.is_discarded()) {
    err = error_response(400, "body is not valid JSON");
    return std::nullopt;
  }
  if (!j.is_object()) {
    err = error_response(400, "body must be a JSON object");
    return std::nullopt;
  }
  return j;
}

HttpResponse method_not_allowed(std::string allow) {
  HttpResponse r = error_response(405, "method not allowed (allowed: " + allow + ")");
  r.allow = std::move(allow);
  return r;
}

// Runs `fn(Subject&) -> HttpResponse` on the subject's strand.
template <class Fn>
void on_strand(const std::shared_ptr<Subject>& s, Respond respond, Fn fn) {
  asio::post(s->strand, [s, respond = std::move(respond), fn = std::move(fn)]() mutable {
    if (s->removed.load()) {
      respond(error_response(404, "subject '" + s->name + "' was deleted"));
      return;
    }
    respond(fn(*s));
  });
}

void handle_subject(Hub& hub, const HttpRequest& req, std::string_view name,
                    const std::vector<std::string_view>& rest, Respond respond) {
  const std::string& m = req.method;
  const std::string subject(name);
  auto lookup = [&]() -> std::shared_ptr<Subject> {
    auto s = hub.find(name);
    if (!s) respond(error_response(404, "unknown subject '" + subject + "'"));
    return s;
  };
  auto create = [&](std::string_view why) -> std::shared_ptr<Subject> {
    auto s = hub.get_or_create(name, why);
    if (!s.ok()) {
      respond(error_response(409, s.status().message()));
      return nullptr;
    }
    return std::move(s.value());
  };

  if (rest.empty()) {
    if (m == "GET") {
      if (auto s = lookup()) {
        on_strand(s, std::move(respond),
                  [&hub](Subject& subj) { return json_response(200, subject_json(hub, subj)); });
      }
    } else if (m == "DELETE") {
      if (hub.remove(name)) {
        respond(json_response(200, json{{"deleted", subject}}));
      } else {
        respond(error_response(404, "unknown subject '" + subject + "'"));
      }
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
    if (!update.ok()) return respond(error_response(400, update.status().message()));
    auto s = create("control API");
    if (!s) return;
    on_strand(s, std::move(respond), [&hub, u = std::move(update.value())](Subject& subj) {
      core::SubjectConfig cfg = subj.pipeline.config();
      u.apply(cfg);
      subj.pipeline.configure(cfg);
      if (u.up_axis || u.units) {
        core::InputConvention in = subj.input ? *subj.input : hub.options().input;
        u.apply(in);
        subj.input = in;
      }
      spdlog::info(
          "subject {}: measurements and policies set (head offset {}, progression {}, input {})",
          subj.name, protocol::shortest_json(policy_json(cfg.head_offset).dump()),
          core::name(cfg.progression),
          input_json(subj.input ? *subj.input : hub.options().input).dump());
      return json_response(200, subject_json(hub, subj));
    });
    return;
  }
  if (what == "reset" && rest.size() == 1) {
    if (m != "POST") return respond(method_not_allowed("POST"));
    auto s = lookup();
    if (!s) return;
    on_strand(s, std::move(respond), [&hub](Subject& subj) {
      subj.pipeline.reset();
      hub.mirror_state(subj);
      hub.forget_state(subj.name);
      hub.announce_calibration(subj);
      spdlog::info("subject {}: reset (uncalibrated)", subj.name);
      return json_response(200, json{{"subject", subj.name}, {"state", "uncalibrated"}});
    });
    return;
  }
  if (what == "calibration") {
    if (rest.size() == 1) {
      if (m != "GET") return respond(method_not_allowed("GET"));
      auto s = lookup();
      if (!s) return;
      on_strand(s, std::move(respond), [&hub](Subject& subj) {
        if (!subj.pipeline.calibration()) {
          return error_response(404, "subject '" + subj.name + "' has no locked calibration");
        }
        HttpResponse r;
        r.body = *hub.calibration_message(subj);
        return r;
      });
      return;
    }
    if (rest.size() == 2 && rest[1] == "start") {
      if (m != "POST") return respond(method_not_allowed("POST"));
      auto s = create("control API");
      if (!s) return;
      on_strand(s, std::move(respond), [&hub](Subject& subj) {
        subj.pipeline.start_calibration();
        hub.mirror_state(subj);
        spdlog::info("subject {}: calibration started", subj.name);
        return json_response(200, json{{"subject", subj.name}, {"state", "calibrating"}});
      });
      return;
    }
    if (rest.size() == 2 && rest[1] == "lock") {
      if (m != "POST") return respond(method_not_allowed("POST"));
      HttpResponse err;
      auto body = object_body(req.body, true, err);
      if (!body) return respond(err);
      bool force = false;
      for (const auto& [key, value] : body->items()) {
        if (key == "force" && value.is_boolean()) {
          force = value.get<bool>();
        } else if (key == "force") {
          return respond(error_response(400, "force must be true or false"));
        } else {
          return respond(error_response(400, "unknown field '" + key + "'"));
        }
      }
      auto s = lookup();
      if (!s) return;
      on_strand(s, std::move(respond), [&hub, force](Subject& subj) {
        if (subj.pipeline.state() != core::State::Calibrating) {
          return error_response(409, "subject '" + subj.name +
                                         "' is not calibrating (POST .../calibration/start first)");
        }
        auto locked = subj.pipeline.lock(force);
        if (!locked.ok()) {
          spdlog::warn("subject {}: lock refused: {}", subj.name, locked.status().message());
          return error_response(409, "lock refused: " + locked.status().message());
        }
        hub.mirror_state(subj);
        spdlog::info(
            "subject {}: calibration locked ({} frames{}), progression {}", subj.name,
            locked->frames_used, force ? ", forced" : "",
            subj.pipeline.progression() ? core::name(*subj.pipeline.progression()) : "none");
        const core::Status saved = hub.persist(subj);
        hub.announce_calibration(subj);
        if (!saved.ok()) {
          spdlog::error("subject {}: {}", subj.name, saved.message());
          return error_response(500, "calibration locked but not saved: " + saved.message());
        }
        HttpResponse r;
        r.body = *hub.calibration_message(subj);
        return r;
      });
      return;
    }
  }
  respond(error_response(404, "no such path: " + req.target));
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
        json list = json::array();
        for (const auto& s : hub.subjects()) {
          list.push_back(json{{"name", s->name}, {"state", core::name(s->current_state())}});
        }
        return counted(json_response(200, json{{"subjects", list}}));
      }
      if (!protocol::valid_subject_name(parts[2])) {
        return counted(error_response(400, "bad subject name '" +
                                               std::string(parts[2].substr(0, 80)) +
                                               "' (expected [A-Za-z0-9_.-]{1,64})"));
      }
      const std::vector<std::string_view> rest(parts.begin() + 3, parts.end());
      return handle_subject(hub, req, parts[2], rest, std::move(counted));
    }
    return counted(error_response(404, "no such path: " + std::string(path)));
  }
  if (path == "/health") {
    if (req.method != "GET" && req.method != "HEAD") return counted(method_not_allowed("GET"));
    return counted(json_response(200, json{{"status", "ok"},
                                           {"subjects", hub.subjects().size()},
                                           {"v", protocol::kProtocolVersion}}));
  }
  if (path == "/metrics") {
    if (req.method != "GET" && req.method != "HEAD") return counted(method_not_allowed("GET"));
    HttpResponse r;
    r.content_type = "text/plain; version=0.0.4; charset=utf-8";
    hub.render_metrics(r.body);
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
