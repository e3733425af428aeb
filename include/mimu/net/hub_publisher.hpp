// A hub's frames published to an MQTT broker (docs/mqtt.md), as one of the
// hub's recording-style sinks: it runs behind the hub's bounded queue
// (hub::QueuedSink), so a slow broker never stalls acquisition. With a sync
// follower the frame times are restamped on the master hub's clock, so that
// `mimu collect` merges the hubs of two chains (upper and lower body) by a
// common time.
#pragma once

#include <memory>
#include <string>

#include "mimu/hub/acquisition/frame_sink.hpp"
#include "mimu/net/clock_sync.hpp"
#include "mimu/net/stream_publisher.hpp"

namespace mimu::net {

class MqttFrameSink : public hub::FrameSink {
 public:
  /// `follower` (may be null): this hub's clock synchronisation to a master hub.
  MqttFrameSink(PublisherOptions options, std::shared_ptr<const SyncFollower> follower = nullptr);
  void write(const hub::Frame& frame) override;
  void flush() override { pub_.flush(); }
  void close() override;
  std::uint64_t frames_written() const override { return pub_.frames_published(); }
  /// Frames lost while the broker was away (StreamPublisher::frames_lost).
  std::uint64_t frames_lost() const { return pub_.frames_lost(); }

 private:
  StreamPublisher pub_;
  std::shared_ptr<const SyncFollower> follower_;
};

}  // namespace mimu::net
