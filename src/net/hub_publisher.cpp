#include "mimu/net/hub_publisher.hpp"

namespace mimu::net {

MqttFrameSink::MqttFrameSink(PublisherOptions options, std::shared_ptr<const SyncFollower> follower)
    : pub_(std::move(options)), follower_(std::move(follower)) {}

void MqttFrameSink::write(const hub::Frame& frame) {
  StreamFrame f = to_stream_frame(frame);
  // The hub's tick times are its steady clock; a follower maps them onto
  // the master's (until its first exchanges it keeps its own, offset 0).
  if (follower_) f.time_ns = follower_->to_master(f.time_ns);
  pub_.publish(f, static_cast<float>(frame.rate_hz));
}

void MqttFrameSink::close() {
  pub_.wait_acknowledged(std::chrono::seconds(5));
}

}  // namespace mimu::net
