// Private to the server: what its sessions share.
#pragma once

#include <array>
#include <atomic>
#include <boost/asio.hpp>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/hub/server/hub_control.hpp"
#include "mimu/hub/server/server.hpp"

namespace mimu::hub {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;

/// One of the server's max_connections places, held by a connection of any
/// kind (not yet told apart, protocol, HTTP, SSE) for as long as it is open.
using ConnectionSlot = std::shared_ptr<void>;

/// One line on stderr: what the server refused or caught.
void server_log(const std::string& line);

/// A connection the server can close when it stops.
class Closable {
 public:
  virtual ~Closable() = default;
  virtual void close_now() = 0;
};

struct Server::Impl {
  Impl(HubControl& c, Pipeline& p, ServerOptions o) : control(c), pipeline(p), opt(std::move(o)) {}

  HubControl& control;
  Pipeline& pipeline;
  ServerOptions opt;
  asio::io_context io;
  std::unique_ptr<tcp::acceptor> acceptor;
  std::vector<std::thread> threads;
  std::atomic<std::uint16_t> bound_port{0};
  std::atomic<bool> stopping{false};

  std::atomic<std::size_t> clients{0};
  // Shared with the slots, which may outlive the server in handlers the
  // stopped I/O context destroys last.
  std::shared_ptr<std::atomic<std::size_t>> open_connections =
      std::make_shared<std::atomic<std::size_t>>(0);
  std::atomic<std::uint64_t> connections_total{0}, frames_dropped{0}, protocol_errors{0},
      http_requests{0}, wrong_tokens{0}, connections_refused{0}, accept_errors{0},
      handler_exceptions{0};
  std::unique_ptr<asio::steady_timer> accept_backoff;
  int accept_delay_ms = 0;

  /// A place for a new connection, or null when max_connections are open.
  ConnectionSlot take_slot() {
    if (open_connections->fetch_add(1) >= opt.max_connections) {
      --*open_connections;
      return nullptr;
    }
    auto counter = open_connections;
    return ConnectionSlot(static_cast<void*>(counter.get()), [counter](void*) { --*counter; });
  }

  /// The Server-Sent Events text of the frames most recently sent to a page,
  /// shared by every stream: an event is encoded (with its body pose) once
  /// per frame, not once per stream. Used on the I/O thread only.
  struct SseEvent {
    std::shared_ptr<const Frame> frame;
    std::shared_ptr<const std::string> text;
  };
  std::array<SseEvent, 8> sse_cache;
  std::size_t sse_cache_next = 0;

  std::mutex sessions_mutex;
  std::vector<std::weak_ptr<Closable>> sessions;
  void track(const std::shared_ptr<Closable>& s) {
    std::lock_guard lock(sessions_mutex);
    std::erase_if(sessions, [](const auto& w) { return w.expired(); });
    sessions.push_back(s);
  }

  void accept();
};

/// Starts the binary-protocol session on an accepted socket whose first
/// bytes (`prefix`) were already read.
void start_protocol_session(Server::Impl& srv, tcp::socket socket, std::string prefix,
                            ConnectionSlot slot);
/// Starts an HTTP session (the Web API) likewise.
void start_http_session(Server::Impl& srv, tcp::socket socket, std::string prefix,
                        ConnectionSlot slot);

}  // namespace mimu::hub
