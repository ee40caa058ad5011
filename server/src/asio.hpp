// The one Asio include of server/ (Boost 1.74 Asio under C++20 needs <utility> first).
#pragma once

#include <utility>

#include <boost/asio.hpp>

namespace pigstream::server {
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using udp = asio::ip::udp;
using Clock = std::chrono::steady_clock;

// Concrete executor types everywhere on the frame path: an any_io_executor that wraps a
// strand does not fit its small buffer and would allocate on every operation.
using Strand = asio::strand<asio::io_context::executor_type>;
using StrandSocket = asio::basic_stream_socket<tcp, Strand>;
using StrandUdpSocket = asio::basic_datagram_socket<udp, Strand>;
using StrandAcceptor = asio::basic_socket_acceptor<tcp, Strand>;
using StrandTimer = asio::basic_waitable_timer<Clock, asio::wait_traits<Clock>, Strand>;
}  // namespace pigstream::server
