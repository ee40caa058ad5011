// pigstream's streams on NATS for the clients (docs/clients.md, docs/scaling.md), built
// only with NATS support (PIGSTREAM_HAVE_NATS): a Subscriber reading one subject's
// kinematics and calibrations (and markers) from NATS, live or from the start of the
// JetStream recording, and a take of recorded marker frames for pigstream-replay.
// One owner thread each; libnats reconnects by itself.
#pragma once

#include "pigstream/clients/subscriber.hpp"
#include "pigstream/clients/take.hpp"

#include <string>

namespace pigstream::clients {

// The JetStream stream the server records into (--nats-record).
inline constexpr const char* kNatsRecordStream = "PIGSTREAM";

struct NatsSource {
  std::string url;      // nats://HOST:PORT
  std::string subject;  // a pigstream subject name
};
// "nats://HOST:PORT/SUBJECT" -> its parts; InvalidArgument otherwise.
core::Result<NatsSource> parse_nats_source(std::string_view text);

// Reads pigstream.<subject>.{kinematics,calibration} (and .markers with `markers`) as
// lines; `from_start`: everything the recording stream still has first, then live.
core::Result<std::unique_ptr<Subscriber>> connect_nats_subscriber(const NatsSource& source,
                                                                  bool markers, bool from_start);

// Every marker frame of the subject in the recording stream, as load_take reads a JSON
// Lines file. NotFound when the stream holds none.
core::Result<Take> load_nats_take(const NatsSource& source, const protocol::LabelMap& map,
                                  double default_rate_hz = 100.0);

}  // namespace pigstream::clients
