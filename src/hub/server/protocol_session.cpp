// One binary-protocol connection: hello, control requests, subscriptions.
// The acquisition thread only ever queues frames here (offer); encoding and
// writing happen on the I/O thread, one write in flight at a time.
#include <deque>

#include "mimu/hub/server/protocol.hpp"
#include "server_impl.hpp"

namespace mimu::hub {

namespace {

using nlohmann::json;

constexpr std::size_t kMaxSubscriptions = 32;
constexpr std::uint8_t kDerivedStream = 0;                  // a subscription to plugins' channels
constexpr std::chrono::milliseconds kWrongTokenDelay{250};  // as the Web API's

struct Subscription {
  std::uint32_t id = 0;
  std::uint8_t stream = 0;           // proto::Stream or kDerivedStream
  std::vector<std::uint16_t> nodes;  // empty: all
  std::uint32_t decimation = 1;
};

class ProtocolSession : public FrameConsumer,
                        public Closable,
                        public std::enable_shared_from_this<ProtocolSession> {
 public:
  ProtocolSession(Server::Impl& srv, tcp::socket s, std::string prefix, ConnectionSlot slot)
      : srv_(srv),
        socket_(std::move(s)),
        timer_(srv.io),
        in_(std::move(prefix)),
        slot_(std::move(slot)) {}

  void start() {
    srv_.track(shared_from_this());
    ++srv_.clients;
    counted_ = true;
    if (srv_.clients > srv_.opt.max_clients) return fail("too many clients connected");
    arm_timer(srv_.opt.hello_timeout_s);
    guarded([&] {
      process_input();
      if (!closing_ && !paused_) read();
    });
  }

  void offer(const FrameEvent& ev) override {
    std::lock_guard lock(mu_);
    if (subs_.empty() || shut_) return;
    Pending p{ev, {}};
    for (const auto& s : subs_) {
      if (ev.frame->tick % s.decimation != 0) continue;
      if (s.stream == kDerivedStream && ev.derived->empty()) continue;
      p.subs.push_back(s.id);
    }
    if (p.subs.empty()) return;
    frames_.push_back(std::move(p));
    if (frames_.size() > srv_.opt.client_queue_frames) {
      frames_.pop_front();  // this client is slow: it loses its own oldest frame
      ++dropped_;
      ++srv_.frames_dropped;
    }
    if (!drain_posted_) {
      drain_posted_ = true;
      asio::post(socket_.get_executor(), [self = shared_from_this()] { self->pump(); });
    }
  }

  void close_now() override {
    if (closed_) return;
    closed_ = true;
    {
      std::lock_guard lock(mu_);
      shut_ = true;
      frames_.clear();
    }
    if (registered_) srv_.pipeline.remove_consumer(this);
    boost::system::error_code ec;
    timer_.cancel();
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    if (counted_) --srv_.clients;
    counted_ = false;
    slot_.reset();
  }

 private:
  struct Pending {
    FrameEvent ev;
    std::vector<std::uint32_t> subs;
  };

  void arm_timer(double seconds) {
    timer_.expires_after(std::chrono::milliseconds(static_cast<int>(seconds * 1000)));
    timer_.async_wait([self = shared_from_this()](boost::system::error_code ec) {
      if (!ec) self->close_now();
    });
  }

  // Runs one step of the session; whatever it throws (a bug, or memory
  // running out) ends this connection only, never the hub.
  template <class F>
  void guarded(F&& f) {
    try {
      f();
    } catch (const std::exception& e) {
      server_log("protocol session: " + std::string(e.what()) + "; connection closed");
      ++srv_.protocol_errors;
      close_now();
    } catch (...) {
      server_log("protocol session: unknown exception; connection closed");
      ++srv_.protocol_errors;
      close_now();
    }
  }

  void read() {
    socket_.async_read_some(asio::buffer(rbuf_), [self = shared_from_this()](
                                                     boost::system::error_code ec, std::size_t n) {
      if (ec || self->closed_) return self->close_now();
      self->guarded([&] {
        self->in_.append(self->rbuf_.data(), n);
        self->process_input();
        if (!self->closing_ && !self->paused_) self->read();
      });
    });
  }

  // Replies this connection has not taken yet. Past the cap its input is no
  // longer read (TCP then holds the sender back) until it reads its replies.
  std::size_t unsent() const { return ctrl_out_.size() + (writing_ ? wbuf_.size() : 0); }

  void process_input() {
    while (!closing_) {
      if (unsent() > srv_.opt.max_unsent_bytes) {
        paused_ = true;
        return;
      }
      proto::DecodeResult r = proto::decode_message(in_, proto::kMaxClientMessage);
      if (r.status == proto::DecodeResult::Status::kNeedMore) return;
      if (r.status == proto::DecodeResult::Status::kError) return fail(r.error);
      in_.erase(0, r.consumed);
      handle(r.message);
    }
  }

  void handle(const proto::Message& m) {
    if (!hello_done_) {
      if (m.type != proto::MsgType::kHello) return fail("the first message must be a hello");
      proto::Hello h;
      try {
        h = proto::parse_hello(m.payload);
      } catch (const std::exception& e) {
        return fail(e.what());
      }
      if (h.version != proto::kVersion)
        return fail("protocol version " + std::to_string(h.version) +
                    " is not supported; this hub speaks version " +
                    std::to_string(proto::kVersion));
      if (h.token) {
        if (!srv_.control.check_token(*h.token)) return fail_late("wrong token");
        authorized_ = true;
      }
      hello_done_ = true;
      arm_idle_timer();
      json reply = {{"protocol", proto::kProtocolName},
                    {"version", proto::kVersion},
                    {"hub", "mimu 0.1.0"},
                    {"authorized", authorized_},
                    {"max_message", proto::kMaxClientMessage},
                    {"nodes", srv_.control.nodes_json()}};
      send(proto::MsgType::kHello, proto::dump_json(reply));
      return;
    }
    if (m.type != proto::MsgType::kRequest)
      return fail("unexpected message type " + std::to_string(static_cast<int>(m.type)) +
                  " from a client");
    proto::Request req;
    try {
      req = proto::parse_request(m.payload);
    } catch (const std::exception& e) {
      return fail(e.what());
    }
    json reply;
    if (req.op == "subscribe" || req.op == "unsubscribe") {
      try {
        reply = req.op == "subscribe" ? subscribe(req.body) : unsubscribe(req.body);
        reply["ok"] = true;
      } catch (const std::exception& e) {
        reply = {{"ok", false}, {"error", e.what()}};
      }
      reply["id"] = req.id;
      reply["op"] = req.op;
    } else {
      reply = srv_.control.handle(req, authorized_);
    }
    send(proto::MsgType::kReply, proto::dump_json(reply));
    arm_idle_timer();
  }

  // After the hello a connection that neither asks nor subscribes for
  // idle_timeout_s is closed, so that idle connections cannot hold every slot.
  void arm_idle_timer() {
    if (closing_) return;
    bool subscribed = false;
    {
      std::lock_guard lock(mu_);
      subscribed = !subs_.empty();
    }
    if (subscribed || srv_.opt.idle_timeout_s <= 0)
      timer_.cancel();
    else
      arm_timer(srv_.opt.idle_timeout_s);
  }

  json subscribe(const json& b) {
    Subscription s;
    const auto st = b.find("stream");
    if (st == b.end() || !st->is_string())
      throw std::invalid_argument("field 'stream' must be raw, calibrated, orientation or derived");
    const std::string name = st->get<std::string>();
    if (name == "derived") {
      s.stream = kDerivedStream;
    } else if (auto k = proto::stream_from_name(name)) {
      s.stream = static_cast<std::uint8_t>(*k);
    } else {
      throw std::invalid_argument("field 'stream': unknown stream '" + proto::safe_text(name, 32) +
                                  "' (raw, calibrated, orientation, derived)");
    }
    const std::size_t count = srv_.pipeline.nodes().size();
    if (const auto n = b.find("nodes"); n != b.end() && !n->is_null()) {
      if (!n->is_array() || n->size() > count)
        throw std::invalid_argument("field 'nodes' must be an array of node indices");
      for (const auto& v : *n) {
        if (!v.is_number_unsigned() || v.get<std::uint64_t>() >= count)
          throw std::invalid_argument("field 'nodes': every entry must be a node index below " +
                                      std::to_string(count));
        s.nodes.push_back(static_cast<std::uint16_t>(v.get<std::uint64_t>()));
      }
    }
    if (const auto d = b.find("decimation"); d != b.end()) {
      if (!d->is_number_unsigned() || d->get<std::uint64_t>() < 1 ||
          d->get<std::uint64_t>() > 100000)
        throw std::invalid_argument("field 'decimation' must be an integer from 1 to 100000");
      s.decimation = static_cast<std::uint32_t>(d->get<std::uint64_t>());
    }
    {
      std::lock_guard lock(mu_);
      if (subs_.size() >= kMaxSubscriptions)
        throw std::invalid_argument("at most " + std::to_string(kMaxSubscriptions) +
                                    " subscriptions per connection");
      s.id = next_sub_++;
      subs_.push_back(s);
    }
    // Frames are offered from the first subscription on: a connection that
    // never subscribes costs the acquisition thread nothing per tick.
    if (!registered_) {
      registered_ = true;
      srv_.pipeline.add_consumer(shared_from_this());
    }
    return {{"subscription", s.id}, {"stream", name}, {"decimation", s.decimation}};
  }

  json unsubscribe(const json& b) {
    const auto id = b.find("subscription");
    if (id == b.end() || !id->is_number_unsigned())
      throw std::invalid_argument("field 'subscription' must be a subscription id");
    std::lock_guard lock(mu_);
    const auto n = std::erase_if(
        subs_, [&](const Subscription& s) { return s.id == id->get<std::uint64_t>(); });
    if (n == 0) throw std::invalid_argument("no such subscription");
    return {{"subscription", *id}};
  }

  void send(proto::MsgType t, const std::string& payload) {
    proto::append_message(ctrl_out_, t, payload);
    pump();
  }

  // Malformed input: an error message, then the connection closes.
  void fail(const std::string& why) {
    if (closing_) return;
    closing_ = true;
    ++srv_.protocol_errors;
    proto::append_message(ctrl_out_, proto::MsgType::kError,
                          proto::dump_json(json{{"error", proto::safe_text(why, 512)}}));
    arm_timer(2.0);  // a client that does not read its error is closed anyway
    pump();
  }

  // A wrong token is answered late, as over HTTP, so that guessing costs
  // time: nothing more is read from this connection, and its error comes
  // after kWrongTokenDelay; max_connections bounds the guesses in flight.
  void fail_late(const std::string& why) {
    if (closing_) return;
    closing_ = true;
    ++srv_.protocol_errors;
    ++srv_.wrong_tokens;
    timer_.expires_after(kWrongTokenDelay);
    timer_.async_wait([self = shared_from_this(), why](boost::system::error_code ec) {
      if (ec || self->closed_) return;
      self->guarded([&] {
        proto::append_message(self->ctrl_out_, proto::MsgType::kError,
                              proto::dump_json(json{{"error", proto::safe_text(why, 512)}}));
        self->arm_timer(2.0);  // a client that does not read its error is closed anyway
        self->pump();
      });
    });
  }

  void encode_frames(std::deque<Pending>& frames, const std::vector<Subscription>& subs,
                     std::uint32_t dropped) {
    for (const auto& p : frames)
      for (const std::uint32_t id : p.subs) {
        const auto s = std::find_if(subs.begin(), subs.end(),
                                    [id](const Subscription& x) { return x.id == id; });
        if (s == subs.end()) continue;  // unsubscribed meanwhile
        if (s->stream == kDerivedStream) {
          json values = json::array();
          for (const auto& v : *p.ev.derived) {
            if (v.node >= 0 && !s->nodes.empty() &&
                std::find(s->nodes.begin(), s->nodes.end(), v.node) == s->nodes.end())
              continue;
            values.push_back(
                {{"source", v.source}, {"name", v.name}, {"node", v.node}, {"value", v.value}});
          }
          const json msg = {{"subscription", id},
                            {"tick", p.ev.frame->tick},
                            {"time_ns", p.ev.frame->time_ns},
                            {"values", values}};
          proto::append_message(wbuf_, proto::MsgType::kDerived, proto::dump_json(msg));
        } else {
          proto::append_data(wbuf_, *p.ev.frame, static_cast<proto::Stream>(s->stream), s->nodes,
                             id, dropped);
        }
      }
  }

  void pump() {
    guarded([&] { pump_unguarded(); });
  }

  void pump_unguarded() {
    if (closed_) return;
    if (writing_) return;  // the write's completion pumps again
    std::deque<Pending> frames;
    std::vector<Subscription> subs;
    std::uint32_t dropped = 0;
    {
      std::lock_guard lock(mu_);
      drain_posted_ = false;
      frames.swap(frames_);
      subs = subs_;
      dropped = static_cast<std::uint32_t>(dropped_);
    }
    wbuf_.clear();
    wbuf_.swap(ctrl_out_);
    if (!closing_) encode_frames(frames, subs, dropped);
    if (wbuf_.empty()) {
      if (closing_) close_now();
      return;
    }
    writing_ = true;
    asio::async_write(socket_, asio::buffer(wbuf_),
                      [self = shared_from_this()](boost::system::error_code ec, std::size_t) {
                        self->writing_ = false;
                        if (ec) return self->close_now();
                        self->pump();
                        self->resume_if_drained();
                      });
  }

  void resume_if_drained() {
    if (!paused_ || closed_ || closing_ || unsent() > srv_.opt.max_unsent_bytes / 2) return;
    paused_ = false;
    guarded([&] {
      process_input();
      if (!closing_ && !paused_) read();
    });
  }

  Server::Impl& srv_;
  tcp::socket socket_;
  asio::steady_timer timer_;
  std::string in_;
  std::array<char, 16384> rbuf_{};
  std::string ctrl_out_, wbuf_;
  bool hello_done_ = false, authorized_ = false, closing_ = false, writing_ = false;
  bool closed_ = false, registered_ = false, counted_ = false, paused_ = false;
  ConnectionSlot slot_;
  std::uint32_t next_sub_ = 1;

  std::mutex mu_;  // shared with the acquisition thread
  std::deque<Pending> frames_;
  std::vector<Subscription> subs_;
  std::uint64_t dropped_ = 0;
  bool drain_posted_ = false, shut_ = false;
};

}  // namespace

void start_protocol_session(Server::Impl& srv, tcp::socket socket, std::string prefix,
                            ConnectionSlot slot) {
  std::make_shared<ProtocolSession>(srv, std::move(socket), std::move(prefix), std::move(slot))
      ->start();
}

}  // namespace mimu::hub
