// The StateStore used with --nats: every save and remove goes to the local store (--state-dir
// or none) and is also queued for the site's calibration bucket (JetStream key-value
// "pigstream_calibrations"), which NatsNode's worker writes without blocking the caller.
// Only the latest change per subject is kept in the queue.
// Thread safety: as StateStore; take_pending() is thread-safe.
#pragma once

#include "state_store.hpp"

#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

namespace pigstream::server {

class NatsCalibrationStore final : public StateStore {
 public:
  explicit NatsCalibrationStore(std::unique_ptr<StateStore> local) : local_(std::move(local)) {}
  core::Status save(std::string_view subject, std::string_view bytes) override;
  core::Status remove(std::string_view subject) override;
  std::vector<Record> load_all() override { return local_->load_all(); }

  // subject -> its calibration state bytes, nullopt: removed. Empties the queue.
  std::map<std::string, std::optional<std::string>> take_pending();

 private:
  std::unique_ptr<StateStore> local_;
  std::mutex mu_;
  std::map<std::string, std::optional<std::string>> pending_;
};

}  // namespace pigstream::server
