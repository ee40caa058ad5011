// Start-up: every subject's saved biofeedback settings (targets, smoothing, gap filling).
#include "hub.hpp"

#include <spdlog/spdlog.h>

namespace pigstream::server {

void Hub::load_biofeedback_state() {
  if (!options_.biofeedback_store) return;
  for (auto& record : options_.biofeedback_store->load_all()) {
    auto ignored = [&](const std::string& why) {
      spdlog::error("state file {} ignored: {}", record.where, why);
    };
    if (!record.bytes.ok()) {
      ignored(record.bytes.status().message());
      continue;
    }
    std::string subject;
    auto state = protocol::decode_biofeedback_state(*record.bytes, &subject);
    if (!state.ok()) {
      ignored(state.status().message());
      continue;
    }
    auto s = get_or_create(subject, "state dir");
    if (!s.ok()) {
      ignored(s.status().message());
      continue;
    }
    // Before the threads run: the strand is not needed yet.
    if (auto st = (*s)->restore_biofeedback(*state); !st.ok()) {
      ignored(st.message());
      continue;
    }
    spdlog::info("subject {}: biofeedback settings loaded from {} ({} targets)", subject,
                 record.where, state->targets.size());
  }
}

}  // namespace pigstream::server
