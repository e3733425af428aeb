// The hub's TCP server: one port serving the binary protocol
// (docs/protocol.md) and the HTTP Web API, told apart by the first bytes of
// a connection (an HTTP method, or a little-endian length whose top byte is
// 0). Many clients at once; each has its own bounded queue of frames, so a
// slow client loses its own oldest frames (counted) and nothing else.
// Listens on 127.0.0.1 unless told otherwise.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace mimu::hub {

class HubControl;
class Pipeline;

struct ServerOptions {
  std::string address = "127.0.0.1";
  std::uint16_t port = 7878;              // 0: an ephemeral port (see Server::port())
  std::size_t client_queue_frames = 256;  // per connection, then its oldest frames go
  std::size_t max_clients = 64;
  double hello_timeout_s = 10.0;  // a connection that says nothing is closed
  // Connections of every kind (protocol, HTTP, SSE, not yet identified)
  // together; past it a new connection is closed at once.
  std::size_t max_connections = 256;
  // After the hello: a protocol connection without a subscription that sends
  // nothing for this long is closed (0: never); an HTTP connection waiting
  // for its next request likewise.
  double idle_timeout_s = 60.0;
  // Replies a connection has not read yet; past it the hub stops reading its
  // requests until it has read half of them.
  std::size_t max_unsent_bytes = 1 << 20;
  // Host header names the Web API answers besides 127.0.0.1, localhost and
  // [::1] (DNS rebinding); "*" accepts any (behind a proxy that checks it).
  std::vector<std::string> allowed_hosts;
  std::uint64_t max_file_bytes = 32ull << 20;  // a static file larger than this is refused
  int realtime_priority = 0;                   // SCHED_FIFO priority of the I/O thread (0: normal)
  std::filesystem::path web_dir;               // static files under / (empty: none)
  int io_threads = 1;  // one: sessions need no strands (the acquisition has its own thread)
};

class Server {
 public:
  Server(HubControl& control, Pipeline& pipeline, ServerOptions opt);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Binds and starts serving; throws std::runtime_error naming address:port.
  void start();
  /// Closes every connection and joins the I/O threads.
  void stop();
  std::uint16_t port() const;
  /// {"clients": n, "connections_total": n, "frames_dropped": n, "protocol_errors": n}
  nlohmann::json status() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace mimu::hub
