#include "mimu/net/mqtt_client.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <mosquitto.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

namespace mimu::net {
namespace {

void init_library() {
  // mosquitto_lib_init is not thread-safe and must run once per process.
  static std::once_flag once;
  std::call_once(once, [] { mosquitto_lib_init(); });
}

int free_local_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw MqttError("local broker: cannot create a socket to find a free port");
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof(a);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    ::close(fd);
    throw MqttError("local broker: cannot bind a loopback socket to find a free port");
  }
  const int port = ntohs(a.sin_port);
  ::close(fd);
  return port;
}

bool port_open(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return false;
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
  ::close(fd);
  return ok;
}

}  // namespace

BrokerAddress BrokerAddress::parse(const std::string& text) {
  BrokerAddress b;
  const auto colon = text.rfind(':');
  if (colon == std::string::npos) {
    if (text.empty()) throw MqttError("broker address is empty (expected HOST[:PORT])");
    b.host = text;
    return b;
  }
  if (colon > 0) b.host = text.substr(0, colon);
  const std::string p = text.substr(colon + 1);
  int port = 0;
  const auto r = std::from_chars(p.data(), p.data() + p.size(), port);
  if (r.ec != std::errc() || r.ptr != p.data() + p.size() || port < 1 || port > 65535)
    throw MqttError(
        fmt::format("broker address '{}': port '{}' is not a number from 1 to 65535", text, p));
  b.port = port;
  return b;
}

void add_credentials(BrokerAddress& b, const std::string& user, const std::string& password_file,
                     const std::string& ca, const std::string& cert, const std::string& key) {
  b.username = user;
  if (!password_file.empty()) {
    std::ifstream in(password_file);
    if (!in)
      throw MqttError(
          fmt::format("MQTT password file {}: {}", password_file, std::strerror(errno)));
    std::getline(in, b.password);
    if (!b.password.empty() && b.password.back() == '\r') b.password.pop_back();
    if (b.password.empty())
      throw MqttError(fmt::format("MQTT password file {}: its first line is empty", password_file));
  }
  b.tls_ca = ca;
  b.tls_cert = cert;
  b.tls_key = key;
}

std::string BrokerAddress::to_string() const {
  return fmt::format("{}:{}", host, port);
}

MqttClient::MqttClient(std::string client_id, BrokerAddress broker,
                       std::chrono::milliseconds connect_timeout)
    : client_id_(std::move(client_id)), broker_(std::move(broker)) {
  init_library();
  mosq_ = mosquitto_new(client_id_.c_str(), true, this);
  if (!mosq_) throw MqttError(fmt::format("MQTT client '{}': cannot create a client", client_id_));
  mosquitto_connect_callback_set(mosq_, &MqttClient::on_connect);
  mosquitto_publish_callback_set(mosq_, &MqttClient::on_publish);
  mosquitto_message_callback_set(mosq_, &MqttClient::on_message);
  mosquitto_disconnect_callback_set(mosq_, &MqttClient::on_disconnect);
  // A 1 kHz stream batched per 10 ms keeps ~100 QoS 1 messages per second in
  // flight per hub; libmosquitto's default window of 20 would throttle bursts.
  mosquitto_max_inflight_messages_set(mosq_, 1000);
  // Small messages must leave at once (clock sync round trips, 10 ms
  // batches); Nagle's algorithm would hold them for the peer's delayed ACK.
  mosquitto_int_option(mosq_, MOSQ_OPT_TCP_NODELAY, 1);
  // After a broker outage the client thread reconnects by itself, waiting
  // 1 s, then doubling up to 16 s between attempts.
  mosquitto_reconnect_delay_set(mosq_, 1, 16, true);
  try {
    secure();
  } catch (...) {
    mosquitto_destroy(mosq_);
    throw;
  }
  int rc = mosquitto_connect_async(mosq_, broker_.host.c_str(), broker_.port, 30);
  if (rc == MOSQ_ERR_SUCCESS) rc = mosquitto_loop_start(mosq_);
  if (rc != MOSQ_ERR_SUCCESS) {
    mosquitto_destroy(mosq_);
    throw MqttError(fmt::format("MQTT broker {}: cannot connect ({})", broker_.to_string(),
                                mosquitto_strerror(rc)));
  }
  std::unique_lock lock(mutex_);
  if (!cv_.wait_for(lock, connect_timeout, [&] { return connected_ || connect_rc_ > 0; }) ||
      !connected_) {
    const int crc = connect_rc_;
    lock.unlock();
    mosquitto_disconnect(mosq_);
    mosquitto_loop_stop(mosq_, true);
    mosquitto_destroy(mosq_);
    throw MqttError(
        fmt::format("MQTT broker {}: no connection within {} ms{}", broker_.to_string(),
                    connect_timeout.count(),
                    crc > 0 ? fmt::format(" ({})", mosquitto_connack_string(crc)) : std::string()));
  }
  lock.unlock();
  // libmosquitto's network thread ends for good when a TLS reconnect finds
  // the broker down (eclipse-mosquitto/mosquitto issue 2825, 2.0.x): over
  // TLS the client restarts it itself.
  if (!broker_.tls_ca.empty()) supervisor_ = std::thread([this] { supervise(); });
}

