// The StateStores used with --nats: every save and remove goes to the local store
// (--state-dir or none) and is also queued for one of the site's key-value buckets
// (JetStream, written by NatsNode's worker without blocking the caller): the locked
// calibrations ("pigstream_calibrations") and the biofeedback settings
// ("pigstream_biofeedback"), one store each. Only the latest change per subject is queued.
// Thread safety: as StateStore; take_pending() is thread-safe.
#pragma once

#include "state_store.hpp"

#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

namespace pigstream::server {

class NatsSiteStore final : public StateStore {
 public:
  explicit NatsSiteStore(std::unique_ptr<StateStore> local) : local_(std::move(local)) {}
  core::Status save(std::string_view subject, std::string_view bytes) override;
  core::Status remove(std::string_view subject) override;
  std::vector<Record> load_all() override { return local_->load_all(); }

  // subject -> its record's bytes, nullopt: removed. Empties the queue.
  std::map<std::string, std::optional<std::string>> take_pending();

 private:
  std::unique_ptr<StateStore> local_;
  std::mutex mu_;
  std::map<std::string, std::optional<std::string>> pending_;
};

}  // namespace pigstream::server
