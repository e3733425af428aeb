// The HTTP Web API on the hub's port (Boost.Beast): status, nodes,
// configuration, start/stop, a Server-Sent Events stream of decimated
// orientations for the web page, and static files from the web folder.
// Requests that change the hub need "Authorization: Bearer <token>".
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <deque>
#include <fstream>
#include <sstream>

#include "server_impl.hpp"

namespace mimu::hub {

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
using nlohmann::json;

constexpr std::size_t kMaxBody = 64 * 1024;
constexpr std::size_t kSseQueue = 64;

std::string mime_type(const std::filesystem::path& p) {
  const std::string e = p.extension().string();
  if (e == ".html" || e == ".htm") return "text/html; charset=utf-8";
  if (e == ".js" || e == ".mjs") return "text/javascript";
  if (e == ".css") return "text/css";
  if (e == ".json") return "application/json";
  if (e == ".svg") return "image/svg+xml";
  if (e == ".png") return "image/png";
  if (e == ".wasm") return "application/wasm";
  return "application/octet-stream";
}

class HttpSession : public FrameConsumer,
                    public Closable,
                    public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(Server::Impl& srv, tcp::socket s, const std::string& prefix)
      : srv_(srv), socket_(std::move(s)), timer_(srv.io) {
    auto b = buffer_.prepare(prefix.size());
    std::memcpy(b.data(), prefix.data(), prefix.size());
    buffer_.commit(prefix.size());
  }

  void start() {
    srv_.track(shared_from_this());
    read();
  }

