// Publishes one hub's frames to an MQTT broker (topic layout in docs/mqtt.md):
//   mimu/v1/<hub>/info         JSON, retained: nodes, rate, layout version
//   mimu/v1/<hub>/orientation  binary batches (stream_payload.hpp), QoS 1
// Frames are batched (default 10 per message: 100 messages/s at 1 kHz) so a
// broker carries 20 hubs x 1 kHz easily; the batch is sent when full, when
// the rate or node count changes, and on flush().
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "mimu/net/mqtt_client.hpp"
#include "mimu/net/stream_payload.hpp"

namespace mimu::net {

std::string info_topic(const std::string& hub_id);
std::string orientation_topic(const std::string& hub_id);
/// A hub id is one topic level: letters, digits, '-', '_' and '.', 1-64 chars.
void check_hub_id(const std::string& hub_id);

struct PublisherOptions {
  std::string hub_id = "hub";
  BrokerAddress broker;
  std::vector<std::string> node_names;
  std::size_t frames_per_message = 10;
  int qos = 1;
  // QoS 1 messages the broker has not acknowledged yet (kept by the client
  // while the broker is away, sent when it is back); past this a batch is
  // dropped and counted lost. 3000: 30 s of a 1 kHz stream.
  std::size_t max_backlog_messages = 3000;
};

class StreamPublisher {
 public:
  explicit StreamPublisher(PublisherOptions options);
  void publish(const StreamFrame& frame, float rate_hz);
  void flush();
  /// Waits for the broker to acknowledge everything sent (QoS 1).
  bool wait_acknowledged(std::chrono::milliseconds timeout);
  std::uint64_t frames_published() const { return frames_; }
  std::uint64_t messages_published() const { return seq_; }
  /// Frames dropped because the broker was away: at QoS 0 every batch
  /// published meanwhile, at QoS 1 the batches past max_backlog_messages
  /// (the rest are sent after the reconnect). Their sequence numbers are
  /// skipped, so collectors see the gap. Publishing resumes by itself.
  std::uint64_t frames_lost() const { return lost_; }

 private:
  PublisherOptions opt_;
  // Hands the held batches to the client, oldest first, once it is
  // connected and has caught up with what it resends after a reconnect.
  void release_held();

  std::unique_ptr<MqttClient> client_;
  StreamBatch batch_;
  std::uint32_t seq_ = 0;
  std::uint64_t frames_ = 0;
  std::uint64_t lost_ = 0;
  // Batches encoded while the client was away or catching up, in order, with
  // their frame counts; and the connection count last seen.
  std::deque<std::pair<std::vector<std::uint8_t>, std::size_t>> held_;
  std::uint64_t seen_connects_ = 0;
};

}  // namespace mimu::net
