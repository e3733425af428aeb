#include "mimu/hub/server/server.hpp"

#include <stdexcept>

#include "mimu/hub/acquisition/pipeline.hpp"
#include "server_impl.hpp"

namespace mimu::hub {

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
  Sniffer(Server::Impl& srv, tcp::socket s) : srv_(srv), socket_(std::move(s)), timer_(srv.io) {}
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
                       if (looks_like_http(p))
                         start_http_session(self->srv_, std::move(self->socket_), std::move(p));
                       else
                         start_protocol_session(self->srv_, std::move(self->socket_), std::move(p));
                     });
  }

 private:
  Server::Impl& srv_;
  tcp::socket socket_;
  asio::steady_timer timer_;
  std::array<char, 4> prefix_{};
};

}  // namespace

void Server::Impl::accept() {
  acceptor->async_accept([this](boost::system::error_code ec, tcp::socket s) {
    if (stopping) return;
    if (!ec) {
      s.set_option(tcp::no_delay(true), ec);
      ++connections_total;
      std::make_shared<Sniffer>(*this, std::move(s))->run();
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
      s.io.run();
    });
}

void Server::stop() {
  if (!impl_) return;
  Impl& s = *impl_;
  if (s.stopping.exchange(true)) return;
  const auto close_all = [&s] {
    boost::system::error_code ec;
    if (s.acceptor) s.acceptor->close(ec);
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
          {"address", s.opt.address},
          {"port", s.bound_port.load()}};
}

}  // namespace mimu::hub
