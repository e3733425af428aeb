#include "mimu/hub/server/hub_client.hpp"

#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace mimu::hub {

namespace {
using clock = std::chrono::steady_clock;
}

HubClient::HubClient(const ClientOptions& opt) : timeout_(opt.timeout) {
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* res = nullptr;
  const std::string port = std::to_string(opt.port);
  const std::string where = opt.host + ":" + port;
  if (const int rc = getaddrinfo(opt.host.c_str(), port.c_str(), &hints, &res); rc != 0)
    throw ClientError(where + ": " + gai_strerror(rc));
  std::string err = "no address";
  for (addrinfo* a = res; a; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype, a->ai_protocol);
    if (fd < 0) continue;
    if (opt.receive_buffer_bytes > 0) {
      const int sz = static_cast<int>(opt.receive_buffer_bytes);
      setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &sz, sizeof sz);
    }
    if (::connect(fd, a->ai_addr, a->ai_addrlen) == 0) {
      fd_ = fd;
      break;
    }
    err = std::strerror(errno);
    ::close(fd);
  }
  freeaddrinfo(res);
  if (fd_ < 0) throw ClientError("cannot connect to the hub at " + where + ": " + err);
  const int one = 1;
  setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);

  nlohmann::json h = {
      {"protocol", proto::kProtocolName}, {"version", proto::kVersion}, {"client", opt.name}};
  if (opt.token) h["token"] = *opt.token;
  send(proto::MsgType::kHello, h.dump());
  proto::Message m;
  if (!read_message(m, timeout_)) throw ClientError(where + ": no hello from the hub");
  if (m.type != proto::MsgType::kHello)
    throw ClientError(where + ": the hub answered the hello with message type " +
                      std::to_string(static_cast<int>(m.type)));
  hello_ = nlohmann::json::parse(m.payload, nullptr, false);
  if (!hello_.is_object()) throw ClientError(where + ": the hub's hello is not JSON");
}

HubClient::~HubClient() {
  close();
}

void HubClient::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

void HubClient::send_raw(const std::string& bytes) {
  std::size_t off = 0;
  while (off < bytes.size()) {
    if (fd_ < 0) throw ClientError("connection closed");
    const ssize_t n = ::send(fd_, bytes.data() + off, bytes.size() - off, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EINTR) continue;
      const std::string e = std::strerror(errno);
      close();
      throw ClientError("send: " + e);
    }
    off += static_cast<std::size_t>(n);
  }
}

void HubClient::send(proto::MsgType t, const std::string& payload) {
  send_raw(proto::encode_message(t, payload));
}

bool HubClient::read_message(proto::Message& out, std::chrono::milliseconds timeout) {
  const auto until = clock::now() + timeout;
  for (;;) {
    const proto::DecodeResult r = proto::decode_message(in_, proto::kMaxHubMessage);
    if (r.status == proto::DecodeResult::Status::kError) {
      close();
      throw ClientError("malformed message from the hub: " + r.error);
    }
    if (r.status == proto::DecodeResult::Status::kMessage) {
      out = r.message;
      in_.erase(0, r.consumed);
      if (out.type == proto::MsgType::kError) {
        const auto j = nlohmann::json::parse(out.payload, nullptr, false);
        hub_error_ = j.is_object() ? j.value("error", out.payload) : out.payload;
      }
      return true;
    }
    if (fd_ < 0)
      throw ClientError(hub_error_ ? "the hub closed the connection: " + *hub_error_
                                   : std::string("the hub closed the connection"));
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - clock::now());
    if (left.count() < 0) return false;
    pollfd p{fd_, POLLIN, 0};
    const int pr = ::poll(&p, 1, static_cast<int>(left.count()));
    if (pr < 0 && errno == EINTR) continue;
    if (pr == 0) return false;
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      close();
      continue;  // decode what is buffered, then report the close
    }
    in_.append(buf, static_cast<std::size_t>(n));
  }
}

nlohmann::json HubClient::request(const std::string& op, nlohmann::json fields) {
  const std::int64_t id = next_id_++;
  fields["op"] = op;
  fields["id"] = id;
  send(proto::MsgType::kRequest, fields.dump());
  const auto until = clock::now() + timeout_;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - clock::now());
    proto::Message m;
    if (left.count() < 0 || !read_message(m, left))
      throw ClientError("no reply to '" + op + "' within the timeout");
    if (m.type == proto::MsgType::kError) throw ClientError("the hub refused: " + *hub_error_);
    if (m.type == proto::MsgType::kReply) {
      auto j = nlohmann::json::parse(m.payload, nullptr, false);
      if (j.is_object() && j.value("id", std::int64_t{-1}) == id) return j;
      continue;
    }
    queued_.push_back(std::move(m));
  }
}

std::uint32_t HubClient::subscribe(const std::string& stream, const std::vector<int>& nodes,
                                   unsigned decimation) {
  nlohmann::json f = {{"stream", stream}, {"decimation", decimation}};
  if (!nodes.empty()) f["nodes"] = nodes;
  const auto r = request("subscribe", f);
  if (!r.value("ok", false)) throw ClientError("subscribe refused: " + r.value("error", ""));
  return r["subscription"].get<std::uint32_t>();
}

std::optional<proto::Message> HubClient::next(std::chrono::milliseconds timeout) {
  if (!queued_.empty()) {
    auto m = std::move(queued_.front());
    queued_.pop_front();
    return m;
  }
  proto::Message m;
  if (!read_message(m, timeout)) return std::nullopt;
  if (m.type == proto::MsgType::kError)
    throw ClientError("the hub closed the connection: " + *hub_error_);
  return m;
}

std::optional<std::string> HubClient::wait_closed(std::chrono::milliseconds timeout) {
  const auto until = clock::now() + timeout;
  try {
    while (clock::now() < until) {
      proto::Message m;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - clock::now());
      if (!read_message(m, left)) break;
    }
  } catch (const ClientError&) {
  }
  return hub_error_;
}

}  // namespace mimu::hub