void MqttClient::supervise() {
  auto delay = std::chrono::seconds(1);
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    cv_.wait_for(lock, delay, [&] { return stopping_; });
    if (stopping_) return;
    if (connected_) {
      delay = std::chrono::seconds(1);
      continue;
    }
    lock.unlock();
    mosquitto_loop_stop(mosq_, true);
    {
      std::lock_guard restart(restart_mutex_);
      (void)mosquitto_reconnect_async(mosq_);
      (void)mosquitto_loop_start(mosq_);
    }
    lock.lock();
    delay = std::min(delay * 2, std::chrono::seconds(16));
  }
}

void MqttClient::on_disconnect(mosquitto*, void* self, int) {
  auto* c = static_cast<MqttClient*>(self);
  std::lock_guard lock(c->mutex_);
  c->connected_ = false;
}

void MqttClient::secure() {
  const BrokerAddress& b = broker_;
  const auto fail = [&](const std::string& what) {
    throw MqttError(fmt::format("MQTT broker {}: {}", b.to_string(), what));
  };
  if (!b.username.empty()) {
    const int rc = mosquitto_username_pw_set(mosq_, b.username.c_str(),
                                             b.password.empty() ? nullptr : b.password.c_str());
    if (rc != MOSQ_ERR_SUCCESS) fail(fmt::format("username: {}", mosquitto_strerror(rc)));
  } else if (!b.password.empty()) {
    fail("a password without a username");
  }
  if (b.tls_ca.empty()) {
    if (!b.tls_cert.empty() || !b.tls_key.empty())
      fail("a client certificate needs TLS: give the CA file (--mqtt-ca) too");
    return;
  }
  if (b.tls_cert.empty() != b.tls_key.empty())
    fail("a client certificate and its key go together (--mqtt-cert and --mqtt-key)");
  for (const std::string* f : {&b.tls_ca, &b.tls_cert, &b.tls_key}) {
    if (f->empty()) continue;
    std::ifstream probe(*f);
    if (!probe) fail(fmt::format("cannot read {}: {}", *f, std::strerror(errno)));
  }
  const int rc = mosquitto_tls_set(mosq_, b.tls_ca.c_str(), nullptr,
                                   b.tls_cert.empty() ? nullptr : b.tls_cert.c_str(),
                                   b.tls_key.empty() ? nullptr : b.tls_key.c_str(), nullptr);
  if (rc != MOSQ_ERR_SUCCESS)
    fail(fmt::format("TLS set-up with CA {}{}: {}", b.tls_ca,
                     b.tls_cert.empty() ? "" : fmt::format(", certificate {}", b.tls_cert),
                     mosquitto_strerror(rc)));
}

MqttClient::~MqttClient() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (supervisor_.joinable()) supervisor_.join();
  mosquitto_disconnect(mosq_);
  mosquitto_loop_stop(mosq_, false);
  mosquitto_destroy(mosq_);
}

void MqttClient::on_connect(mosquitto* m, void* self, int rc) {
  auto* c = static_cast<MqttClient*>(self);
  std::lock_guard lock(c->mutex_);
  c->connect_rc_ = rc;
  c->connected_ = rc == 0;
  if (rc == 0) {
    ++c->connects_;
    for (const auto& [pattern, qos] : c->subscriptions_)
      mosquitto_subscribe(m, nullptr, pattern.c_str(), qos);
  }
  c->cv_.notify_all();
}

void MqttClient::on_publish(mosquitto*, void* self, int) {
  auto* c = static_cast<MqttClient*>(self);
  std::lock_guard lock(c->mutex_);
  ++c->acknowledged_;
  c->cv_.notify_all();
}

void MqttClient::on_message(mosquitto*, void* self, const mosquitto_message* msg) {
  auto* c = static_cast<MqttClient*>(self);
  const std::span<const std::uint8_t> payload(static_cast<const std::uint8_t*>(msg->payload),
                                              static_cast<std::size_t>(msg->payloadlen));
  std::vector<MessageHandler> handlers;
  std::vector<std::string> patterns;
  {
    std::lock_guard lock(c->mutex_);
    handlers = c->handlers_;
    for (const auto& s : c->subscriptions_) patterns.push_back(s.first);
  }
  for (std::size_t i = 0; i < handlers.size(); ++i) {
    bool match = false;
    mosquitto_topic_matches_sub(patterns[i].c_str(), msg->topic, &match);
    if (!match) continue;
    // An exception must not unwind through libmosquitto's C frames (that
    // ends the process): a handler's failure drops this message only.
    try {
      handlers[i](msg->topic, payload);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "mimu mqtt: message on '%s' dropped: %s\n", msg->topic, e.what());
    } catch (...) {
      std::fprintf(stderr, "mimu mqtt: message on '%s' dropped\n", msg->topic);
    }
  }
}

