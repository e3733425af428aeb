#include "mimu/hub/server/server.hpp"

#include <algorithm>
#include <cstdio>
#include <stdexcept>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "server_impl.hpp"

namespace mimu::hub {

void server_log(const std::string& line) {
  std::fprintf(stderr, "mimu hub: %s\n", line.c_str());
}

namespace {

bool looks_like_http(const std::string& p) {
  static const char* methods[] = {"GET ", "POST", "PUT ", "HEAD", "DELE", "OPTI", "PATC"};
  for (const char* m : methods)
    if (p.compare(0, 4, m) == 0) return true;
  return false;
}

/// Reads a connection's first 4 bytes to tell the protocols apart; a
/// connection silent for hello_timeout_s is closed.
class Sniffer : public std::enable_shared_from_this<Sniffer> {
 public:
  Sniffer(Server::Impl& srv, tcp::socket s, ConnectionSlot slot)
      : srv_(srv), socket_(std::move(s)), timer_(srv.io), slot_(std::move(slot)) {}
  void run() {
    auto self = shared_from_this();
    timer_.expires_after(
        std::chrono::milliseconds(static_cast<int>(srv_.opt.hello_timeout_s * 1000)));
    timer_.async_wait([self](boost::system::error_code ec) {
      if (!ec) self->socket_.close(ec);
    });
    asio::async_read(socket_, asio::buffer(prefix_),
                     [self](boost::system::error_code ec, std::size_t) {
                       self->timer_.cancel();
                       if (ec) return;
                       std::string p(self->prefix_.data(), self->prefix_.size());
                       try {
                         if (looks_like_http(p))
                           start_http_session(self->srv_, std::move(self->socket_), std::move(p),
                                              std::move(self->slot_));
                         else
                           start_protocol_session(self->srv_, std::move(self->socket_),
                                                  std::move(p), std::move(self->slot_));
                       } catch (const std::exception& e) {
                         ++self->srv_.handler_exceptions;
                         server_log(std::string("starting a session: ") + e.what());
                       }
                     });
  }

 private:
  Server::Impl& srv_;
  tcp::socket socket_;
  asio::steady_timer timer_;
  std::array<char, 4> prefix_{};
  ConnectionSlot slot_;
};

}  // namespace

void Server::Impl::accept() {
  acceptor->async_accept([this](boost::system::error_code ec, tcp::socket s) {
    if (stopping) return;
    if (ec) {
      // Out of file descriptors (EMFILE, ENFILE) or memory: the pending
      // connection stays queued and accept fails again at once. Wait,
      // doubling from 10 ms to 1 s, instead of spinning.
      ++accept_errors;
      accept_delay_ms = std::clamp(accept_delay_ms * 2, 10, 1000);
      if (accept_errors < 10 || accept_errors % 100 == 0)
        server_log("accept: " + ec.message() + "; retrying in " + std::to_string(accept_delay_ms) +
                   " ms");
      if (!accept_backoff) accept_backoff = std::make_unique<asio::steady_timer>(io);
      accept_backoff->expires_after(std::chrono::milliseconds(accept_delay_ms));
      accept_backoff->async_wait([this](boost::system::error_code e) {
        if (!e && !stopping) accept();
      });
      return;
    }
    accept_delay_ms = 0;
    ++connections_total;
    if (ConnectionSlot slot = take_slot()) {
      s.set_option(tcp::no_delay(true), ec);
      std::make_shared<Sniffer>(*this, std::move(s), std::move(slot))->run();
    } else {
      ++connections_refused;
      s.close(ec);  // every place is taken: this one is closed unread
    }
    accept();
  });
}

Server::Server(HubControl& control, Pipeline& pipeline, ServerOptions opt)
    : impl_(std::make_unique<Impl>(control, pipeline, std::move(opt))) {
  // Sessions run their handlers on one I/O thread (no strands needed).
  impl_->opt.io_threads = 1;
}

Server::~Server() {
  stop();
}

void Server::start() {
  Impl& s = *impl_;
  boost::system::error_code ec;
  const auto addr = asio::ip::make_address(s.opt.address, ec);
  const std::string where = s.opt.address + ":" + std::to_string(s.opt.port);
  if (ec) throw std::runtime_error("listen address '" + s.opt.address + "': " + ec.message());
  const tcp::endpoint ep(addr, s.opt.port);
  auto acc = std::make_unique<tcp::acceptor>(s.io);
  acc->open(ep.protocol(), ec);
  if (!ec) acc->set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) acc->bind(ep, ec);
  if (!ec) acc->listen(asio::socket_base::max_listen_connections, ec);
  if (ec) throw std::runtime_error("cannot listen on " + where + ": " + ec.message());
  s.bound_port = acc->local_endpoint().port();
  s.acceptor = std::move(acc);
  s.control.set_server_status([this] { return status(); });
  s.accept();
  for (int i = 0; i < s.opt.io_threads; ++i)
    s.threads.emplace_back([&s] {
      (void)make_thread_realtime(s.opt.realtime_priority);
      // A handler's exception reaches here; the sessions catch their own, so
      // this is the last net: log it and keep serving the other connections.
      for (;;) {
        try {
          s.io.run();
          return;
        } catch (const std::exception& e) {
          ++s.handler_exceptions;
          server_log(std::string("I/O handler: ") + e.what());
        } catch (...) {
          ++s.handler_exceptions;
          server_log("I/O handler: unknown exception");
        }
      }
    });
}

void Server::stop() {
  if (!impl_) return;
  Impl& s = *impl_;
  if (s.stopping.exchange(true)) return;
  const auto close_all = [&s] {
    boost::system::error_code ec;
    if (s.acceptor) s.acceptor->close(ec);
    if (s.accept_backoff) s.accept_backoff->cancel();
    std::vector<std::shared_ptr<Closable>> live;
    {
      std::lock_guard lock(s.sessions_mutex);
      for (auto& w : s.sessions)
        if (auto p = w.lock()) live.push_back(p);
    }
    for (auto& p : live) p->close_now();
  };
  asio::post(s.io, close_all);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  s.io.stop();
  for (auto& th : s.threads)
    if (th.joinable()) th.join();
  s.threads.clear();
  close_all();  // the loop has stopped: what it did not close is closed here
  s.control.set_server_status({});
}

std::uint16_t Server::port() const {
  return impl_->bound_port;
}

nlohmann::json Server::status() const {
  const Impl& s = *impl_;
  return {{"clients", s.clients.load()},
          {"connections_total", s.connections_total.load()},
          {"frames_dropped", s.frames_dropped.load()},
          {"protocol_errors", s.protocol_errors.load()},
          {"http_requests", s.http_requests.load()},
          {"connections_open", s.open_connections->load()},
          {"connections_refused", s.connections_refused.load()},
          {"accept_errors", s.accept_errors.load()},
          {"wrong_tokens", s.wrong_tokens.load()},
          {"handler_exceptions", s.handler_exceptions.load()},
          {"address", s.opt.address},
          {"port", s.bound_port.load()}};
}

}  // namespace mimu::hub
