// A small RAII client over libmosquitto (Debian libmosquitto-dev): connect
// to a broker, publish, subscribe with a callback. The network runs on
// libmosquitto's own thread; subscriptions are renewed on every (re)connect.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <span>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

struct mosquitto;
struct mosquitto_message;

namespace mimu::net {

struct BrokerAddress {
  std::string host = "127.0.0.1";
  int port = 1883;
  // Authentication at the broker (its password_file): empty username: none.
  std::string username, password;
  // TLS: with tls_ca (a PEM file of the certificate authority that signed
  // the broker's certificate) the connection is encrypted and the broker's
  // certificate checked against `host`; tls_cert and tls_key (PEM) are this
  // client's own certificate, for brokers that require one.
  std::string tls_ca, tls_cert, tls_key;
  /// "HOST:PORT", "HOST" (port 1883) or ":PORT"; an error names what is wrong.
  static BrokerAddress parse(const std::string& text);
  std::string to_string() const;
};

class MqttError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The files and name of the commands' --mqtt-user, --mqtt-password-file,
/// --mqtt-ca, --mqtt-cert and --mqtt-key options, put onto `b`. The password
/// is read from a file (its first line): on a command line every local user
/// would see it. Throws MqttError naming an unreadable or empty file.
void add_credentials(BrokerAddress& b, const std::string& user, const std::string& password_file,
                     const std::string& ca, const std::string& cert, const std::string& key);

class MqttClient {
 public:
  using MessageHandler =
      std::function<void(const std::string& topic, std::span<const std::uint8_t> payload)>;

  /// Connects and waits for the broker's acknowledgement; throws MqttError
  /// naming the broker when it cannot.
  MqttClient(std::string client_id, BrokerAddress broker,
             std::chrono::milliseconds connect_timeout = std::chrono::milliseconds(5000));
  ~MqttClient();
  MqttClient(const MqttClient&) = delete;
  MqttClient& operator=(const MqttClient&) = delete;

  /// Throws MqttError if the message cannot be sent; a QoS 1/2 message
  /// published while the broker is away is kept and sent after reconnecting.
  void publish(const std::string& topic, std::span<const std::uint8_t> payload, int qos,
               bool retain = false);
  /// Subscribes now and after every reconnect; `handler` runs on the network thread.
  void subscribe(const std::string& pattern, int qos, MessageHandler handler);
  /// Waits until every QoS 1 message published so far is acknowledged.
  bool wait_acknowledged(std::chrono::milliseconds timeout);

  std::uint64_t published() const;
  std::uint64_t acknowledged() const;
  /// Whether the client is connected now, and how many times it has
  /// connected (1 after the first connect; each reconnect adds one).
  bool connected() const;
  std::uint64_t connects() const;
  const BrokerAddress& broker() const { return broker_; }

 private:
  void secure();     // username, password and TLS from broker_, before connecting
  void supervise();  // over TLS: restarts the network thread while disconnected
  static void on_connect(mosquitto*, void* self, int rc);
  static void on_disconnect(mosquitto*, void* self, int rc);
  static void on_publish(mosquitto*, void* self, int mid);
  static void on_message(mosquitto*, void* self, const mosquitto_message* msg);

  std::string client_id_;
  BrokerAddress broker_;
  mosquitto* mosq_ = nullptr;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool connected_ = false, stopping_ = false;
  std::thread supervisor_;
  // Held while the supervisor reconnects and restarts libmosquitto's network
  // thread, and while publish() and subscribe() call into libmosquitto: a
  // reconnect replaces the client's socket without a lock that the publish
  // path takes, so without it a publish can write to a socket another
  // thread is still creating (ThreadSanitizer reports it in the TLS
  // broker-restart test). Never held across mosquitto_loop_stop(), which
  // joins the network thread that may itself be publishing.
  std::mutex restart_mutex_;
  int connect_rc_ = -1;
  std::uint64_t published_ = 0, acknowledged_ = 0, connects_ = 0;
  std::vector<std::pair<std::string, int>> subscriptions_;
  std::vector<MessageHandler> handlers_;  // parallel to subscriptions_
};

/// A mosquitto broker started for tests and benchmarks on 127.0.0.1 and a
/// free port, stopped (SIGTERM) on destruction.
/// What a LocalBroker asks of its clients (empty: nothing).
struct LocalBrokerSecurity {
  std::string password_file;         // mosquitto_passwd's; anonymous clients are then refused
  std::string ca, cert, key;         // PEM files: a TLS listener with this certificate
  bool require_certificate = false;  // clients must present one signed by `ca`
};

class LocalBroker {
 public:
  explicit LocalBroker(const std::string& executable = "/usr/sbin/mosquitto",
                       const LocalBrokerSecurity& security = {});
  ~LocalBroker();
  LocalBroker(const LocalBroker&) = delete;
  LocalBroker& operator=(const LocalBroker&) = delete;
  /// Its address; a secure broker's clients add their credentials and TLS files.
  BrokerAddress address() const {
    BrokerAddress a;
    a.port = port_;
    return a;
  }
  /// Kills the broker (SIGKILL: an outage, not a shutdown) ...
  void kill_now();
  /// ... and starts it again on the same port.
  void restart();

 private:
  void spawn();
  std::string executable_;
  int pid_ = -1;
  int port_ = 0;
  std::string config_path_;
};

}  // namespace mimu::net