void MqttClient::publish(const std::string& topic, std::span<const std::uint8_t> payload, int qos,
                         bool retain) {
  int rc = MOSQ_ERR_SUCCESS;
  {
    std::lock_guard restart(restart_mutex_);
    rc = mosquitto_publish(mosq_, nullptr, topic.c_str(), static_cast<int>(payload.size()),
                           payload.data(), qos, retain);
  }
  // A QoS 1 or 2 message is queued before libmosquitto tries the socket, so
  // when the connection is down or drops during the write (no connection,
  // connection lost, a socket or TLS error) it is still sent once the client
  // has reconnected: that message is published, not lost. Only the errors
  // raised before queueing (invalid topic, size, memory) lose it.
  const bool queued = qos > 0 && (rc == MOSQ_ERR_NO_CONN || rc == MOSQ_ERR_CONN_LOST ||
                                  rc == MOSQ_ERR_ERRNO || rc == MOSQ_ERR_TLS);
  if (rc != MOSQ_ERR_SUCCESS && !queued)
    throw MqttError(fmt::format("MQTT broker {}: publish to '{}' failed ({})", broker_.to_string(),
                                topic, mosquitto_strerror(rc)));
  // QoS 0 messages get the publish callback too, once written to the socket.
  std::lock_guard lock(mutex_);
  ++published_;
}

void MqttClient::subscribe(const std::string& pattern, int qos, MessageHandler handler) {
  bool valid = mosquitto_sub_topic_check(pattern.c_str()) == MOSQ_ERR_SUCCESS;
  if (!valid)
    throw MqttError(fmt::format("MQTT subscription '{}' is not a valid topic filter", pattern));
  {
    std::lock_guard lock(mutex_);
    subscriptions_.emplace_back(pattern, qos);
    handlers_.push_back(std::move(handler));
  }
  int rc = MOSQ_ERR_SUCCESS;
  {
    std::lock_guard restart(restart_mutex_);
    rc = mosquitto_subscribe(mosq_, nullptr, pattern.c_str(), qos);
  }
  if (rc != MOSQ_ERR_SUCCESS)
    throw MqttError(fmt::format("MQTT broker {}: subscribe to '{}' failed ({})",
                                broker_.to_string(), pattern, mosquitto_strerror(rc)));
}

bool MqttClient::wait_acknowledged(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] { return acknowledged_ >= published_; });
}

std::uint64_t MqttClient::published() const {
  std::lock_guard lock(mutex_);
  return published_;
}

std::uint64_t MqttClient::acknowledged() const {
  std::lock_guard lock(mutex_);
  return acknowledged_;
}

bool MqttClient::connected() const {
  std::lock_guard lock(mutex_);
  return connected_;
}

std::uint64_t MqttClient::connects() const {
  std::lock_guard lock(mutex_);
  return connects_;
}

LocalBroker::LocalBroker(const std::string& executable, const LocalBrokerSecurity& security) {
  if (!std::filesystem::exists(executable))
    throw MqttError(
        fmt::format("local broker: {} not found (Debian package mosquitto)", executable));
  port_ = free_local_port();
  config_path_ = (std::filesystem::temp_directory_path() /
                  fmt::format("mimu-mosquitto-{}-{}.conf", ::getpid(), port_))
                     .string();
  {
    std::ofstream conf(config_path_);
    conf << "listener " << port_ << " 127.0.0.1\npersistence false\n"
         << "max_queued_messages 100000\nmax_inflight_messages 1000\nlog_dest none\n"
         << "set_tcp_nodelay true\n";
    if (security.password_file.empty())
      conf << "allow_anonymous true\n";
    else
      conf << "allow_anonymous false\npassword_file " << security.password_file << "\n";
    if (!security.cert.empty())
      conf << "cafile " << security.ca << "\ncertfile " << security.cert << "\nkeyfile "
           << security.key << "\nrequire_certificate "
           << (security.require_certificate ? "true" : "false") << "\n";
  }
  executable_ = executable;
  spawn();
}

void LocalBroker::kill_now() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  pid_ = -1;
}

void LocalBroker::restart() {
  kill_now();
  spawn();
}

void LocalBroker::spawn() {
  const std::string& executable = executable_;
  pid_ = ::fork();
  if (pid_ < 0) throw MqttError("local broker: fork failed");
  if (pid_ == 0) {
    ::execl(executable.c_str(), executable.c_str(), "-c", config_path_.c_str(),
            static_cast<char*>(nullptr));
    ::_exit(127);
  }
  for (int i = 0; i < 500; ++i) {  // up to 5 s for the broker to listen
    if (port_open(port_)) return;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = -1;
      throw MqttError(
          fmt::format("local broker: {} exited at start (status {})", executable, status));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
  pid_ = -1;
  throw MqttError(
      fmt::format("local broker: {} did not listen on port {} within 5 s", executable, port_));
}

LocalBroker::~LocalBroker() {
  if (pid_ > 0) {
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
  }
  std::error_code ec;
  std::filesystem::remove(config_path_, ec);
}

}  // namespace mimu::net
