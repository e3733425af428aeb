// The C++ client library of the hub protocol (docs/protocol.md): connect,
// hello, requests with replies, subscriptions, and the data, derived and
// notice messages that arrive. Blocking, with timeouts; one thread per
// client. Data that arrives while a request waits for its reply is kept.
#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <nlohmann/json.hpp>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "mimu/hub/server/protocol.hpp"

namespace mimu::hub {

/// Connection failures, protocol errors from the hub, timeouts.
class ClientError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ClientOptions {
  std::string host = "127.0.0.1";
  std::uint16_t port = 7878;
  std::optional<std::string> token;
  std::string name = "mimu-client";
  std::chrono::milliseconds timeout{5000};
  std::size_t receive_buffer_bytes = 0;  // SO_RCVBUF (0: the system's default)
};

class HubClient {
 public:
  /// Connects and exchanges hellos; throws ClientError.
  explicit HubClient(const ClientOptions& opt);
  ~HubClient();
  HubClient(const HubClient&) = delete;
  HubClient& operator=(const HubClient&) = delete;

  /// The hub's hello (protocol, version, nodes, authorized).
  const nlohmann::json& hello() const { return hello_; }

  /// Sends {"op": op, ...fields} and waits for its reply; throws ClientError
  /// when the hub closes or the wait times out (a reply with ok=false is
  /// returned, not thrown).
  nlohmann::json request(const std::string& op, nlohmann::json fields = nlohmann::json::object());
  /// subscribe; returns the subscription id. Throws ClientError when refused.
  std::uint32_t subscribe(const std::string& stream, const std::vector<int>& nodes = {},
                          unsigned decimation = 1);

  /// The next data/derived/notice message, waiting up to `timeout`; nullopt
  /// on timeout. Throws ClientError when the hub closed the connection (with
  /// the hub's error message when it sent one).
  std::optional<proto::Message> next(std::chrono::milliseconds timeout);

  /// Writes bytes as they are (tests send malformed input with it).
  void send_raw(const std::string& bytes);
  /// Reads until the hub closes; returns the error message it sent, if any.
  std::optional<std::string> wait_closed(std::chrono::milliseconds timeout);
  bool closed() const { return fd_ < 0; }
  void close();

 private:
  // Reads one message into `out`; false on timeout.
  bool read_message(proto::Message& out, std::chrono::milliseconds timeout);
  void send(proto::MsgType t, const std::string& payload);

  int fd_ = -1;
  std::string in_;
  std::deque<proto::Message> queued_;
  nlohmann::json hello_;
  std::int64_t next_id_ = 1;
  std::chrono::milliseconds timeout_;
  std::optional<std::string> hub_error_;
};

}  // namespace mimu::hub
