// The HTTP Web API on the hub's port (Boost.Beast): status, nodes,
// configuration, start/stop, a Server-Sent Events stream of decimated
// orientations for the web page, and static files from the web folder.
// Requests that change the hub need "Authorization: Bearer <token>" (never
// a token in the body or the URL). A browser page elsewhere must not reach
// the API: the Host header must name this machine (DNS rebinding), an
// Origin must be this origin, a body must be application/json (which a
// cross-site form cannot send), and no CORS header is ever sent.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <deque>
#include <optional>

#include "server_impl.hpp"

namespace mimu::hub {

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
using nlohmann::json;

constexpr std::size_t kMaxBody = 64 * 1024;
constexpr std::size_t kSseQueue = 64;
constexpr double kMinSseHz = 1, kMaxSseHz = 100;

// The page's own headers: scripts and connections from this origin only
// (styles may be set inline by the plotting library), never inside another
// site's frame.
constexpr const char* kPageCsp =
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: "
    "blob:; "
    "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'none'; "
    "frame-ancestors 'none'";

std::string_view sv(beast::string_view v) {
  return {v.data(), v.size()};
}

std::string lower(std::string_view s) {
  std::string o(s);
  for (char& c : o) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return o;
}

/// The host name of a Host header value ("name:port", "[v6]:port").
std::string host_name(std::string_view h) {
  if (!h.empty() && h.front() == '[') {
    const auto e = h.find(']');
    return lower(h.substr(0, e == std::string_view::npos ? h.size() : e + 1));
  }
  const auto c = h.rfind(':');
  return lower(c == std::string_view::npos ? h : h.substr(0, c));
}

/// A query parameter of `target` as a finite number; nullopt when absent,
/// an error text when present but not a finite number.
std::optional<double> query_number(std::string_view target, std::string_view key, bool& bad) {
  bad = false;
  const auto q = target.find('?');
  if (q == std::string_view::npos) return std::nullopt;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    const auto amp = rest.find('&');
    const std::string_view kv = rest.substr(0, amp);
    rest = amp == std::string_view::npos ? std::string_view{} : rest.substr(amp + 1);
    const auto eq = kv.find('=');
    if (kv.substr(0, eq) != key) continue;
    const std::string_view v =
        eq == std::string_view::npos ? std::string_view{} : kv.substr(eq + 1);
    double x = 0;
    const auto r = std::from_chars(v.data(), v.data() + v.size(), x);
    if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size() || !std::isfinite(x)) {
      bad = true;
      return std::nullopt;
    }
    return x;
  }
  return std::nullopt;
}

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
  HttpSession(Server::Impl& srv, tcp::socket s, const std::string& prefix, ConnectionSlot slot)
      : srv_(srv), socket_(std::move(s)), timer_(srv.io), slot_(std::move(slot)) {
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
    if (streaming_) {
      srv_.pipeline.remove_consumer(this);
      --srv_.clients;  // a page watching the stream is a client too
    }
    boost::system::error_code ec;
    timer_.cancel();
    if (throttle_) throttle_->cancel();
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    slot_.reset();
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
    // A whole request within 30 s (slow senders hold no place for long);
    // between keep-alive requests the idle timeout.
    arm_timer(requests_ == 0 || srv_.opt.idle_timeout_s <= 0
                  ? 30.0
                  : std::min(30.0, srv_.opt.idle_timeout_s));
    http::async_read(
        socket_, buffer_, *parser_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
          self->timer_.cancel();
          if (self->closed_) return;
          if (ec == http::error::end_of_stream) return self->close_now();
          try {
            if (ec) {
              // Malformed or oversized: say so, then close.
              ++self->srv_.protocol_errors;
              return self->reply_and_close(http::status::bad_request,
                                           json{{"ok", false}, {"error", ec.message()}});
            }
            ++self->requests_;
            self->route(self->parser_->release());
          } catch (const std::exception& e) {
            // A bug or no memory: this connection ends, the hub goes on.
            ++self->srv_.handler_exceptions;
            server_log(std::string("HTTP session: ") + e.what() + "; connection closed");
            self->close_now();
          }
        });
  }

  void arm_timer(double s) {
    timer_.expires_after(std::chrono::milliseconds(static_cast<int>(s * 1000)));
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->close_now();
    });
  }

  enum class Auth { kNone, kGood, kWrong };
  Auth authorization(const http::request<http::string_body>& req) const {
    const auto it = req.find(http::field::authorization);
    if (it == req.end()) return Auth::kNone;
    const std::string v(it->value());
    return v.rfind("Bearer ", 0) == 0 && srv_.control.check_token(v.substr(7)) ? Auth::kGood
                                                                               : Auth::kWrong;
  }

  // The Host header must name this machine or a name the operator allowed:
  // a page that re-binds its own DNS name to 127.0.0.1 sends its own name.
  bool host_allowed(std::string_view host_header) const {
    const std::string h = host_name(host_header);
    if (h == "127.0.0.1" || h == "localhost" || h == "[::1]") return true;
    const std::string& a = srv_.opt.address;
    if (a != "0.0.0.0" && a != "::" && (h == lower(a) || h == "[" + lower(a) + "]")) return true;
    for (const auto& n : srv_.opt.allowed_hosts)
      if (n == "*" || lower(n) == h) return true;
    return false;
  }

  json control(const std::string& op, json body, bool auth) {
    proto::Request r;
    r.op = op;
    body["op"] = op;
    r.body = std::move(body);
    return srv_.control.handle(r, auth);
  }

  void refuse(http::status st, const std::string& why) {
    ++srv_.protocol_errors;
    reply_and_close(st, {{"ok", false}, {"error", why}});
  }

  void route(http::request<http::string_body> req) {
    ++srv_.http_requests;
    keep_alive_ = req.keep_alive();
    const std::string target(req.target());
    if (target.empty() || target[0] != '/')
      return refuse(http::status::bad_request, "the request target must be a path from /");
    const std::string path = target.substr(0, target.find('?'));
    const auto host = req.find(http::field::host);
    if (host == req.end() || !host_allowed(sv(host->value())))
      return refuse(http::status::misdirected_request,
                    "Host '" + proto::safe_text(host == req.end() ? "" : sv(host->value()), 64) +
                        "' is not served here (mimu hub --allow-host NAME adds a name)");
    const bool api = path.rfind("/api/", 0) == 0;
    if (const auto origin = req.find(http::field::origin); api && origin != req.end()) {
      const std::string o = lower(sv(origin->value())), h = lower(sv(host->value()));
      if (o != "http://" + h && o != "https://" + h)
        return refuse(http::status::forbidden,
                      "Origin '" + proto::safe_text(sv(origin->value()), 64) +
                          "' is another site: the Web API answers its own page only");
    }
    const Auth a = authorization(req);
    if (a == Auth::kWrong) {
      // Wrong tokens are answered late, so that guessing costs time.
      ++srv_.wrong_tokens;
      arm_timer(60.0);
      throttle_.emplace(srv_.io);
      throttle_->expires_after(std::chrono::milliseconds(250));
      throttle_->async_wait([self = shared_from_this()](beast::error_code ec) {
        if (ec || self->closed_) return;
        self->reply(json{{"ok", false}, {"error", "wrong token"}});
      });
      return;
    }
    const bool auth = a == Auth::kGood;
    const auto method = req.method();
    json body = json::object();
    if (method == http::verb::post || method == http::verb::put) {
      if (!req.body().empty()) {
        const auto ct = req.find(http::field::content_type);
        if (ct == req.end() || lower(sv(ct->value())).rfind("application/json", 0) != 0)
          return refuse(http::status::unsupported_media_type,
                        "a request body must be sent as Content-Type: application/json");
        body = json::parse(req.body(), nullptr, false);
        if (body.is_discarded() || !body.is_object())
          return reply_and_close(http::status::bad_request,
                                 {{"ok", false}, {"error", "the body must be a JSON object"}});
        // The token comes in the Authorization header only.
        if (body.contains("token"))
          return refuse(http::status::bad_request,
                        "the token goes in the header 'Authorization: Bearer <token>', never "
                        "in the body");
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
      for (const auto& [k, v] : body.items())
        if (k != "rate" && k != "filter" && k != "params")
          return reply({{"ok", false},
                        {"error", "unknown configuration key '" + proto::safe_text(k, 64) +
                                      "' (rate, filter, params)"}},
                       http::status::bad_request);
      if (body.contains("params") && !body.contains("filter"))
        return reply({{"ok", false}, {"error", "'params' needs 'filter' (the filter they tune)"}},
                     http::status::bad_request);
      json out = {{"ok", true}};
      if (body.contains("rate")) {
        const json r = control("set_rate", {{"rate", body["rate"]}}, auth);
        if (!r.value("ok", false)) return reply(r);
        out["rate"] = body["rate"];
      }
      if (body.contains("filter")) {
        json req_body = {{"filter", body["filter"]}};
        if (body.contains("params")) req_body["params"] = body["params"];
        const json r = control("set_filter", req_body, auth);
        if (!r.value("ok", false)) return reply(r);
        out["filter"] = body["filter"];
      }
      return reply(out);
    }
    if (method == http::verb::post && (path == "/api/start" || path == "/api/stop"))
      return reply(control(path.substr(5), {}, auth));
    if (method == http::verb::post && path == "/api/record/start")
      return reply(control("record_start", body, auth));
    if (method == http::verb::post && path == "/api/record/stop")
      return reply(control("record_stop", {}, auth));
    if (method == http::verb::get && path == "/api/body") return reply(control("body", {}, auth));
    if (method == http::verb::post && path == "/api/body/calibrate")
      return reply(control("body_calibrate", body, auth));
    if (method == http::verb::post && path == "/api/body/heading_reset")
      return reply(control("heading_reset", body, auth));
    if (method == http::verb::post && path == "/api/mag/calibrate")
      return reply(control("mag_calibrate", body, auth));
    if (method == http::verb::get && path == "/api/stream") return start_stream(target);
    if (method == http::verb::get && !srv_.opt.web_dir.empty()) return serve_file(path);
    reply({{"ok", false}, {"error", "no such resource: " + proto::safe_text(path, 128)}},
          http::status::not_found);
  }

  void reply(const json& j, http::status st = http::status::ok) {
    http::status code = st;
    if (st == http::status::ok && !j.value("ok", true)) {
      const std::string e = j.value("error", "");
      code = e.find("token") != std::string::npos ? http::status::unauthorized
                                                  : http::status::bad_request;
    }
    send(code, proto::dump_json(j), "application/json", false);
  }
  void reply_and_close(http::status st, const json& j) {
    send(st, proto::dump_json(j), "application/json", true);
  }

  void send(http::status st, std::string body, const std::string& type, bool close,
            bool page = false) {
    auto res = std::make_shared<http::response<http::string_body>>(st, 11);
    res->set(http::field::server, "mimu-hub");
    res->set(http::field::content_type, type);
    res->set("X-Content-Type-Options", "nosniff");
    res->set(http::field::cache_control, "no-store");
    if (page) {
      res->set("Content-Security-Policy", kPageCsp);
      res->set("X-Frame-Options", "DENY");
      res->set("Referrer-Policy", "no-referrer");
    }
    res->keep_alive(keep_alive_ && !close);
    res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(socket_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
                        if (ec || !res->keep_alive()) return self->close_now();
                        self->read();
                      });
  }

  // A static file: a regular file whose canonical path lies inside the web
  // folder, no larger than max_file_bytes. Opened without blocking and
  // without following a final symlink, checked with fstat on the open file
  // (no window between the check and the read).
  void serve_file(const std::string& path) {
    namespace fs = std::filesystem;
    const std::string rel = path == "/" ? "index.html" : path.substr(1);
    const auto not_found = [&] {
      reply({{"ok", false}, {"error", "no such file: " + proto::safe_text(rel, 128)}},
            http::status::not_found);
    };
    if (rel.empty() || rel[0] == '/' || rel.find("..") != std::string::npos ||
        rel.find('\\') != std::string::npos || rel.find('\0') != std::string::npos)
      return reply({{"ok", false}, {"error", "bad path"}}, http::status::bad_request);
    std::error_code ec;
    const fs::path root = fs::canonical(srv_.opt.web_dir, ec);
    if (ec) return not_found();
    const fs::path file = fs::weakly_canonical(root / fs::path(rel), ec);
    if (ec) return not_found();
    const auto [r_end, f_it] = std::mismatch(root.begin(), root.end(), file.begin(), file.end());
    if (r_end != root.end() || f_it == file.end()) return not_found();
    const int fd = ::open(file.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
    if (fd < 0) return not_found();
    struct stat st {};
    std::string data;
    bool ok = ::fstat(fd, &st) == 0 && S_ISREG(st.st_mode) &&
              static_cast<std::uint64_t>(st.st_size) <= srv_.opt.max_file_bytes;
    if (ok) {
      data.resize(static_cast<std::size_t>(st.st_size));
      std::size_t got = 0;
      while (got < data.size()) {
        const ssize_t n = ::read(fd, data.data() + got, data.size() - got);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        got += static_cast<std::size_t>(n);
      }
      data.resize(got);
    }
    ::close(fd);
    if (!ok) return not_found();
    send(http::status::ok, std::move(data), mime_type(file), false, true);
  }

  // GET /api/stream[?hz=N]: text/event-stream of {"tick","time_ns","nodes":[[w,x,y,z],...],
  // "imu":[[gx,gy,gz,ax,ay,az,mx,my,mz],...],"flags":[bits,...]}.
  // hz: 1 to 100 (default 25); anything else is refused.
  void start_stream(const std::string& target) {
    bool bad = false;
    const double hz = query_number(target, "hz", bad).value_or(25);
    if (bad || hz < kMinSseHz || hz > kMaxSseHz)
      return refuse(http::status::bad_request, "hz must be a number from 1 to 100");
    const double rate = std::max(1.0, srv_.pipeline.status().rate_hz);
    {
      std::lock_guard lock(mu_);
      // Every stream's events fall on the same ticks (multiples of its
      // decimation), so that two streams can be compared tick by tick.
      sse_decimation_ = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(rate / hz));
    }
    streaming_ = true;
    ++srv_.clients;
    sse_out_ =
        "HTTP/1.1 200 OK\r\nContent-Type: text/event-stream\r\nCache-Control: no-cache\r\n"
        "Connection: close\r\nX-Content-Type-Options: nosniff\r\n\r\n";
    srv_.pipeline.add_consumer(shared_from_this());
    sse_pump();
  }

  // The event of one frame, from the server's cache when another stream has
  // already encoded it.
  std::shared_ptr<const std::string> sse_event(const std::shared_ptr<const Frame>& f) {
    for (const auto& e : srv_.sse_cache)
      if (e.frame == f) return e.text;
    // nodes: [w,x,y,z] sensor to ENU; imu: calibrated gyro (rad/s), accel
    // (m/s^2), mag (uT); flags: the filter's fusion::SampleFlag bits.
    json nodes = json::array(), imu = json::array(), flags = json::array();
    for (const auto& n : f->nodes) {
      nodes.push_back({n.quat[0], n.quat[1], n.quat[2], n.quat[3]});
      imu.push_back({n.gyr[0], n.gyr[1], n.gyr[2], n.acc[0], n.acc[1], n.acc[2], n.mag[0], n.mag[1],
                     n.mag[2]});
      flags.push_back(n.filter_flags);
    }
    json ev = {{"tick", f->tick},
               {"time_ns", f->time_ns},
               {"nodes", nodes},
               {"imu", imu},
               {"flags", flags}};
    // body: the live body model's joint angles and stick figure of this
    // same tick (docs/protocol.md), when the hub runs one.
    if (const LiveBody* b = srv_.control.live_body())
      if (json p = b->pose(*f); !p.is_null()) ev["body"] = std::move(p);
    auto text = std::make_shared<const std::string>("data: " + proto::dump_json(ev) + "\n\n");
    srv_.sse_cache[srv_.sse_cache_next] = {f, text};
    srv_.sse_cache_next = (srv_.sse_cache_next + 1) % srv_.sse_cache.size();
    return text;
  }

  void sse_pump() {
    if (closed_ || sse_writing_) return;
    std::deque<std::shared_ptr<const Frame>> frames;
    {
      std::lock_guard lock(mu_);
      sse_posted_ = false;
      frames.swap(sse_frames_);
    }
    for (const auto& f : frames) sse_out_ += *sse_event(f);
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
  std::optional<asio::steady_timer> throttle_;
  ConnectionSlot slot_;
  std::uint64_t requests_ = 0;
  bool keep_alive_ = false, closed_ = false, streaming_ = false, sse_writing_ = false;
  std::string sse_out_, sse_wbuf_;

  std::mutex mu_;
  std::deque<std::shared_ptr<const Frame>> sse_frames_;
  std::uint64_t sse_decimation_ = 40;
  bool sse_posted_ = false, shut_ = false;
};

}  // namespace

void start_http_session(Server::Impl& srv, tcp::socket socket, std::string prefix,
                        ConnectionSlot slot) {
  std::make_shared<HttpSession>(srv, std::move(socket), prefix, std::move(slot))->start();
}

}  // namespace mimu::hub
