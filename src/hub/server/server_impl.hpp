// Private to the server: what its sessions share.
#pragma once

#include <atomic>
#include <boost/asio.hpp>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "mimu/hub/server/hub_control.hpp"
#include "mimu/hub/server/server.hpp"

namespace mimu::hub {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;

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
  std::atomic<std::uint64_t> connections_total{0}, frames_dropped{0}, protocol_errors{0},
      http_requests{0};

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
void start_protocol_session(Server::Impl& srv, tcp::socket socket, std::string prefix);
/// Starts an HTTP session (the Web API) likewise.
void start_http_session(Server::Impl& srv, tcp::socket socket, std::string prefix);

}  // namespace mimu::hub