  void close_now() override {
    if (closed_) return;
    closed_ = true;
    {
      std::lock_guard lock(mu_);
      shut_ = true;
    }
    if (streaming_) srv_.pipeline.remove_consumer(this);
    boost::system::error_code ec;
    timer_.cancel();
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

  // Server-Sent Events: one orientation event per `decimation` frames.
  void offer(const FrameEvent& ev) override {
    std::lock_guard lock(mu_);
    if (shut_ || ev.frame->tick % sse_decimation_ != 0) return;
    sse_frames_.push_back(ev.frame);
    if (sse_frames_.size() > kSseQueue) sse_frames_.pop_front();
    if (!sse_posted_) {
      sse_posted_ = true;
      asio::post(socket_.get_executor(), [self = shared_from_this()] { self->sse_pump(); });
    }
  }

 private:
  void read() {
    parser_.emplace();
    parser_->body_limit(kMaxBody);
    parser_->header_limit(16 * 1024);
    arm_timer(30.0);
    http::async_read(socket_, buffer_, *parser_,
                     [self = shared_from_this()](beast::error_code ec, std::size_t) {
                       self->timer_.cancel();
                       if (ec == http::error::end_of_stream) return self->close_now();
                       if (ec) {
                         // Malformed or oversized: say so, then close.
                         ++self->srv_.protocol_errors;
                         return self->reply_and_close(http::status::bad_request,
                                                      json{{"ok", false}, {"error", ec.message()}});
                       }
                       self->route(self->parser_->release());
                     });
  }

  void arm_timer(double s) {
    timer_.expires_after(std::chrono::milliseconds(static_cast<int>(s * 1000)));
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->close_now();
    });
  }

  bool authorized(const http::request<http::string_body>& req) const {
    const auto it = req.find(http::field::authorization);
    if (it == req.end()) return false;
    const std::string v(it->value());
    return v.rfind("Bearer ", 0) == 0 && srv_.control.check_token(v.substr(7));
  }

  json control(const std::string& op, json body, bool auth) {
    proto::Request r;
    r.op = op;
    body["op"] = op;
    r.body = std::move(body);
    return srv_.control.handle(r, auth);
  }

  void route(http::request<http::string_body> req) {
    ++srv_.http_requests;
    keep_alive_ = req.keep_alive();
    const std::string target(req.target());
    const std::string path = target.substr(0, target.find('?'));
    const bool auth = authorized(req);
    const auto method = req.method();
    json body = json::object();
    if (method == http::verb::post || method == http::verb::put) {
      if (!req.body().empty()) {
        body = json::parse(req.body(), nullptr, false);
        if (body.is_discarded() || !body.is_object())
          return reply_and_close(http::status::bad_request,
                                 {{"ok", false}, {"error", "the body must be a JSON object"}});
      }
    }
    if (method == http::verb::get && path == "/api/status")
      return reply(control("status", {}, auth));
    if (method == http::verb::get && path == "/api/nodes")
      return reply(control("list_nodes", {}, auth));
    if (method == http::verb::get && path == "/api/config") {
      const json s = control("status", {}, auth);
      return reply({{"ok", true},
                    {"rate_hz", s["rate_hz"]},
                    {"rates", s["rates"]},
                    {"filter", s["filter"]},
                    {"filters", s["filters"]},
                    {"running", s["running"]}});
    }
    if ((method == http::verb::put || method == http::verb::post) && path == "/api/config") {
      json out = {{"ok", true}};
      for (const char* k : {"rate", "filter"})
        if (body.contains(k)) {
          const json r =
              control(std::string(k) == "rate" ? "set_rate" : "set_filter", {{k, body[k]}}, auth);
          if (!r.value("ok", false)) return reply(r);
          out[k] = body[k];
        }
      return reply(out);
    }
    if (method == http::verb::post && (path == "/api/start" || path == "/api/stop"))
      return reply(control(path.substr(5), {}, auth));
    if (method == http::verb::post && path == "/api/record/start")
      return reply(control("record_start", body, auth));
    if (method == http::verb::post && path == "/api/record/stop")
      return reply(control("record_stop", {}, auth));
    if (method == http::verb::get && path == "/api/stream") return start_stream(target);
    if (method == http::verb::get && !srv_.opt.web_dir.empty()) return serve_file(path);
    reply({{"ok", false}, {"error", "no such resource: " + path.substr(0, 128)}},
          http::status::not_found);
  }

  void reply(const json& j, http::status st = http::status::ok) {
    http::status code = st;
    if (st == http::status::ok && !j.value("ok", true)) {
      const std::string e = j.value("error", "");
      code = e.find("token") != std::string::npos ? http::status::unauthorized
                                                  : http::status::bad_request;
    }
    send(code, j.dump(), "application/json", false);
  }
  void reply_and_close(http::status st, const json& j) {
    send(st, j.dump(), "application/json", true);
  }

  void send(http::status st, std::string body, const std::string& type, bool close) {
    auto res = std::make_shared<http::response<http::string_body>>(st, 11);
    res->set(http::field::server, "mimu-hub");
    res->set(http::field::content_type, type);
    res->keep_alive(keep_alive_ && !close);
    res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(socket_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                        if (ec || !res->keep_alive()) return self->close_now();
                        self->read();
                      });
  }

  void serve_file(const std::string& path) {
    std::string rel = path == "/" ? "index.html" : path.substr(1);
    if (rel.find("..") != std::string::npos || rel.find('\\') != std::string::npos || rel.empty())
      return reply({{"ok", false}, {"error", "bad path"}}, http::status::bad_request);
    const auto file = srv_.opt.web_dir / rel;
    std::ifstream in(file, std::ios::binary);
    if (!in || std::filesystem::is_directory(file))
      return reply({{"ok", false}, {"error", "no such file: " + rel.substr(0, 128)}},
                   http::status::not_found);
    std::ostringstream ss;
    ss << in.rdbuf();
    send(http::status::ok, ss.str(), mime_type(file), false);
  }

  // GET /api/stream[?hz=N]: text/event-stream of {"tick","time_ns","nodes":[[w,x,y,z],...],
  // "imu":[[gx,gy,gz,ax,ay,az,mx,my,mz],...],"flags":[bits,...]}.
  void start_stream(const std::string& target) {
    double hz = 25;
    if (const auto q = target.find("hz="); q != std::string::npos) {
      try {
        hz = std::stod(target.substr(q + 3));
      } catch (...) {
        hz = 25;
      }
    }
    hz = std::clamp(hz, 1.0, 100.0);
    const double rate = std::max(1.0, srv_.pipeline.status().rate_hz);
    sse_decimation_ = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(rate / hz));
    streaming_ = true;
    sse_out_ =
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\n"
        "Connection: close\r\nAccess-Control-Allow-Origin: *\r\n\r\n";
    srv_.pipeline.add_consumer(shared_from_this());
    sse_pump();
  }

  void sse_pump() {
    if (closed_ || sse_writing_) return;
    std::deque<std::shared_ptr<const Frame>> frames;
    {
      std::lock_guard lock(mu_);
      sse_posted_ = false;
      frames.swap(sse_frames_);
    }
    for (const auto& f : frames) {
      // nodes: [w,x,y,z] sensor to ENU; imu: calibrated gyro (rad/s), accel
      // (m/s^2), mag (uT); flags: the filter's fusion::SampleFlag bits.
      json nodes = json::array(), imu = json::array(), flags = json::array();
      for (const auto& n : f->nodes) {
        nodes.push_back({n.quat[0], n.quat[1], n.quat[2], n.quat[3]});
        imu.push_back({n.gyr[0], n.gyr[1], n.gyr[2], n.acc[0], n.acc[1], n.acc[2], n.mag[0],
                       n.mag[1], n.mag[2]});
        flags.push_back(n.filter_flags);
      }
      sse_out_ += "data: " +
                  json{{"tick", f->tick},
                       {"time_ns", f->time_ns},
                       {"nodes", nodes},
                       {"imu", imu},
                       {"flags", flags}}
                      .dump() +
                  "\n\n";
    }
    if (sse_out_.empty()) return;
    sse_wbuf_.swap(sse_out_);
    sse_out_.clear();
    sse_writing_ = true;
    asio::async_write(socket_, asio::buffer(sse_wbuf_),
                      [self = shared_from_this()](beast::error_code ec, std::size_t) {
                        self->sse_writing_ = false;
                        self->sse_wbuf_.clear();
                        if (ec) return self->close_now();
                        self->sse_pump();
                      });
  }

  Server::Impl& srv_;
  tcp::socket socket_;
  asio::steady_timer timer_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  bool keep_alive_ = false, closed_ = false, streaming_ = false, sse_writing_ = false;
  std::string sse_out_, sse_wbuf_;

  std::mutex mu_;
  std::deque<std::shared_ptr<const Frame>> sse_frames_;
  std::uint64_t sse_decimation_ = 40;
  bool sse_posted_ = false, shut_ = false;
};

}  // namespace

void start_http_session(Server::Impl& srv, tcp::socket socket, std::string prefix) {
  std::make_shared<HttpSession>(srv, std::move(socket), prefix)->start();
}

}  // namespace mimu::hub
